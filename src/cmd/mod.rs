//! The command layer: one file per subcommand with its arguments, its I/O
//! and its exit status.

pub mod calibrate;
