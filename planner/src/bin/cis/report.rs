//! Text and JSON reports of a plan.

use anyhow::Context;
use cis_core::model::slip_angles_rad;
use cis_core::state::{DELTA_F, DELTA_R, X, Y};
use cis_core::{DrivableTube, VehicleParams};
use cis_planner::Plan;
use serde_json::{json, Value};

use crate::plot::TrajectoryPoint;

/// The `--json` object: exactly the documented fields.
pub fn plan_json(plan: &Plan, tube: &DrivableTube, params: &VehicleParams) -> Value {
    let dt_control_s = 0.1;
    let step_s = dt_control_s / (plan.states.len() - 1) as f64 * plan.controls.len() as f64;
    let trajectory: Vec<Value> = plan
        .states
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let [alpha_f, alpha_r] = slip_angles_rad(params, s);
            let mut row = vec![i as f64 * step_s];
            row.extend_from_slice(s);
            row.push(alpha_f.to_degrees());
            row.push(alpha_r.to_degrees());
            json!(row)
        })
        .collect();
    json!({
        "solve_status": plan.info.status.to_string(),
        "feasible": plan.feasible(),
        "peak_slip_deg": plan.peak_slip_deg,
        "iterations": plan.info.iterations,
        "solve_ms": plan.solve_ms(),
        "four_wheel": plan.four_wheel,
        "dt_control_s": dt_control_s,
        "initial_state": plan.initial_state.to_vec(),
        "controls_front_rad_s": plan.controls.iter().map(|c| c[0]).collect::<Vec<_>>(),
        "controls_rear_rad_s": plan.controls.iter().map(|c| c[1]).collect::<Vec<_>>(),
        "trajectory": trajectory,
        "tube": { "left": tube.left, "right": tube.right },
    })
}

/// Human-readable summary.
pub fn summary(plan: &Plan, label: &str) -> String {
    let verdict = &plan.verdict;
    let mut out = format!(
        "cis plan: {label}\n  verdict: {}\n  peak slip: {:.3} deg (front {:.3}, rear {:.3}; limit {:.1})\n  {}: {} in {} iterations, {:.1} ms\n",
        if plan.feasible() { "FEASIBLE (verified by re-simulation)" } else { "REJECTED by the verifier" },
        plan.peak_slip_deg,
        verdict.peak_front_slip_deg,
        verdict.peak_rear_slip_deg,
        8.0,
        plan.info.solved_by,
        plan.info.status,
        plan.info.iterations,
        plan.solve_ms(),
    );
    out.push_str("  constraint margins (worst point; negative = held):\n");
    for m in &verdict.margins {
        out.push_str(&format!(
            "    {:<24} {:>+12.4e} {:<5} {}\n",
            format!("{:?}", m.constraint),
            m.excess,
            m.constraint.unit(),
            if m.is_violated() { "VIOLATED" } else { "ok" }
        ));
    }
    out
}

/// The plot's samples, one per integration point.
pub fn trajectory_points(plan: &Plan, params: &VehicleParams) -> Vec<TrajectoryPoint> {
    let step_s = 0.1 * plan.controls.len() as f64 / (plan.states.len() - 1) as f64;
    plan.states
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let [alpha_f, alpha_r] = slip_angles_rad(params, s);
            TrajectoryPoint {
                t_s: i as f64 * step_s,
                x_m: s[X],
                y_m: s[Y],
                alpha_f_deg: alpha_f.to_degrees(),
                alpha_r_deg: alpha_r.to_degrees(),
                delta_f_deg: s[DELTA_F].to_degrees(),
                delta_r_deg: s[DELTA_R].to_degrees(),
            }
        })
        .collect()
}

/// Reads the actual trajectory written by `vehicle-sim` (rows `[t, x, y,
/// psi, u, v, omega, delta_f, delta_r, alpha_f_deg, alpha_r_deg]`).
pub fn read_actual(path: &std::path::Path) -> anyhow::Result<Vec<TrajectoryPoint>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let value: Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let rows = value["trajectory"]
        .as_array()
        .with_context(|| format!("{}: no \"trajectory\" array", path.display()))?;
    rows.iter()
        .enumerate()
        .map(|(i, row)| {
            let numbers: Option<Vec<f64>> = row
                .as_array()
                .map(|r| r.iter().filter_map(Value::as_f64).collect());
            match numbers {
                Some(n) if n.len() == 11 => Ok(TrajectoryPoint {
                    t_s: n[0],
                    x_m: n[1],
                    y_m: n[2],
                    alpha_f_deg: n[9],
                    alpha_r_deg: n[10],
                    delta_f_deg: n[7].to_degrees(),
                    delta_r_deg: n[8].to_degrees(),
                }),
                _ => Err(anyhow::anyhow!(
                    "{}: trajectory row {i} is not 11 numbers",
                    path.display()
                )),
            }
        })
        .collect()
}
