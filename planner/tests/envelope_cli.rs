//! The `cis envelope` command line: what it writes, and its refusals.

use std::process::Command;

fn cis(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_cis"))
        .args(args)
        .output()
        .expect("run cis")
}

#[test]
fn a_small_grid_writes_every_cell_and_a_map() {
    let out_dir = std::env::temp_dir().join(format!("cis-envelope-{}", std::process::id()));
    let out = cis(&[
        "envelope",
        "--distance-from",
        "40",
        "--distance-to",
        "100",
        "--distance-step",
        "30",
        "--speed-from",
        "20",
        "--speed-to",
        "35",
        "--speed-step",
        "15",
        "--side",
        "outside",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(out_dir.join("envelope.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["solver"], "sqp");
    let maps = v["maps"].as_array().unwrap();
    assert_eq!(maps.len(), 1);
    assert_eq!(maps[0]["side"], "outside");
    let cells = maps[0]["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 6);
    for cell in cells {
        for field in [
            "distance_m",
            "speed_m_s",
            "feasible",
            "peak_slip_deg",
            "iterations",
            "solve_ms",
            "braking",
        ] {
            assert!(cell.get(field).is_some(), "{field} missing in {cell}");
        }
        // A peak only for verified plans.
        assert_eq!(
            cell["feasible"].as_bool().unwrap(),
            cell["peak_slip_deg"].is_f64()
        );
        // Braking avoids exactly where the obstacle lies beyond the boundary.
        let speed = cell["speed_m_s"].as_f64().unwrap();
        let boundary = 2.46 + speed * 0.2 + speed * speed / (2.0 * 0.8 * 9.81);
        let beyond = cell["distance_m"].as_f64().unwrap() > boundary;
        assert_eq!(
            cell["braking"]["avoids"].as_bool().unwrap(),
            beyond,
            "{cell}"
        );
    }
    let svg = std::fs::read_to_string(out_dir.join("envelope-r500-outside-front.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("braking-only boundary"));
    assert!(svg.contains("no verified plan") && svg.contains("peak slip [deg]"));
    std::fs::remove_dir_all(out_dir).ok();
}

#[test]
fn bad_flags_name_the_flag_and_value() {
    for (args, expected) in [
        (
            vec!["--distance-step", "0"],
            "--distance-step 0: must be positive",
        ),
        (
            vec!["--distance-from", "2"],
            "--distance-from 2: must be in [5, 150]",
        ),
        (
            vec!["--speed-to", "80"],
            "--speed-to 80: must be in [5, 70]",
        ),
        (
            vec!["--speed-from", "30", "--speed-to", "25"],
            "--speed-to 25: must not be below --speed-from 30",
        ),
        (
            vec!["--brake-delay", "-1"],
            "--brake-delay -1: must be in [0, 2] s",
        ),
        (
            vec!["--brake-fraction", "1.5"],
            "--brake-fraction 1.5: must be in (0, 1]",
        ),
        (vec!["--jobs", "0"], "--jobs 0: must be at least 1"),
        (vec!["--radius", "500,5"], "5 m must be in [20, 100000]"),
        (
            vec!["--radius", "wide"],
            "`wide` is neither metres nor `straight`",
        ),
    ] {
        let out = cis(&[
            &["envelope", "--out", "/nonexistent/never-written"],
            args.as_slice(),
        ]
        .concat());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
    }
    let help = cis(&["envelope", "--help"]);
    let text = String::from_utf8_lossy(&help.stdout);
    for range in ["[5, 150]", "[5, 70]", "[0, 2]", "(0, 1]", "[20, 100000]"] {
        assert!(text.contains(range), "help lacks {range}: {text}");
    }
}
