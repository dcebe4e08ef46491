//! `vehicle-sim`: the plant simulator process. Not built yet: the closed loop
//! over iceoryx2 is the next issue. It exits with an error rather than
//! pretending to run.

fn main() -> std::process::ExitCode {
    eprintln!("vehicle-sim: not implemented yet; the iceoryx2 closed loop is a later milestone");
    std::process::ExitCode::from(2)
}
