//! `bridge`: the Zenoh bridge to remote hosts. Not built yet: it follows the
//! iceoryx2 processes. It exits with an error rather than pretending to run.

fn main() -> std::process::ExitCode {
    eprintln!("bridge: not implemented yet; the Zenoh bridge is a later milestone");
    std::process::ExitCode::from(2)
}
