//! perception-stub at the car's speed (`--speed`, scenario `speed_m_s`):
//! the late obstacle appears 55 m ahead of where the car cruising at that
//! speed then is (the closed loop at 25 m/s: `closed_loop.rs`).

use cis_core::road::RoadSpec;
use cis_core::DrivableTube;
use cis_tests::Processes;

/// The tube with the obstacle that perception-stub prints for `args`.
fn printed_tube(processes: &Processes, args: &[&str]) -> DrivableTube {
    let output = processes
        .command("perception-stub")
        .args(args)
        .arg("--print-json")
        .output()
        .expect("run perception-stub");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("a tube")
}

#[test]
fn the_late_obstacle_appears_ahead_of_the_car_at_its_speed() {
    let processes = Processes::new("perception-speed");
    let file = processes.dir.join("slow.toml");
    std::fs::write(&file, "speed_m_s = 25.0\nobstacle_appears_s = 1.0\n").unwrap();
    let by_flag = printed_tube(&processes, &["--speed", "25", "--obstacle-appears", "1"]);
    let by_key = printed_tube(&processes, &["--scenario-file", file.to_str().unwrap()]);
    assert_eq!(by_flag, by_key);
    let seed_speed = printed_tube(&processes, &["--obstacle-appears", "1"]);
    // At 25 m/s the car is 25 m along at 1 s: the obstacle's rear at 80 m
    // (at 35 m/s, 90 m). The host lane's centre is drivable up to the
    // 1 m transition before it.
    let road = RoadSpec::default();
    let host = |arc_m: f64| road.point(arc_m, 0.0);
    assert!(by_flag.distance_outside(host(78.5)) <= 0.0);
    assert!(by_flag.distance_outside(host(85.0)) > 0.0);
    assert!(seed_speed.distance_outside(host(85.0)) <= 0.0);
    assert!(seed_speed.distance_outside(host(92.0)) > 0.0);
}
