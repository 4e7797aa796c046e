use std::process::ExitCode;

fn main() -> ExitCode {
    l3gd20d::cmd::main()
}
