fn main() -> std::process::ExitCode {
    ooze_cli::main_with_args(std::env::args_os())
}
