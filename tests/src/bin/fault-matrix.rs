//! Prints the fault matrix the fault tests wrote (the latest row of each
//! fault) as a Markdown table. Exit code 1 if a fault's latest run failed,
//! 2 if there are no rows (run `cargo test --release --workspace` first).

use std::collections::BTreeMap;
use std::process::ExitCode;

fn main() -> ExitCode {
    let path = cis_tests::fault::matrix_path();
    let Ok(text) = std::fs::read_to_string(&path) else {
        eprintln!(
            "fault-matrix: no rows at {}; run `cargo test --release --workspace` first",
            path.display()
        );
        return ExitCode::from(2);
    };
    let mut latest: BTreeMap<String, serde_json::Value> = BTreeMap::new();
    let mut malformed = 0;
    for line in text.lines() {
        match serde_json::from_str::<serde_json::Value>(line) {
            Ok(row) => {
                let fault = row["fault"].as_str().unwrap_or("?").to_owned();
                latest.insert(fault, row);
            }
            Err(_) => malformed += 1,
        }
    }
    let cell = |v: &serde_json::Value| match v.as_u64() {
        Some(n) => n.to_string(),
        None => "-".to_owned(),
    };
    println!("| fault | what the system did | recovery (cycles) | messages lost | result |");
    println!("|---|---|---|---|---|");
    let mut failed = 0;
    for (fault, row) in &latest {
        let passed = row["passed"].as_bool().unwrap_or(false);
        failed += usize::from(!passed);
        println!(
            "| {fault} | {} | {} | {} | {} |",
            row["behaviour"].as_str().unwrap_or_default(),
            cell(&row["recovery_cycles"]),
            cell(&row["messages_lost"]),
            if passed { "pass" } else { "FAIL" }
        );
    }
    if malformed > 0 {
        eprintln!("fault-matrix: {malformed} malformed lines skipped");
    }
    if failed > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}
