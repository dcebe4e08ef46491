//! The independent plan verifier. It re-simulates a plan from its initial
//! state and controls (it never trusts the solver's predicted states) and
//! checks every constraint of problem (15) at every integration point with
//! the exact maximum, not a smooth aggregate. A plan is feasible only when
//! this says so.

use serde::{Deserialize, Serialize};

use crate::actuator::{ActuatorModel, LagStep};
use crate::horizon::Horizon;
use crate::model::slip_angles_rad;
use crate::params::{SteeringLimits, VehicleParams};
use crate::rk4;
use crate::state::{StateVector, SteeringRates, DELTA_F, DELTA_R, OMEGA, U, V, X, Y};
use crate::steady::steady_cornering;
use crate::tube::DrivableTube;

/// How much each constraint may be exceeded and still count as held
/// (solver round-off), plus the slip limit itself.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VerifierTolerances {
    pub slip_limit_deg: f64,
    pub slip_deg: f64,
    pub tube_m: f64,
    pub steering_angle_rad: f64,
    pub steering_rate_rad_s: f64,
    pub terminal_offset_m: f64,
    pub terminal_course_rad: f64,
    pub terminal_lateral_velocity_m_s: f64,
    pub terminal_yaw_rate_rad_s: f64,
    pub terminal_steering_rad: f64,
}

impl Default for VerifierTolerances {
    fn default() -> Self {
        Self {
            slip_limit_deg: 8.0,
            slip_deg: 1e-3,
            tube_m: 1e-3,
            steering_angle_rad: 1e-6,
            steering_rate_rad_s: 1e-9,
            terminal_offset_m: 1e-2,
            terminal_course_rad: 1e-3,
            terminal_lateral_velocity_m_s: 1e-3,
            terminal_yaw_rate_rad_s: 1e-4,
            terminal_steering_rad: 1e-4,
        }
    }
}

/// One constraint family of problem (15), checked at its worst point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Constraint {
    Tube,
    FrontSlip,
    RearSlip,
    FrontSteeringAngle,
    RearSteeringAngle,
    FrontSteeringRate,
    RearSteeringRate,
    /// Front-only steering holds the rear wheels straight.
    RearSteeringLocked,
    TerminalOffset,
    TerminalCourse,
    TerminalLateralVelocity,
    TerminalYawRate,
    TerminalFrontSteering,
    TerminalRearSteering,
}

impl Constraint {
    pub fn unit(&self) -> &'static str {
        match self {
            Constraint::Tube | Constraint::TerminalOffset => "m",
            Constraint::FrontSlip | Constraint::RearSlip => "deg",
            Constraint::FrontSteeringRate | Constraint::RearSteeringRate => "rad/s",
            Constraint::TerminalLateralVelocity => "m/s",
            Constraint::TerminalYawRate => "rad/s",
            _ => "rad",
        }
    }
}

/// The worst value of one constraint: by how much it exceeds its limit
/// (negative: held with that margin), in the constraint's unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Violation {
    pub constraint: Constraint,
    pub excess: f64,
    pub tolerance: f64,
    /// Integration point (0..=300) or control interval where it is worst.
    pub at: usize,
}

impl Violation {
    pub fn is_violated(&self) -> bool {
        // NaN counts as violated.
        self.excess.is_nan() || self.excess > self.tolerance
    }
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:?} exceeded by {:.3e} {} at point {}",
            self.constraint,
            self.excess,
            self.constraint.unit(),
            self.at
        )
    }
}

/// What the verifier found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub feasible: bool,
    /// True peak |slip| over all points, front and rear, degrees.
    pub peak_slip_deg: f64,
    pub peak_front_slip_deg: f64,
    pub peak_rear_slip_deg: f64,
    /// The worst value of every constraint family.
    pub margins: Vec<Violation>,
    /// The re-simulated trajectory, 301 points.
    pub trajectory: Vec<StateVector>,
}

impl Verdict {
    /// The violated constraint with the largest excess relative to its tolerance.
    pub fn largest_violation(&self) -> Option<&Violation> {
        self.margins
            .iter()
            .filter(|m| m.is_violated())
            .max_by(|a, b| (a.excess / a.tolerance).total_cmp(&(b.excess / b.tolerance)))
    }
}

/// What a plan is checked against.
#[derive(Debug, Clone, Copy)]
pub struct VerifierSetup<'a> {
    pub params: &'a VehicleParams,
    pub limits: &'a SteeringLimits,
    pub horizon: &'a Horizon,
    pub tube: &'a DrivableTube,
    pub four_wheel: bool,
    pub tolerances: &'a VerifierTolerances,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VerifyError {
    #[error("plan has {got} control intervals, the horizon has {expected}")]
    WrongLength { got: usize, expected: usize },
    #[error("control {index} is not finite")]
    NotFinite { index: usize },
    #[error("initial state unusable: {0}")]
    State(#[from] crate::state::StateError),
    #[error("re-simulation diverged at point {at}")]
    Diverged { at: usize },
}

/// Re-simulates `controls` from `initial_state` and checks every constraint.
pub fn verify(
    setup: &VerifierSetup<'_>,
    initial_state: &StateVector,
    controls: &[SteeringRates],
) -> Result<Verdict, VerifyError> {
    verify_actuated(setup, initial_state, &ActuatorModel::IDEAL, controls)
}

/// [`verify`] with the steering actuator's lag between the commanded rates
/// (`controls`, whose limits are checked) and the rates that move the wheels.
pub fn verify_actuated(
    setup: &VerifierSetup<'_>,
    initial_state: &StateVector,
    actuator: &ActuatorModel,
    controls: &[SteeringRates],
) -> Result<Verdict, VerifyError> {
    crate::state::check_state(initial_state)?;
    let horizon = setup.horizon;
    if controls.len() != horizon.intervals {
        return Err(VerifyError::WrongLength {
            got: controls.len(),
            expected: horizon.intervals,
        });
    }
    if let Some(index) = controls
        .iter()
        .position(|c| !(c[0].is_finite() && c[1].is_finite()))
    {
        return Err(VerifyError::NotFinite { index });
    }
    let tol = setup.tolerances;
    let mut trajectory = Vec::with_capacity(horizon.steps() + 1);
    trajectory.push(*initial_state);
    let mut state = *initial_state;
    let lag = LagStep::new(actuator.lag_s, horizon.step_s());
    let mut actual_rates = actuator.start_rates;
    for step in 0..horizon.steps() {
        let command = &controls[horizon.interval_of_step(step)];
        let (mean_rates, end_rates) = lag.advance(&actual_rates, command);
        actual_rates = end_rates;
        state = rk4::step(setup.params, &state, &mean_rates, horizon.step_s());
        if !state.iter().all(|x| x.is_finite()) {
            return Err(VerifyError::Diverged { at: step + 1 });
        }
        trajectory.push(state);
    }

    let (mut margins, peaks) = path_margins(setup, &trajectory, Some(controls));
    let end = trajectory[horizon.steps()];
    let residuals = setup.tube.target_lane.terminal_residuals(&end);
    let last = horizon.steps();
    let mut terminal = |constraint, tolerance, value: f64| {
        margins.push(Violation {
            constraint,
            excess: value.abs(),
            tolerance,
            at: last,
        });
    };
    match steady_cornering(setup.params, end[U], setup.tube.target_lane.curvature_1_m()) {
        Ok(stable) => {
            terminal(
                Constraint::TerminalOffset,
                tol.terminal_offset_m,
                residuals.offset_m,
            );
            terminal(
                Constraint::TerminalCourse,
                tol.terminal_course_rad,
                residuals.course_error_rad,
            );
            terminal(
                Constraint::TerminalLateralVelocity,
                tol.terminal_lateral_velocity_m_s,
                end[V] - stable.v_m_s,
            );
            terminal(
                Constraint::TerminalYawRate,
                tol.terminal_yaw_rate_rad_s,
                end[OMEGA] - stable.omega_rad_s,
            );
            terminal(
                Constraint::TerminalFrontSteering,
                tol.terminal_steering_rad,
                end[DELTA_F] - stable.delta_f_rad,
            );
            terminal(
                Constraint::TerminalRearSteering,
                tol.terminal_steering_rad,
                end[DELTA_R] - stable.delta_r_rad,
            );
        }
        // No stable end exists in the target lane: every terminal condition fails.
        Err(_) => terminal(
            Constraint::TerminalYawRate,
            tol.terminal_yaw_rate_rad_s,
            f64::INFINITY,
        ),
    }
    Ok(verdict(margins, peaks, trajectory))
}

/// Checks a given trajectory (for example the plant's actual one, sampled
/// every 10 ms) against the path constraints: tube, slips and steering
/// angles, and the rates when the controls are given. Terminal conditions are
/// not judged: a receding-horizon run has no fixed end.
pub fn check_trajectory(setup: &VerifierSetup<'_>, trajectory: &[StateVector]) -> Verdict {
    let (margins, peaks) = path_margins(setup, trajectory, None);
    verdict(margins, peaks, trajectory.to_vec())
}

fn verdict(
    margins: Vec<Violation>,
    [peak_front, peak_rear]: [f64; 2],
    trajectory: Vec<StateVector>,
) -> Verdict {
    Verdict {
        feasible: margins.iter().all(|m| !m.is_violated()),
        peak_slip_deg: peak_front.max(peak_rear),
        peak_front_slip_deg: peak_front,
        peak_rear_slip_deg: peak_rear,
        margins,
        trajectory,
    }
}

/// Worst margins of the path constraints, and the peak |slip| front and rear.
fn path_margins(
    setup: &VerifierSetup<'_>,
    trajectory: &[StateVector],
    controls: Option<&[SteeringRates]>,
) -> (Vec<Violation>, [f64; 2]) {
    let tol = setup.tolerances;
    let limits = setup.limits;
    let mut margins = Vec::new();
    let mut worst = |constraint, tolerance, values: &mut dyn Iterator<Item = f64>| {
        let (at, excess) = values
            .enumerate()
            .fold((0, f64::NEG_INFINITY), |best, (i, x)| {
                if x.is_nan() || x > best.1 {
                    (i, x)
                } else {
                    best
                }
            });
        margins.push(Violation {
            constraint,
            excess,
            tolerance,
            at,
        });
    };
    let slips: Vec<[f64; 2]> = trajectory
        .iter()
        .map(|s| slip_angles_rad(setup.params, s).map(f64::to_degrees))
        .collect();
    let peak_front = slips.iter().map(|s| s[0].abs()).fold(0.0, f64::max);
    let peak_rear = slips.iter().map(|s| s[1].abs()).fold(0.0, f64::max);
    let containment = setup.tube.containment();
    worst(
        Constraint::Tube,
        tol.tube_m,
        &mut trajectory
            .iter()
            .map(|s| containment.distance_outside([s[X], s[Y]])),
    );
    worst(
        Constraint::FrontSlip,
        tol.slip_deg,
        &mut slips.iter().map(|s| s[0].abs() - tol.slip_limit_deg),
    );
    worst(
        Constraint::RearSlip,
        tol.slip_deg,
        &mut slips.iter().map(|s| s[1].abs() - tol.slip_limit_deg),
    );
    worst(
        Constraint::FrontSteeringAngle,
        tol.steering_angle_rad,
        &mut trajectory
            .iter()
            .map(|s| s[DELTA_F].abs() - limits.front_max_rad),
    );
    if let Some(controls) = controls {
        worst(
            Constraint::FrontSteeringRate,
            tol.steering_rate_rad_s,
            &mut controls
                .iter()
                .map(|c| c[0].abs() - limits.front_rate_max_rad_s),
        );
    }
    if setup.four_wheel {
        worst(
            Constraint::RearSteeringAngle,
            tol.steering_angle_rad,
            &mut trajectory
                .iter()
                .map(|s| s[DELTA_R].abs() - limits.rear_max_rad),
        );
        if let Some(controls) = controls {
            worst(
                Constraint::RearSteeringRate,
                tol.steering_rate_rad_s,
                &mut controls
                    .iter()
                    .map(|c| c[1].abs() - limits.rear_rate_max_rad_s),
            );
        }
    } else {
        worst(
            Constraint::RearSteeringLocked,
            0.0,
            &mut trajectory.iter().map(|s| s[DELTA_R].abs()),
        );
    }

    (margins, [peak_front, peak_rear])
}
