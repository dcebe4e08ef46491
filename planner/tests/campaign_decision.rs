//! `cis campaign --scenario-file`: the decision layer over perception's
//! candidate tubes, judged against the other vehicles' true positions; and
//! without a scenario file, the campaign exactly as before.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "cis-campaign-decision-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn campaign(args: &[&str], out: &Path) -> Output {
    // From the repository, as the replay commands name its files.
    Command::new(env!("CARGO_BIN_EXE_cis"))
        .current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."))
        .arg("campaign")
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn say(output: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    )
}

/// runs.jsonl with the output directory written as `OUT`.
fn runs(out: &Path) -> String {
    std::fs::read_to_string(out.join("runs.jsonl"))
        .unwrap()
        .replace(&out.display().to_string(), "OUT")
}

fn lines(text: &str) -> Vec<Value> {
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn a_car_alongside_outside_sends_every_run_inside_clear_of_it() {
    let base = [
        "--runs",
        "3",
        "--seed",
        "2",
        "--plant-distribution",
        "deploy/campaign/d0.toml",
        "--scenario-file",
        "deploy/campaign/scenarios/car-alongside-outside.toml",
    ];
    let out = out_dir("alongside");
    let output = campaign(&[&base[..], &["--jobs", "2"]].concat(), &out);
    assert_eq!(output.status.code(), Some(0), "{}", say(&output));
    let text = runs(&out);
    let records = lines(&text);
    assert_eq!(records.len(), 3);
    for r in &records {
        let decisions = &r["decisions"];
        let cycles = decisions["decisions"].as_object().unwrap();
        assert_eq!(cycles.keys().collect::<Vec<_>>(), ["steer inside"], "{r}");
        assert_eq!(cycles["steer inside"], 30, "every cycle of 3 s: {r}");
        assert_eq!(decisions["side_switches"], 0);
        assert_eq!(decisions["none_feasible"], 0);
        assert_eq!(decisions["judged_lanes"], serde_json::json!(["inside"]));
        let clearance = r["metrics"]["body_traffic_clearance_m"].as_f64().unwrap();
        assert!(clearance > 0.0, "{r}");
        assert_eq!(r["criteria"]["body_clear_of_traffic"], true);
        assert_eq!(r["passed"], true, "{r}");
        assert!(r["replay"].as_str().unwrap().contains("--scenario-file"));
    }
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["decisions"]["runs"]["steer inside"], 3);
    assert!(summary["min_body_traffic_clearance_m"].as_f64().unwrap() > 0.0);
    let markdown = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        markdown.contains("body off the other vehicles | 3/3"),
        "{markdown}"
    );

    // Run K is the same whatever thread ran it, and replayed alone.
    let serial = out_dir("alongside-serial");
    let output = campaign(&[&base[..], &["--jobs", "1"]].concat(), &serial);
    assert_eq!(output.status.code(), Some(0), "{}", say(&output));
    assert_eq!(runs(&serial), text);
    let replay = assert_replays_alone(&base, 1, &records[1], "alongside-replay");
    let cycles = alone_cycles(&replay);
    assert_eq!(cycles.len(), 30);
    assert!(cycles.iter().all(|c| c["decision"]["side"] == "inside"));
    for dir in [out, serial, replay] {
        std::fs::remove_dir_all(dir).ok();
    }
}

/// D1's perception jitter, sensor noise and lag with two lanes and a car
/// alongside: every candidate tube jittered each cycle (once refused), the
/// car still never steers towards the car, and a run replays exactly.
#[test]
fn d1_jitter_with_two_lanes_and_a_car_alongside_stays_inside_and_replays() {
    let base = [
        "--runs",
        "3",
        "--seed",
        "1",
        "--plant-distribution",
        "deploy/campaign/d1.toml",
        "--scenario-file",
        "deploy/campaign/scenarios/car-alongside-outside.toml",
    ];
    let out = out_dir("d1-alongside");
    let output = campaign(&[&base[..], &["--jobs", "2"]].concat(), &out);
    assert_eq!(output.status.code(), Some(0), "{}", say(&output));
    let records = lines(&runs(&out));
    assert_eq!(records.len(), 3);
    for r in &records {
        assert!(r["plant"]["tube_jitter_m"].as_f64().unwrap() > 0.0, "{r}");
        let cycles = r["decisions"]["decisions"].as_object().unwrap();
        for (decision, count) in cycles {
            assert!(
                ["steer inside", "none_feasible inside"].contains(&decision.as_str()),
                "{decision} ({count} cycles): {r}"
            );
        }
        assert!(cycles["steer inside"].as_u64().unwrap() > 0, "{r}");
        assert_eq!(r["decisions"]["side_switches"], 0);
        assert!(r["metrics"]["body_traffic_clearance_m"].as_f64().unwrap() > 0.0);
        assert_eq!(r["passed"], true, "{r}");
    }
    let replay = assert_replays_alone(&base, 2, &records[2], "d1-alongside-replay");
    for dir in [out, replay] {
        std::fs::remove_dir_all(dir).ok();
    }
}

/// An obstacle that drives on at 5 m/s: the car changes lanes later than
/// before a standing one, and each sample is judged against the tube with
/// the obstacle where it then is. Against the tube of where it appeared,
/// runs 0-2 end 7-8 cm outside (the car keeps the host lane past that
/// tube's transition).
#[test]
fn a_moving_obstacle_is_judged_where_it_is_at_each_sample() {
    let records = d0_scenario_campaign("moving", "moving-obstacle.toml");
    for r in records {
        let cycles = r["decisions"]["decisions"].as_object().unwrap();
        assert!(cycles["steer outside"].as_u64().unwrap() > 0, "{r}");
        assert_eq!(r["decisions"]["side_switches"], 0);
        assert_inside_and_clear(&r);
    }
}

/// A narrow obstacle at the lane's edge is passed in the host lane, and
/// the run is judged against the pass's tube (beyond the obstacle a lane
/// change's tube holds only the target lane: the run would fail there).
#[test]
fn a_pass_in_the_host_lane_is_judged_against_its_tube() {
    let records = d0_scenario_campaign("host-pass", "narrow-obstacle.toml");
    for r in records {
        let cycles = r["decisions"]["decisions"].as_object().unwrap();
        assert!(cycles["steer host"].as_u64().unwrap() > 0, "{r}");
        assert_eq!(
            r["decisions"]["judged_lanes"],
            serde_json::json!(["host"]),
            "{r}"
        );
        assert_inside_and_clear(&r);
    }
}

/// Three D0 runs (seed 1) of `deploy/campaign/scenarios/<file>` into the
/// directory `name`: their records (the directory is removed).
fn d0_scenario_campaign(name: &str, file: &str) -> Vec<Value> {
    let out = out_dir(name);
    let scenario = format!("deploy/campaign/scenarios/{file}");
    let output = campaign(
        &[
            "--runs",
            "3",
            "--seed",
            "1",
            "--jobs",
            "2",
            "--plant-distribution",
            "deploy/campaign/d0.toml",
            "--scenario-file",
            &scenario,
        ],
        &out,
    );
    assert_eq!(output.status.code(), Some(0), "{}", say(&output));
    let records = lines(&runs(&out));
    assert_eq!(records.len(), 3);
    std::fs::remove_dir_all(out).ok();
    records
}

/// The run's CG stayed inside its judged tubes, its body clear of the
/// obstacle, and it passed.
fn assert_inside_and_clear(r: &Value) {
    let outside_m = r["metrics"]["worst_cg_outside_m"].as_f64().unwrap();
    assert!(outside_m <= 0.0, "CG {outside_m} m outside: {r}");
    assert!(r["metrics"]["body_obstacle_clearance_m"].as_f64().unwrap() > 0.0);
    assert_eq!(r["passed"], true, "{r}");
}

/// Replays run `index` of the campaign `base` alone (`--only-run`) into
/// the directory `name` and checks its record is the campaign's `record`
/// (but for the replay command); the directory, for more checks.
fn assert_replays_alone(base: &[&str], index: u64, record: &Value, name: &str) -> PathBuf {
    let replay = out_dir(name);
    let only = index.to_string();
    let output = campaign(&[base, &["--only-run", &only]].concat(), &replay);
    assert_eq!(output.status.code(), Some(0), "{}", say(&output));
    let file = replay.join(format!("run-{index}.json"));
    let alone: Value = serde_json::from_str(&std::fs::read_to_string(file).unwrap()).unwrap();
    let (mut alone, mut in_campaign) = (alone["record"].clone(), record.clone());
    for r in [&mut alone, &mut in_campaign] {
        r.as_object_mut().unwrap().remove("replay");
    }
    assert_eq!(alone, in_campaign);
    replay
}

fn alone_cycles(dir: &Path) -> Vec<Value> {
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run-1.json")).unwrap()).unwrap();
    report["cycles"].as_array().unwrap().clone()
}

/// The same four D1 runs (noise, jitter, lag) as `main`'s binary at
/// d246708 wrote them, before the decision layer came to the campaign.
/// A change of the solver or the controller changes these figures too:
/// then regenerate them with that commit's binary (`--runs 4 --jobs 2
/// --seed 3 --plant-distribution deploy/campaign/d1.toml`, the output
/// directory replaced by `OUT`) and this check holds for the new code.
#[test]
fn without_a_scenario_file_the_campaign_is_unchanged() {
    let out = out_dir("unchanged");
    let output = campaign(
        &[
            "--runs",
            "4",
            "--jobs",
            "2",
            "--seed",
            "3",
            "--plant-distribution",
            "deploy/campaign/d1.toml",
        ],
        &out,
    );
    assert_eq!(output.status.code(), Some(0), "{}", say(&output));
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let before =
        std::fs::read_to_string(data.join("campaign-d1-seed3-main-d246708.runs.jsonl")).unwrap();
    assert_eq!(runs(&out), before, "runs.jsonl differs from main's");
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let summary_before =
        std::fs::read_to_string(data.join("campaign-d1-seed3-main-d246708.summary.json")).unwrap();
    assert_eq!(summary, summary_before, "summary.json differs from main's");
    std::fs::remove_dir_all(out).ok();
}

#[test]
fn a_bad_scenario_file_is_refused_naming_its_key() {
    let dir = out_dir("bad-scenario");
    std::fs::create_dir_all(&dir).unwrap();
    for (name, text, wanted) in [
        (
            "slow.toml",
            "speed_m_s = 2.0\n",
            "speed_m_s: must be in [5, 70] m/s, got 2",
        ),
        (
            "jitter.toml",
            "[jitter]\nseed = 3\n",
            "jitter: the campaign draws perception jitter",
        ),
        (
            "lanes.toml",
            "[road]\nlanes = [\"inside\", \"inside\"]\n",
            "road.lanes",
        ),
        (
            "fast.toml",
            "obstacle_speed_m_s = 80.0\n",
            "obstacle_speed_m_s",
        ),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let output = campaign(
            &[
                "--runs",
                "1",
                "--plant-distribution",
                "deploy/campaign/d0.toml",
                "--scenario-file",
                path.to_str().unwrap(),
            ],
            &dir.join("out"),
        );
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{stderr}");
        assert!(
            stderr.contains(&format!("scenario file {}: {wanted}", path.display())),
            "{stderr}"
        );
    }
    // Without a file, a speed at which the seed's curve has no steady
    // cornering is refused naming the flag.
    let output = campaign(
        &[
            "--runs",
            "1",
            "--plant-distribution",
            "deploy/campaign/d0.toml",
            "--speed",
            "70",
        ],
        &dir.join("out"),
    );
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--speed 70: "), "{stderr}");
    std::fs::remove_dir_all(dir).ok();
}

/// One 5 s run of `brake-at-100-m.toml` on a plant of friction `mu` (the
/// planner assumes 0.8): its record.
fn braking_run(mu: f64) -> Value {
    let out = out_dir(&format!("brake-{mu}"));
    std::fs::create_dir_all(&out).unwrap();
    let distribution = out.join("fixed-mu.toml");
    std::fs::write(&distribution, format!("[tire]\nfriction_mu = {mu}\n")).unwrap();
    let output = campaign(
        &[
            "--runs",
            "1",
            "--duration",
            "5",
            "--plant-distribution",
            distribution.to_str().unwrap(),
            "--scenario-file",
            "deploy/campaign/scenarios/brake-at-100-m.toml",
        ],
        &out,
    );
    assert_eq!(output.status.code(), Some(0), "{}", say(&output));
    let record = lines(&runs(&out)).remove(0);
    std::fs::remove_dir_all(out).ok();
    record
}

#[test]
fn braking_stops_the_car_and_steers_when_the_road_is_slipperier_than_assumed() {
    // Friction 0.9: braking stops the car short of the obstacle, in its lane.
    let grippy = braking_run(0.9);
    let cycles = grippy["decisions"]["decisions"].as_object().unwrap();
    assert_eq!(cycles.keys().collect::<Vec<_>>(), ["brake"], "{grippy}");
    assert_eq!(grippy["passed"], true, "{grippy}");
    let clearance = grippy["metrics"]["body_obstacle_clearance_m"]
        .as_f64()
        .unwrap();
    assert!(clearance > 10.0, "{grippy}");

    // Friction 0.62: the measured deceleration shows braking falls short
    // once the dead time has passed; the decision steers instead, once.
    let slippery = braking_run(0.62);
    let decisions = &slippery["decisions"];
    let cycles = decisions["decisions"].as_object().unwrap();
    assert_eq!(cycles["brake"], 4, "{slippery}");
    assert_eq!(cycles["steer outside"], 46, "{slippery}");
    assert_eq!(decisions["side_switches"], 0);
    assert_eq!(slippery["passed"], true, "{slippery}");
    // Braking alone from the decision would have needed 0.69.
    let clearance = slippery["metrics"]["body_obstacle_clearance_m"]
        .as_f64()
        .unwrap();
    assert!(clearance > 0.0, "{slippery}");
}
