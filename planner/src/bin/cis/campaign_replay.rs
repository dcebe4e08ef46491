//! `cis campaign --only-run K`: one run replayed from its seed, with its
//! trajectory (the JSON `vehicle-sim` writes, plus the run's record) and
//! its plot.

use std::path::Path;

use anyhow::Context;
use cis_core::model::slip_angles_rad;
use cis_core::state::{DELTA_F, DELTA_R, X, Y};
use cis_planner::campaign::run::{CampaignSetup, RunOutcome};
use serde_json::json;

use crate::plot::{self, TrajectoryPoint};
use crate::report;

pub fn replay(
    setup: &CampaignSetup,
    index: u64,
    out: &Path,
    write_plant: Option<&Path>,
) -> anyhow::Result<bool> {
    let outcome = setup.run(index, &out.display().to_string())?;
    let RunOutcome {
        record,
        trace,
        plant,
    } = &outcome;
    let params = &plant.params;
    let rows: Vec<Vec<f64>> = trace
        .true_states
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let [af, ar] = slip_angles_rad(params, s);
            let mut row = vec![i as f64 * 0.01];
            row.extend_from_slice(s);
            row.extend([af.to_degrees(), ar.to_degrees()]);
            row
        })
        .collect();
    let cycles: Vec<_> = trace
        .cycles
        .iter()
        .map(|c| {
            json!({
                "cycle": c.cycle,
                "kind": format!("{:?}", c.kind).to_lowercase(),
                "status": c.status,
                "iterations": c.iterations,
                "warm_started": c.warm_started,
                "failure": c.failure,
                "brake_request": c.brake_request,
                "rates_rad_s": c.rates,
                "measured": c.measured,
                "model": c.model,
                "decision": c.decision,
            })
        })
        .collect();
    let report = json!({
        "record": record,
        "plant_settings": plant,
        "dt_s": 0.01,
        "columns": ["t", "x", "y", "psi", "u", "v", "omega", "delta_f", "delta_r", "alpha_f_deg", "alpha_r_deg"],
        "trajectory": rows,
        "cycles": cycles,
    });
    let json_path = out.join(format!("run-{index}.json"));
    std::fs::write(&json_path, report.to_string())
        .with_context(|| format!("cannot write {}", json_path.display()))?;
    let svg_path = out.join(format!("run-{index}.svg"));
    plot_run(setup, &outcome, &svg_path)?;
    if let Some(path) = write_plant {
        crate::campaign_plant::write(path, &outcome, setup)?;
    }
    let m = &record.metrics;
    println!(
        "cis campaign: run {index} {}: peak slip {:.3} deg (front {:.3}, rear {:.3}); CG outside the tube by {:.4} m; body clearance road {:.3} m, obstacle {:.3} m; spin {}; commands {} plan, {} shifted, {} fallback, {} recovery, {} brake requests",
        if record.passed { "passed" } else { "FAILED" },
        m.peak_slip_deg(),
        m.peak_front_slip_deg,
        m.peak_rear_slip_deg,
        m.worst_cg_outside_m,
        m.body_road_clearance_m,
        m.body_obstacle_clearance_m,
        if m.spin { "yes" } else { "no" },
        m.commands.plan,
        m.commands.shifted,
        m.commands.fallback,
        m.commands.recovery,
        m.commands.brake_requests,
    );
    if let Some(d) = &record.decisions {
        let clearance = m.body_traffic_clearance_m.map_or(String::new(), |c| {
            format!("; body clearance to the other vehicles {c:.3} m")
        });
        println!(
            "cis campaign: decisions {}; none_feasible cycles {}; judged in {:?}{clearance}",
            d.tally.line(),
            d.tally.none_feasible,
            d.judged_lanes
        );
    }
    println!(
        "cis campaign: plant {}",
        serde_json::to_string(&record.plant)?
    );
    println!(
        "cis campaign: wrote {} and {}",
        json_path.display(),
        svg_path.display()
    );
    Ok(record.passed)
}

fn plot_run(setup: &CampaignSetup, outcome: &RunOutcome, path: &Path) -> anyhow::Result<()> {
    let params = &outcome.plant.params;
    let actual: Vec<TrajectoryPoint> = outcome
        .trace
        .true_states
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let [af, ar] = slip_angles_rad(params, s);
            TrajectoryPoint {
                t_s: i as f64 * 0.01,
                x_m: s[X],
                y_m: s[Y],
                alpha_f_deg: af.to_degrees(),
                alpha_r_deg: ar.to_degrees(),
                delta_f_deg: s[DELTA_F].to_degrees(),
                delta_r_deg: s[DELTA_R].to_degrees(),
            }
        })
        .collect();
    let planned = outcome
        .trace
        .first_plan
        .as_ref()
        .map(|p| report::trajectory_points(p, &cis_core::VehicleParams::default()))
        .unwrap_or_default();
    let view = crate::campaign_plot::RoadView::around(&setup.scenario, &actual_xy(&actual));
    let r = &outcome.record;
    let title = format!(
        "campaign run {} ({}): mu {:.2}, lag {:.0} ms, peak slip {:.2} deg",
        r.index,
        if r.passed { "pass" } else { "FAIL" },
        r.plant.friction_mu,
        r.plant.lag_s * 1e3,
        r.peak_slip_deg
    );
    let data = plot::PlotData {
        title: &title,
        lane_lines: &view.lane_lines,
        tube_left: &view.tube_left,
        tube_right: &view.tube_right,
        obstacle: &setup.scenario.obstacle,
        planned: &planned,
        actual: Some(&actual),
        slip_limit_deg: 8.0,
    };
    Ok(plot::render_svg(path, &data)?)
}

fn actual_xy(points: &[TrajectoryPoint]) -> Vec<[f64; 2]> {
    points.iter().map(|p| [p.x_m, p.y_m]).collect()
}
