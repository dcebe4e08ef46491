//! Malformed config and scenario files given to the real binaries: each
//! process refuses to start with one line naming the file, the line and the
//! field, and no panic.

use cis_tests::fault::FaultRow;
use cis_tests::Processes;

struct Refusal {
    exit_code: Option<i32>,
    stderr: String,
}

fn run(processes: &Processes, binary: &str, args: &[&str]) -> Refusal {
    let output = processes
        .command(binary)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("run {binary}: {e}"));
    Refusal {
        exit_code: output.status.code(),
        stderr: String::from_utf8_lossy(&output.stderr).trim().to_owned(),
    }
}

fn assert_refused(refusal: &Refusal, wanted: &[&str]) {
    assert!(
        matches!(refusal.exit_code, Some(code) if code != 0 && code != 101),
        "a clean non-zero exit, not a panic (101): {:?}, {}",
        refusal.exit_code,
        refusal.stderr
    );
    assert!(!refusal.stderr.contains("panicked"), "{}", refusal.stderr);
    assert_eq!(
        refusal.stderr.lines().count(),
        1,
        "one line: {}",
        refusal.stderr
    );
    for part in wanted {
        assert!(
            refusal.stderr.contains(part),
            "{part:?} missing in: {}",
            refusal.stderr
        );
    }
}

#[test]
fn malformed_files_are_refused_with_file_line_and_field() {
    let mut row = FaultRow::new("malformed config and scenario files");
    let processes = Processes::new("bad-config");
    let write = |name: &str, text: &str| {
        let path = processes.dir.join(name);
        std::fs::write(&path, text).expect("write file");
        path.display().to_string()
    };
    let zenoh_type = write(
        "wrong-type.json5",
        "{\n  mode: \"peer\",\n  scouting: { multicast: { enabled: \"maybe\" } },\n}\n",
    );
    let zenoh_field = write(
        "unknown-field.json5",
        "{\n  mode: \"peer\",\n  listen: { endpointz: [\"tcp/127.0.0.1:7447\"] },\n}\n",
    );
    let scenario = write(
        "bad-scenario.toml",
        "obstacle_appears_s = 0.5\n[road]\nradius_m = \"wide\"\n",
    );

    let cases = [
        (
            run(&processes, "bridge", &["--zenoh-config", &zenoh_type]),
            vec![zenoh_type.as_str(), "scouting.multicast.enabled", "line 3"],
        ),
        (
            run(&processes, "cis-monitor", &["--zenoh-config", &zenoh_field]),
            vec![zenoh_field.as_str(), "listen.endpointz", "line 3"],
        ),
        (
            run(
                &processes,
                "perception-stub",
                &["--scenario-file", &scenario],
            ),
            vec![scenario.as_str(), "road.radius_m", "line 3"],
        ),
    ];
    for (refusal, wanted) in &cases {
        assert_refused(refusal, wanted);
    }
    row.behaviour = format!(
        "each process refused to start, one line naming file, line and field: {}",
        cases
            .iter()
            .map(|(refusal, _)| format!(
                "\"{}\"",
                refusal
                    .stderr
                    .replace(&format!("{}/", processes.dir.display()), "")
            ))
            .collect::<Vec<_>>()
            .join("; ")
    );
}

#[test]
fn out_of_range_road_inputs_are_refused_naming_the_users_input() {
    let mut row = FaultRow::new("out-of-range road inputs (perception-stub)");
    let processes = Processes::new("bad-road");
    let write = |name: &str, text: &str| {
        let path = processes.dir.join(name);
        std::fs::write(&path, text).expect("write file");
        path.display().to_string()
    };
    let wide = write("wide.toml", "[road]\nlane_width_m = 1e6\n");
    let late = write("late.toml", "obstacle_appears_s = 1e300\n");
    let flat = write("flat.toml", "[road]\nradius_m = 1e308\n");
    let far = write("far.toml", "[road]\nobstacle_m = 1e9\n");
    let crawl = write("crawl.toml", "speed_m_s = 1.0\n");
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        // Bounded before anything is allocated (it used to allocate GBs).
        (vec!["--obstacle", "1e9"], vec!["--obstacle", "1e9"]),
        // Checked at start-up, not at the first state.
        (vec!["--obstacle", "1e6"], vec!["--obstacle", "1e6"]),
        (vec!["--lane-width", "1e6"], vec!["--lane-width"]),
        (vec!["--radius", "1e308"], vec!["--radius", "1e308"]),
        (
            vec!["--obstacle-appears", "1e300"],
            vec!["--obstacle-appears", "1e300"],
        ),
        (vec!["--scenario-file", &wide], vec!["road.lane_width_m"]),
        (
            vec!["--scenario-file", &late],
            vec!["obstacle_appears_s", "1e300"],
        ),
        (
            vec!["--scenario-file", &flat],
            vec!["road.radius_m", "1e308"],
        ),
        (
            vec!["--scenario-file", &far],
            vec!["road.obstacle_m", "1e9"],
        ),
        (vec!["--speed", "90"], vec!["--speed", "[5, 70] m/s", "90"]),
        (
            vec!["--scenario-file", &crawl],
            vec!["speed_m_s", "[5, 70] m/s", "got 1"],
        ),
    ];
    let mut lines = Vec::new();
    // Built before the clock starts.
    cis_tests::bin_dir();
    for (args, wanted) in &cases {
        let mut args = args.clone();
        args.push("--print-json");
        let started = std::time::Instant::now();
        let refusal = run(&processes, "perception-stub", &args);
        assert!(
            started.elapsed() < std::time::Duration::from_secs(5),
            "{args:?} refused at once"
        );
        assert_refused(&refusal, wanted);
        assert!(
            !refusal.stderr.contains("radius") || wanted.iter().any(|w| w.contains("radius")),
            "{}",
            refusal.stderr
        );
        assert!(
            refusal.stderr.len() < 200,
            "a short line: {}",
            refusal.stderr
        );
        lines.push(
            refusal
                .stderr
                .replace(&format!("{}/", processes.dir.display()), ""),
        );
    }
    row.behaviour = format!(
        "{} inputs refused at once, one line naming the flag or the scenario key, e.g. \"{}\"; \"{}\"",
        cases.len(),
        lines[0],
        lines[6]
    );
}
