//! The `cis plan` command line: exit codes, the JSON contract, the plot.

use std::process::Command;

fn cis(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_cis"))
        .args(args)
        .output()
        .expect("run cis")
}

#[test]
fn json_has_exactly_the_documented_fields() {
    let out = cis(&["plan", "--scenario", "seed", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    keys.sort_unstable();
    let mut expected = vec![
        "solve_status",
        "feasible",
        "peak_slip_deg",
        "iterations",
        "solve_ms",
        "four_wheel",
        "dt_control_s",
        "initial_state",
        "controls_front_rad_s",
        "controls_rear_rad_s",
        "trajectory",
        "tube",
    ];
    expected.sort_unstable();
    assert_eq!(keys, expected);
    assert_eq!(v["feasible"], true);
    assert_eq!(v["solve_status"], "converged");
    assert_eq!(v["dt_control_s"], 0.1);
    assert_eq!(v["initial_state"].as_array().unwrap().len(), 8);
    assert_eq!(v["controls_front_rad_s"].as_array().unwrap().len(), 30);
    assert!(v["controls_rear_rad_s"]
        .as_array()
        .unwrap()
        .iter()
        .all(|r| r == 0.0));
    let trajectory = v["trajectory"].as_array().unwrap();
    assert_eq!(trajectory.len(), 301);
    assert_eq!(trajectory[0].as_array().unwrap().len(), 11);
    assert!((trajectory[300][0].as_f64().unwrap() - 3.0).abs() < 1e-9);
    // The reported peak is the max of the listed slips.
    let peak = trajectory
        .iter()
        .flat_map(|r| [r[9].as_f64().unwrap().abs(), r[10].as_f64().unwrap().abs()])
        .fold(0.0, f64::max);
    assert!((peak - v["peak_slip_deg"].as_f64().unwrap()).abs() < 1e-9);
    assert!(v["tube"]["left"].as_array().unwrap().len() > 10);
}

#[test]
fn infeasible_scenario_exits_non_zero_with_one_line() {
    let out = cis(&["plan", "--obstacle", "12"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("infeasible"), "{stderr}");
}

#[test]
fn bad_flags_are_explained() {
    let out = cis(&["plan", "--radius", "500", "--straight"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot be used with"));
    let help = cis(&["plan", "--help"]);
    let text = String::from_utf8_lossy(&help.stdout);
    for flag in [
        "--four-wheel",
        "--side",
        "--radius",
        "--straight",
        "--obstacle",
        "--speed",
        "--objective",
        "--json",
        "--plot",
    ] {
        assert!(text.contains(flag), "help lacks {flag}");
    }
}

#[test]
fn plot_is_written() {
    let path = std::env::temp_dir().join(format!("cis-cli-{}.svg", std::process::id()));
    let out = cis(&["plan", "--straight", "--plot", path.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let svg = std::fs::read_to_string(&path).unwrap();
    assert!(svg.starts_with("<svg") || svg.contains("<svg"));
    assert!(svg.contains("alpha_f"));
    std::fs::remove_file(path).ok();
}

#[test]
fn bad_numbers_name_the_flag_the_user_set() {
    for (args, expected) in [
        // Negative numbers parse (they are values) and are rejected by value.
        (vec!["--radius", "-100"], "--radius -100:"),
        (
            vec!["--radius", "10"],
            "--radius 10: must be in [20, 100000] m",
        ),
        (vec!["--obstacle", "-5"], "--obstacle -5:"),
        // The tube's end follows from the obstacle: blame the obstacle.
        (vec!["--obstacle", "200"], "--obstacle 200:"),
        (vec!["--obstacle", "1e300"], "--obstacle 1e300:"),
        (vec!["--speed", "0"], "--speed 0: must be in [5, 70] m/s"),
        (vec!["--speed", "NaN"], "--speed NaN:"),
        // In range, but faster than the tires can hold the curve.
        (
            vec!["--speed", "65", "--radius", "300"],
            "--speed 65: no steady cornering",
        ),
    ] {
        let out = cis(&[&["plan"], args.as_slice()].concat());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
        assert!(!stderr.contains("end_m"), "{args:?}: {stderr}");
        assert!(stderr.lines().count() == 1, "{args:?}: {stderr}");
    }
}

#[test]
fn speed_sets_the_initial_state_and_the_plan_is_verified() {
    let out = cis(&["plan", "--speed", "25", "--robust", "off", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["feasible"], true);
    assert_eq!(v["initial_state"][3], 25.0);
    // The fastest speed in range gets a tube long enough for its reach.
    let out = cis(&[
        "plan",
        "--speed",
        "60",
        "--straight",
        "--robust",
        "off",
        "--json",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("too short"), "{stderr}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["initial_state"][3], 60.0);
}
