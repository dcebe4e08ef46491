//! The road flags are one definition (`cis_cli::road`) flattened into the
//! three binaries that build a road: their `--help` blocks are the same
//! text, and a negative radius parses and is refused by value, named.

use cis_tests::Processes;

/// The help block of `flag` (its line and description, up to the next flag).
fn help_block(help: &str, flag: &str) -> String {
    let mut lines = help.lines().skip_while(|l| {
        !l.trim_start()
            .strip_prefix(flag)
            .is_some_and(|rest| rest.is_empty() || rest.starts_with(' '))
    });
    let mut block = vec![lines
        .next()
        .unwrap_or_else(|| panic!("{flag} missing:\n{help}"))];
    block.extend(lines.take_while(|l| !l.trim_start().starts_with('-')));
    block.join("\n").trim_end().to_owned()
}

fn help(processes: &Processes, binary: &[&str]) -> String {
    let output = processes
        .command(binary[0])
        .args(&binary[1..])
        .arg("--help")
        .output()
        .expect("run --help");
    assert!(output.status.success(), "{binary:?} --help");
    String::from_utf8_lossy(&output.stdout).into_owned()
}

#[test]
fn road_flags_read_alike_and_negative_radii_are_refused_by_value() {
    let processes = Processes::new("road-flags");
    let binaries: [&[&str]; 3] = [&["cis", "plan"], &["perception-stub"], &["vehicle-sim"]];
    let helps: Vec<String> = binaries.iter().map(|b| help(&processes, b)).collect();
    for flag in ["--radius", "--straight", "--turn"] {
        let blocks: Vec<String> = helps.iter().map(|h| help_block(h, flag)).collect();
        assert!(
            blocks[0].contains("in [20, 100000]") || flag != "--radius",
            "{}",
            blocks[0]
        );
        assert!(
            blocks.iter().all(|b| *b == blocks[0]),
            "{flag} differs: {blocks:#?}"
        );
    }
    // --side exists where a lane change is chosen (not in the sim).
    assert_eq!(
        help_block(&helps[0], "--side"),
        help_block(&helps[1], "--side")
    );
    assert!(!helps[2].contains("--side"));

    let out = processes.dir.join("trajectory.json").display().to_string();
    let refusals: [&[&str]; 3] = [
        &["cis", "plan", "--radius", "-100"],
        &["perception-stub", "--radius", "-100", "--print-json"],
        &["vehicle-sim", "--radius", "-100", "--out", &out],
    ];
    for args in refusals {
        let output = processes
            .command(args[0])
            .args(&args[1..])
            .output()
            .expect("run");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{args:?}: {stderr}");
        assert!(
            stderr.contains("--radius")
                && stderr.contains("-100")
                && stderr.contains("[20, 100000]"),
            "{args:?}: {stderr}"
        );
    }
}
