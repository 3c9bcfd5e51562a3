use std::process::ExitCode;

fn main() -> ExitCode {
    // `funnel ... | head` should end quietly when head does, as other Unix tools do,
    // rather than panic on the closed pipe.
    #[cfg(unix)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    funnel::cli::run()
}
