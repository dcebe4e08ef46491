//! The plant file and the plant flags take effect in the real closed loop
//! (perception-stub, planner and vehicle-sim over iceoryx2, in lockstep),
//! the report echoes them, and the sensor's noise is reproducible; bad
//! vehicle-sim input is refused at start, naming it, and loses nothing.

use cis_tests::{closed_loop, Outcome, Processes};

/// The y column of the sim's true trajectory.
fn lateral_m(run: &Outcome) -> Vec<f64> {
    run.trajectory["trajectory"]
        .as_array()
        .expect("trajectory rows")
        .iter()
        .map(|row| row[2].as_f64().expect("y"))
        .collect()
}

fn largest_gap_m(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "runs of different lengths");
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max)
}

fn write_plant(dir: &std::path::Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write plant file");
    path.display().to_string()
}

#[test]
fn a_plant_file_changes_the_car_and_the_report_echoes_it() {
    let nominal = closed_loop(
        "plant-nominal",
        &[],
        &["--lockstep"],
        &["--lockstep", "--run", "3"],
    );
    assert_eq!(nominal.sim_exit, Some(0), "{}", nominal.sim_stdout);
    let scratch = std::env::temp_dir().join(format!("plant-files-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).unwrap();
    let low_grip = write_plant(&scratch, "low-grip.toml", "[vehicle]\nmu = 0.6\n");
    let run = closed_loop(
        "plant-low-grip",
        &[],
        &["--lockstep"],
        &["--lockstep", "--run", "3", "--plant", &low_grip],
    );
    let report = &run.trajectory;
    assert_eq!(report["plant_file"], low_grip.as_str());
    let params = &report["plant"]["params"];
    assert_eq!(params["front_tire"]["friction_mu"], 0.6);
    assert_eq!(params["rear_tire"]["friction_mu"], 0.6);
    assert_eq!(params["mass_kg"], 1982.0);
    assert_eq!(report["sensor"]["sigma"]["x_m"], 0.0);
    let gap = largest_gap_m(&lateral_m(&nominal), &lateral_m(&run));
    println!(
        "mu 0.6 from a plant file: the car's path moved by up to {gap:.3} m; verdict inside = {}, peak slip {:.3} deg (nominal {:.3} deg)",
        report["inside_tube"],
        report["peak_slip_deg"].as_f64().unwrap_or(f64::NAN),
        nominal.trajectory["peak_slip_deg"].as_f64().unwrap_or(f64::NAN),
    );
    assert!(gap > 0.05, "mu 0.6 moved the car by only {gap} m");
    // A flag overrides the file: --mu-rear over the file's mu.
    let run = closed_loop(
        "plant-flag",
        &[],
        &["--lockstep"],
        &[
            "--lockstep",
            "--run",
            "0.5",
            "--plant",
            &low_grip,
            "--mu-rear",
            "0.9",
        ],
    );
    let params = &run.trajectory["plant"]["params"];
    assert_eq!(params["front_tire"]["friction_mu"], 0.6);
    assert_eq!(params["rear_tire"]["friction_mu"], 0.9);
    std::fs::remove_dir_all(scratch).ok();
}

#[test]
fn sensor_noise_reaches_the_planner_and_repeats_with_its_seed() {
    let plant = |seed: u64| {
        format!(
            "[sensor]\nseed = {seed}\n[sensor.sigma]\nx_m = 0.02\ny_m = 0.02\npsi_deg = 0.1\nv_m_s = 0.02\nomega_deg_s = 0.2\ndelta_f_deg = 0.05\n"
        )
    };
    let scratch = std::env::temp_dir().join(format!("plant-noise-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).unwrap();
    let seeded = write_plant(&scratch, "seed-1.toml", &plant(1));
    let other = write_plant(&scratch, "seed-2.toml", &plant(2));
    let sim = |file: &str| ["--lockstep", "--run", "2", "--plant", file].map(str::to_owned);
    let first = closed_loop(
        "noise-a",
        &[],
        &["--lockstep"],
        &sim(&seeded).each_ref().map(String::as_str),
    );
    let again = closed_loop(
        "noise-b",
        &[],
        &["--lockstep"],
        &sim(&seeded).each_ref().map(String::as_str),
    );
    let different = closed_loop(
        "noise-c",
        &[],
        &["--lockstep"],
        &sim(&other).each_ref().map(String::as_str),
    );
    let clean = closed_loop(
        "noise-off",
        &[],
        &["--lockstep"],
        &["--lockstep", "--run", "2"],
    );
    let (a, b, c, d) = (
        lateral_m(&first),
        lateral_m(&again),
        lateral_m(&different),
        lateral_m(&clean),
    );
    // The true trajectory: the planner reacted to the noisy states.
    let seed_gap = largest_gap_m(&a, &c);
    let noise_gap = largest_gap_m(&a, &d);
    println!(
        "D1 noise: same seed, same path (gap {:e} m); another seed moves it {seed_gap:.4} m, no noise {noise_gap:.4} m",
        largest_gap_m(&a, &b)
    );
    assert_eq!(a, b, "the same seed gave a different run");
    assert!(
        seed_gap > 1e-4 && noise_gap > 1e-4,
        "{seed_gap} {noise_gap}"
    );
    assert_eq!(first.trajectory["sensor"]["seed"], 1);
    std::fs::remove_dir_all(scratch).ok();
}

#[test]
fn bad_vehicle_sim_input_is_refused_at_start_and_loses_nothing() {
    let processes = Processes::new("sim-bad-input");
    let existing = processes.dir.join("keep.json");
    std::fs::write(&existing, "the previous run").unwrap();
    let bad_plant = write_plant(&processes.dir, "bad.toml", "[actuator]\nlag_ms = 1e9\n");
    let keep = existing.display().to_string();
    let cases: [(Vec<&str>, &[&str]); 5] = [
        (vec!["--speed", "-35"], &["--speed", "[5, 70]", "-35"]),
        (vec!["--run", "1e9"], &["--run", "[0.01, 600]"]),
        (
            vec!["--actuator-lag", "1e9"],
            &["--actuator-lag", "[0, 500]"],
        ),
        (vec!["--out", "/proc/nope/t.json"], &["--out", "/proc/nope"]),
        (
            vec!["--plant", &bad_plant, "--out", &keep],
            &["bad.toml", "line 2", "actuator.lag_ms", "[0, 500]"],
        ),
    ];
    for (args, wanted) in cases {
        let output = processes
            .command("vehicle-sim")
            .args(&args)
            .output()
            .expect("run vehicle-sim");
        let stderr = String::from_utf8_lossy(&output.stderr).trim().to_owned();
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{args:?}: one line: {stderr}");
        for part in wanted {
            assert!(
                stderr.contains(part),
                "{args:?}: {part:?} missing in {stderr}"
            );
        }
        // Refused before the run: a run prints its verdict on stdout.
        assert!(output.stdout.is_empty(), "{args:?} ran");
    }
    assert_eq!(
        std::fs::read_to_string(&existing).unwrap(),
        "the previous run"
    );
}
