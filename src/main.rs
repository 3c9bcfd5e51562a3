use std::process::ExitCode;

fn main() -> ExitCode {
    funnel_cli::run()
}

mod funnel_cli {
    include!("cli.rs");
}
