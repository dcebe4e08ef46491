//! One time style on every CLI: durations with units (`80ms`, `0.5s`) and
//! plain numbers in the flag's unit, through the real processes.

use cis_tests::{closed_loop, Processes};

#[test]
fn durations_with_units_reach_the_processes_as_given() {
    let outcome = closed_loop(
        "timeflags",
        &["--obstacle-appears", "0s"],
        &["--lockstep", "--deadline", "1s", "--max-state-age", "0.25s"],
        &["--lockstep", "--run", "500ms", "--retransmit", "0.05s"],
    );
    assert_eq!(outcome.sim_exit, Some(0), "{}", outcome.sim_stdout);
    // 0.5 s of simulated time: cycles 0 to 5.
    assert_eq!(outcome.audit.len(), 6, "{:?}", outcome.audit);
    for line in &outcome.audit {
        assert_eq!(line["deadline_ns"], 1_000_000_000u64, "{line}");
    }
}

#[test]
fn a_time_flag_that_is_not_a_duration_is_refused_naming_the_flag_and_the_value() {
    let processes = Processes::new("badtime");
    for (binary, flag, value) in [
        ("planner", "--deadline", "80parsecs"),
        ("vehicle-sim", "--run", "3 fortnights"),
        ("cis-monitor", "--idle-timeout", "soon"),
    ] {
        let output = processes
            .command(binary)
            .args([flag, value])
            .output()
            .expect("run the binary");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{binary}: {stderr}");
        assert!(
            stderr.contains(flag) && stderr.contains(value) && stderr.contains("80ms or 0.5s"),
            "{binary}: {stderr}"
        );
    }
}
