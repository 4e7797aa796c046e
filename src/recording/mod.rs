//! Recording format v1 (DESIGN.md section 4): streaming reader and writer.

pub mod replay;
