//! The end of a run: write the actual trajectory and judge it with the
//! planner's verifier (path constraints: tube, slips, steering limits).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use cis_core::model::slip_angles_rad;
use cis_core::plant::{PlantCounters, PlantSettings};
use cis_core::sensor::SensorSettings;
use cis_core::verify::{check_trajectory, VerifierSetup};
use cis_core::wire::CandidateSide;
use cis_core::{DrivableTube, Horizon, VerifierTolerances};
use serde_json::json;

use cis_transport::receiver::ReceiveCounters;

use crate::judged::{Basis, Stretch};
use crate::remote::SourceCounts;
use crate::Sample;

/// What the run counted: commands by kind, fallback brake requests, the
/// plant's corrections, and the time the steering was held on stale commands.
pub struct RunCounts {
    pub kinds: BTreeMap<&'static str, u64>,
    /// Commands by source: the local planner, remote peers (applied, refused).
    pub sources: SourceCounts,
    pub brake_requests: u64,
    pub plant: PlantCounters,
    pub stale_command_s: f64,
    /// Malformed command and tube messages (typed decode errors, logged).
    pub rejected_messages: u64,
    /// Repeated or backwards sequence numbers, dropped.
    pub dropped_sequences: u64,
    /// What the tube topic delivered (valid, rejected).
    pub tubes: ReceiveCounters,
}

/// What the run simulated, echoed in the report.
pub struct Setup<'a> {
    pub plant: &'a PlantSettings,
    pub sensor: &'a SensorSettings,
    pub plant_file: Option<&'a Path>,
}

/// Checks, before the run, that `out` and the CSV beside it can be written:
/// the directory is created and a probe file written and removed there; an
/// existing file is opened for appending, never truncated.
pub fn check_writable(out: &Path) -> Result<(), OutError> {
    let refused = |problem: String| OutError {
        out: out.to_path_buf(),
        problem,
    };
    let dir = out.parent().filter(|d| !d.as_os_str().is_empty());
    if let Some(dir) = dir {
        std::fs::create_dir_all(dir)
            .map_err(|e| refused(format!("cannot create {}: {e}", dir.display())))?;
    }
    let probe = sibling(out, "probe");
    std::fs::write(&probe, b"")
        .map_err(|e| refused(format!("cannot write in its directory: {e}")))?;
    std::fs::remove_file(&probe).ok();
    for path in [out.to_path_buf(), out.with_extension("csv")] {
        if path.is_dir() {
            return Err(refused(format!("{} is a directory", path.display())));
        }
        if path.exists() {
            std::fs::OpenOptions::new()
                .append(true)
                .open(&path)
                .map_err(|e| refused(format!("cannot write {}: {e}", path.display())))?;
        }
    }
    Ok(())
}

/// `--out` cannot be written: the run would be lost.
#[derive(Debug, thiserror::Error)]
#[error("--out {}: {problem}", out.display())]
pub struct OutError {
    pub out: PathBuf,
    pub problem: String,
}

/// The end of a run's files could not be written. The cause is in the
/// message (not a `source`), so that a chain prints it once.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("cannot create {}: {cause}", dir.display())]
    Dir { dir: PathBuf, cause: std::io::Error },
    #[error("cannot write {}: {cause}", path.display())]
    File {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("cannot write {}: {cause}", path.display())]
    Csv { path: PathBuf, cause: csv::Error },
}

/// A hidden file beside `path`, for this process.
fn sibling(path: &Path, what: &str) -> std::path::PathBuf {
    let name = path
        .file_name()
        .map_or_else(Default::default, |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.{what}-{}", std::process::id()))
}

/// Writes `contents` to `path` through a file beside it and a rename, so
/// that a failed write leaves any previous file whole.
fn replace_file(path: &Path, contents: &[u8]) -> Result<(), WriteError> {
    let temporary = sibling(path, "tmp");
    std::fs::write(&temporary, contents)
        .and_then(|()| std::fs::rename(&temporary, path))
        .map_err(|e| {
            std::fs::remove_file(&temporary).ok();
            WriteError::File {
                path: path.to_path_buf(),
                cause: e,
            }
        })
}

/// Writes `out` (JSON) and a CSV beside it, prints the outcome, and returns
/// whether the car stayed inside the tube within every path limit. The
/// verdict is on the true state, never the measured one.
pub fn finish(
    out: &Path,
    samples: &[Sample],
    stretches: &[Stretch],
    setup: &Setup<'_>,
    counts: &RunCounts,
) -> Result<bool, WriteError> {
    let settings = setup.plant;
    let RunCounts {
        kinds,
        sources,
        brake_requests,
        plant: counters,
        stale_command_s,
        rejected_messages,
        dropped_sequences,
        tubes,
    } = counts;
    // The true slips: the true state (wheel angles) on the true car's
    // geometry (a CG shift moves the axles).
    let model = settings.params;
    let rows: Vec<TrajectoryRow> = samples
        .iter()
        .map(|s| TrajectoryRow::new(s.t_s, &s.state, slip_angles_rad(&model, &s.state)))
        .collect();
    let judged = judge(samples, stretches, &model, settings);
    let (inside, peak, worst) = if judged.is_empty() {
        let peak = rows
            .iter()
            .flat_map(|r| [r.alpha_f_deg.abs(), r.alpha_r_deg.abs()])
            .fold(0.0, f64::max);
        let reason = no_tube_reason(!stretches.is_empty(), tubes);
        (None, peak, Some(reason))
    } else {
        let inside = judged.iter().all(|j| j.inside);
        let peak = judged.iter().map(|j| j.peak_slip_deg).fold(0.0, f64::max);
        let worst = judged.iter().find_map(|j| j.worst.clone());
        (Some(inside), peak, worst)
    };
    let braking_s = counters.braking_steps as f64 * settings.step_s;
    let final_tube = judged.last().map(|j| j.tube);
    let final_lane = judged.last().map(|j| side_name(j.side));
    let report = json!({
        "dt_s": 0.01,
        "columns": TrajectoryRow::COLUMNS,
        "trajectory": rows.iter().map(TrajectoryRow::values).collect::<Vec<_>>(),
        "inside_tube": inside,
        "peak_slip_deg": peak,
        "largest_violation": worst,
        "commands": kinds,
        "command_sources": sources,
        "tubes_received": tubes.received,
        "tubes_rejected": tubes.rejected,
        "brake_requests": brake_requests,
        "braking_s": braking_s,
        "clamped_rate_commands": counters.clamped_rates,
        "angle_limited_steps": counters.angle_limited_steps,
        "rejected_commands": counters.rejected_commands,
        "stale_command_s": stale_command_s,
        "rejected_messages": rejected_messages,
        "dropped_sequences": dropped_sequences,
        "plant_file": setup.plant_file.map(|p| p.display().to_string()),
        "plant": settings,
        "sensor": setup.sensor,
        "judged_lane": final_lane,
        "judged_stretches": judged.iter().map(JudgedStretch::json).collect::<Vec<_>>(),
        "tube": final_tube.map(|t| json!({ "left": t.left, "right": t.right })),
    });
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| WriteError::Dir {
            dir: dir.to_path_buf(),
            cause: e,
        })?;
    }
    replace_file(out, report.to_string().as_bytes())?;
    let csv_path = out.with_extension("csv");
    let csv = csv_bytes(&rows).map_err(|e| WriteError::Csv {
        path: csv_path.clone(),
        cause: e,
    })?;
    replace_file(&csv_path, &csv)?;

    let verdict_text = match inside {
        Some(true) => "INSIDE the tube, every path limit held".to_owned(),
        Some(false) => format!(
            "LEFT the tube or broke a limit: {}",
            worst.clone().unwrap_or_default()
        ),
        None => format!("not judged: {}", worst.clone().unwrap_or_default()),
    };
    println!("vehicle-sim: {} samples, {verdict_text}", samples.len());
    if !judged.is_empty() {
        println!("vehicle-sim: judged against {}", judged_text(&judged));
    }
    println!("vehicle-sim: actual peak slip {peak:.3} deg; commands {kinds:?}; sources: local {} applied, remote {} applied, {} refused; brake requests {brake_requests}, braking {braking_s:.2} s; clamped {}; steering held on stale commands {stale_command_s:.2} s", sources.local_applied, sources.remote_applied, sources.remote_refused, counters.clamped_rates);
    println!(
        "vehicle-sim: wrote {} and {}",
        out.display(),
        csv_path.display()
    );
    Ok(inside == Some(true))
}

/// One stretch of the run judged against its lane's tube.
struct JudgedStretch<'a> {
    side: Option<CandidateSide>,
    basis: Basis,
    from_s: f64,
    to_s: f64,
    tube: &'a DrivableTube,
    inside: bool,
    peak_slip_deg: f64,
    /// The largest violation, its point counted from the run's start.
    worst: Option<String>,
}

impl JudgedStretch<'_> {
    fn json(&self) -> serde_json::Value {
        json!({
            "lane": side_name(self.side),
            "basis": self.basis.name(),
            "from_s": self.from_s,
            "to_s": self.to_s,
            "inside_tube": self.inside,
            "peak_slip_deg": self.peak_slip_deg,
            "largest_violation": self.worst,
        })
    }
}

fn side_name(side: Option<CandidateSide>) -> &'static str {
    side.map_or("plain_road", CandidateSide::name)
}

/// Each stretch's samples checked by the planner's verifier against its
/// tube; a stretch whose tube is invalid is left out (logged).
fn judge<'a>(
    samples: &[Sample],
    stretches: &'a [Stretch],
    model: &cis_core::VehicleParams,
    settings: &PlantSettings,
) -> Vec<JudgedStretch<'a>> {
    let start_of = |cycle: u64| {
        samples
            .iter()
            .position(|s| s.t_s + 1e-9 >= cycle as f64 * CYCLE_S)
            .unwrap_or(samples.len())
    };
    let mut judged = Vec::new();
    for (i, stretch) in stretches.iter().enumerate() {
        let from = if i == 0 {
            0
        } else {
            start_of(stretch.from_cycle)
        };
        let to = stretches
            .get(i + 1)
            .map_or(samples.len(), |next| start_of(next.from_cycle));
        if i > 0 && to <= from {
            // A switch planned for after the run's last sample.
            continue;
        }
        if let Err(e) = stretch
            .tube
            .validate(cis_core::tube::DEFAULT_MAX_QUADRANGLES)
        {
            tracing::error!(
                lane = side_name(stretch.side),
                "cannot judge the run: the received tube is invalid: {e}"
            );
            continue;
        }
        let trajectory: Vec<_> = samples[from..to].iter().map(|s| s.state).collect();
        let setup = VerifierSetup {
            params: model,
            limits: &settings.limits,
            horizon: &Horizon::default(),
            tube: &stretch.tube,
            four_wheel: settings.four_wheel,
            tolerances: &VerifierTolerances::default(),
        };
        let verdict = check_trajectory(&setup, &trajectory);
        let worst = verdict.largest_violation().map(|v| {
            let mut v = *v;
            v.at += from;
            v.to_string()
        });
        let time = |k: usize| samples.get(k).map_or(0.0, |s| s.t_s);
        judged.push(JudgedStretch {
            side: stretch.side,
            basis: stretch.basis,
            from_s: time(from),
            to_s: time(to.saturating_sub(1)),
            tube: &stretch.tube,
            inside: verdict.feasible,
            peak_slip_deg: verdict.peak_slip_deg,
            worst,
        });
    }
    judged
}

/// "the inside lane (decided)", or each stretch with its times.
fn judged_text(judged: &[JudgedStretch<'_>]) -> String {
    let lane = |j: &JudgedStretch<'_>| match j.side {
        Some(side) => format!(
            "the {} lane ({})",
            side.name(),
            j.basis.name().replace('_', " ")
        ),
        None => "the plain road (no candidate lane)".to_owned(),
    };
    match judged {
        [only] => lane(only),
        _ => judged
            .iter()
            .map(|j| format!("{} from {:.2} to {:.2} s", lane(j), j.from_s, j.to_s))
            .collect::<Vec<_>>()
            .join(", then "),
    }
}

/// A planning cycle, s.
const CYCLE_S: f64 = 0.1;

/// One row of the actual trajectory (the CSV's columns, in order; the
/// JSON's rows as arrays): SI units and radians, slips in degrees.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrajectoryRow {
    #[serde(rename = "t")]
    pub t_s: f64,
    #[serde(rename = "x")]
    pub x_m: f64,
    #[serde(rename = "y")]
    pub y_m: f64,
    #[serde(rename = "psi")]
    pub psi_rad: f64,
    #[serde(rename = "u")]
    pub u_m_s: f64,
    #[serde(rename = "v")]
    pub v_m_s: f64,
    #[serde(rename = "omega")]
    pub omega_rad_s: f64,
    #[serde(rename = "delta_f")]
    pub delta_f_rad: f64,
    #[serde(rename = "delta_r")]
    pub delta_r_rad: f64,
    pub alpha_f_deg: f64,
    pub alpha_r_deg: f64,
}

impl TrajectoryRow {
    /// The column names, as the CSV header and the JSON's `columns`.
    pub const COLUMNS: [&'static str; 11] = [
        "t",
        "x",
        "y",
        "psi",
        "u",
        "v",
        "omega",
        "delta_f",
        "delta_r",
        "alpha_f_deg",
        "alpha_r_deg",
    ];

    /// The row at time `t_s` of `state` (`[x, y, psi, u, v, omega, delta_f,
    /// delta_r]`) with its slip angles, rad.
    pub fn new(t_s: f64, state: &[f64; 8], [alpha_f_rad, alpha_r_rad]: [f64; 2]) -> Self {
        let [x_m, y_m, psi_rad, u_m_s, v_m_s, omega_rad_s, delta_f_rad, delta_r_rad] = *state;
        Self {
            t_s,
            x_m,
            y_m,
            psi_rad,
            u_m_s,
            v_m_s,
            omega_rad_s,
            delta_f_rad,
            delta_r_rad,
            alpha_f_deg: alpha_f_rad.to_degrees(),
            alpha_r_deg: alpha_r_rad.to_degrees(),
        }
    }

    /// The row's values in column order.
    pub fn values(&self) -> [f64; 11] {
        [
            self.t_s,
            self.x_m,
            self.y_m,
            self.psi_rad,
            self.u_m_s,
            self.v_m_s,
            self.omega_rad_s,
            self.delta_f_rad,
            self.delta_r_rad,
            self.alpha_f_deg,
            self.alpha_r_deg,
        ]
    }
}

/// The CSV of `rows`: the header, then one line per row.
pub fn csv_bytes(rows: &[TrajectoryRow]) -> Result<Vec<u8>, csv::Error> {
    let mut writer = csv::Writer::from_writer(Vec::new());
    for row in rows {
        writer.serialize(row)?;
    }
    if rows.is_empty() {
        // serde writes the header with the first row; an empty run keeps it.
        writer.write_record(TrajectoryRow::COLUMNS)?;
    }
    writer
        .into_inner()
        .map_err(|e| csv::Error::from(std::io::Error::other(e.to_string())))
}

/// Why the run could not be judged, from what the tube topic delivered.
fn no_tube_reason(received_invalid: bool, tubes: &ReceiveCounters) -> String {
    match (received_invalid, tubes.rejected) {
        (true, _) => "the tubes received were invalid (see the log)".to_owned(),
        (false, 0) => "no tube was received".to_owned(),
        (false, rejected) => format!(
            "no valid tube: all {rejected} tube messages received were rejected (see the log)"
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_csv_has_the_columns_in_order_and_reads_back() {
        let state = [1.0, -2.5, 0.01, 35.0, 0.5, -0.07, 0.002, 0.0];
        let rows = [
            TrajectoryRow::new(0.0, &state, [0.01, -0.02]),
            TrajectoryRow::new(0.01, &state, [1e-7, 0.0]),
        ];
        let text = String::from_utf8(csv_bytes(&rows).unwrap()).unwrap();
        let mut lines = text.lines();
        assert_eq!(
            lines.next(),
            Some("t,x,y,psi,u,v,omega,delta_f,delta_r,alpha_f_deg,alpha_r_deg")
        );
        assert_eq!(lines.count(), 2);
        let read: Vec<TrajectoryRow> = csv::Reader::from_reader(text.as_bytes())
            .deserialize()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(read, rows);
        assert_eq!(read[0].values()[1..9], state);
        let empty = String::from_utf8(csv_bytes(&[]).unwrap()).unwrap();
        assert_eq!(empty, format!("{}\n", TrajectoryRow::COLUMNS.join(",")));
    }

    #[test]
    fn an_out_path_that_is_a_directory_is_refused_by_name() {
        let dir = std::env::temp_dir().join(format!("cis-out-dir-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let error = check_writable(&dir).unwrap_err();
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(error.out, dir);
        assert_eq!(
            error.to_string(),
            format!("--out {0}: {0} is a directory", dir.display())
        );
    }
}
