//! `cis campaign` end to end: a small D1 campaign on two threads writes
//! every file, and a run replayed alone from its printed command is the
//! same run.

use std::path::{Path, PathBuf};
use std::process::Command;

fn d1() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/campaign/d1.toml")
}

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cis-campaign-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn a_small_d1_campaign_writes_every_file_and_replays_a_run() {
    let out = out_dir("small");
    let output = Command::new(env!("CARGO_BIN_EXE_cis"))
        .args(["campaign", "--runs", "3", "--seed", "11", "--jobs", "2"])
        .arg("--plant-distribution")
        .arg(d1())
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    // 0: every run passed, 1: some failed; both wrote the report.
    assert!(
        matches!(output.status.code(), Some(0 | 1)),
        "{stdout}\n{stderr}"
    );
    for file in [
        "runs.jsonl",
        "summary.md",
        "summary.json",
        "success_vs_mu.svg",
        "success_vs_lag.svg",
        "peak_slip_histogram.svg",
        "worst_runs.svg",
    ] {
        let text = std::fs::read_to_string(out.join(file)).unwrap_or_default();
        assert!(!text.is_empty(), "{file} missing or empty");
        if file.ends_with(".svg") {
            assert!(text.contains("<svg") && text.contains("</svg>"), "{file}");
        }
    }
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(out.join("runs.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    for (i, line) in lines.iter().enumerate() {
        assert_eq!(line["index"], i as u64);
        assert_eq!(line["seeds"]["campaign"], 11);
        let mu = line["plant"]["friction_mu"].as_f64().unwrap();
        assert!((0.6..1.0).contains(&mu), "{line}");
        let peak = line["peak_slip_deg"].as_f64().unwrap();
        assert!(peak.is_finite() && peak > 0.0, "{line}");
        let commands = &line["metrics"]["commands"];
        let total: u64 = ["plan", "shifted", "fallback", "cruise", "recovery"]
            .iter()
            .map(|k| commands[k].as_u64().unwrap())
            .sum();
        assert_eq!(total, 30, "one command per cycle of 3 s: {line}");
        // A failure's replay command is printed, in the summary too.
        let replay = line["replay"].as_str().unwrap();
        assert!(replay.contains(&format!("--only-run {i}")), "{replay}");
        if line["passed"] == false {
            assert!(stdout.contains(replay), "replay of run {i} not printed");
        }
    }
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("| **pass**") && summary.contains("3 runs"),
        "{summary}"
    );

    // Replay run 1 alone, single-threaded: the same record as in the campaign.
    let replay_out = out.join("replay-1");
    let output = Command::new(env!("CARGO_BIN_EXE_cis"))
        .args(["campaign", "--seed", "11", "--only-run", "1"])
        .arg("--plant-distribution")
        .arg(d1())
        .arg("--out")
        .arg(&replay_out)
        .output()
        .unwrap();
    assert!(
        matches!(output.status.code(), Some(0 | 1)),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(replay_out.join("run-1.json")).unwrap())
            .unwrap();
    let mut replayed = run["record"].clone();
    let mut original = lines[1].clone();
    // The replay command names its own output folder; all else is equal.
    replayed["replay"] = serde_json::Value::Null;
    original["replay"] = serde_json::Value::Null;
    assert_eq!(replayed, original);
    assert_eq!(run["trajectory"].as_array().unwrap().len(), 301);
    let svg = std::fs::read_to_string(replay_out.join("run-1.svg")).unwrap();
    assert!(svg.contains("</svg>"));
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn a_bad_distribution_is_refused_naming_its_line_and_field() {
    let out = out_dir("bad");
    std::fs::create_dir_all(&out).unwrap();
    let file = out.join("bad.toml");
    std::fs::write(&file, "[actuator]\nlag_s = { uniform = [0.05, 0.0] }\n").unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_cis"))
        .args(["campaign", "--runs", "1", "--plant-distribution"])
        .arg(&file)
        .arg("--out")
        .arg(out.join("never"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("bad.toml: line 2, column 9: field `actuator.lag_s`"),
        "{stderr}"
    );
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    // Nothing was started, nothing written.
    assert!(!out.join("never").exists());
    std::fs::remove_dir_all(&out).ok();
}

/// `--timing real-time`: each cycle's command takes effect a cycle later,
/// planned from the predicted state, as in the planner process in real
/// time; the replay's applied rates show the one-cycle delay.
#[test]
fn real_time_timing_applies_each_command_a_cycle_later() {
    let nominal = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/campaign/nominal.toml");
    let replay = |timing: &str, name: &str| -> serde_json::Value {
        let out = out_dir(name);
        let output = Command::new(env!("CARGO_BIN_EXE_cis"))
            .args(["campaign", "--only-run", "0", "--timing", timing])
            .arg("--plant-distribution")
            .arg(&nominal)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(output.status.code(), Some(0), "{output:?}");
        let text = std::fs::read_to_string(out.join("run-0.json")).unwrap();
        serde_json::from_str(&text).unwrap()
    };
    let lockstep = replay("lockstep", "timing-lockstep");
    let real_time = replay("real-time", "timing-real-time");
    let rates = |run: &serde_json::Value, cycle: usize| run["cycles"][cycle]["rates_rad_s"].clone();
    // Lockstep steers from cycle 0; real time runs cycle 0 on no command.
    assert_ne!(rates(&lockstep, 0), serde_json::json!([0.0, 0.0]));
    assert_eq!(rates(&real_time, 0), serde_json::json!([0.0, 0.0]));
    assert!(real_time["record"]["passed"].as_bool().unwrap());
    // The later start costs slip: a real-time run is not the lockstep one.
    let peak = |run: &serde_json::Value| run["record"]["peak_slip_deg"].as_f64().unwrap();
    assert!(
        peak(&real_time) > peak(&lockstep),
        "{} {}",
        peak(&real_time),
        peak(&lockstep)
    );
}
