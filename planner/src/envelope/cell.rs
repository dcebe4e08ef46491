//! One envelope cell: the braking check, then the scenario solved by the
//! planner and judged by the verifier.

use cis_core::body::BodyGeometry;
use cis_core::braking::{braking_avoids, BrakingError, BrakingModel, Encounter};
use cis_core::road::{generate, LaneChangeSide, RoadError, RoadSpec};
use cis_core::VehicleParams;

use super::CellResult;
use crate::{PlanError, Planner, PlannerOptions, RobustOptions, SolverKind};

/// What every cell of an envelope shares.
#[derive(Debug, Clone)]
pub struct CellSetup {
    /// The planner's options but the steering (each map sets it).
    pub options: PlannerOptions,
    pub braking: BrakingModel,
    /// Where the front bumper is: braking must stop it, not the CG.
    pub body: BodyGeometry,
    /// The road but for radius, side, obstacle and speed (each cell sets them).
    pub road: RoadSpec,
}

impl CellSetup {
    /// The seed's road and the planner as `cis plan --robust off` runs it
    /// (the default SQP, the problem's exact optimum), braking with the
    /// planner's friction and the given fraction and delay.
    pub fn seed(braking_fraction: f64, brake_delay_s: f64) -> Result<Self, BrakingError> {
        let options = PlannerOptions::builder()
            .robust(RobustOptions::OFF)
            .solver(SolverKind::Sqp)
            .max_iterations(500)
            .build();
        let braking = BrakingModel::for_vehicle(&options.params, braking_fraction, brake_delay_s)?;
        Ok(Self {
            options,
            braking,
            body: BodyGeometry::default(),
            road: RoadSpec::default(),
        })
    }

    /// The same set-up solved by `solver` (IPOPT cross-checks the SQP's
    /// edge of the envelope, slowly).
    pub fn with_solver(mut self, solver: SolverKind) -> Self {
        self.options.solver = solver;
        self
    }

    /// A planner for front-only or four-wheel steering.
    pub fn planner(&self, four_wheel: bool) -> Result<Planner, PlanError> {
        let mut options = self.options.clone();
        options.four_wheel = four_wheel;
        Planner::new(options)
    }
}

/// From the CG, which the obstacle distance is measured from, to the front bumper, m.
fn front_m(params: &VehicleParams, body: &BodyGeometry) -> f64 {
    params.front_axle_m + body.front_overhang_m
}

impl CellSetup {
    /// From the CG to the front bumper, m: braking must stop the bumper.
    pub fn front_bumper_m(&self) -> f64 {
        front_m(&self.options.params, &self.body)
    }
}

/// The closest obstacle distance (from the CG, along the lane) at which
/// braking alone still avoids a stationary obstacle at `speed_m_s`, m, on
/// a lane of radius `radius_m` (`None`: straight; the curve leaves the
/// brakes less grip at speed).
pub fn braking_boundary_m(
    setup: &CellSetup,
    radius_m: Option<f64>,
    speed_m_s: f64,
) -> Result<f64, BrakingError> {
    let stopping_m =
        setup
            .braking
            .closing_distance_on_curve_m(speed_m_s, 0.0, curvature_1_m(radius_m))?;
    Ok(setup.front_bumper_m() + stopping_m)
}

fn curvature_1_m(radius_m: Option<f64>) -> f64 {
    radius_m.map_or(0.0, |r| 1.0 / r)
}

/// A cell the grid's checks should have refused, named by its field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CellError {
    #[error(transparent)]
    Braking(#[from] BrakingError),
    #[error(transparent)]
    Road(#[from] RoadError),
}

/// Solves one cell with `planner` (its steering is the map's). Infeasible
/// cells are results; an error is a set-up the grid's checks should have
/// refused, named by its field.
pub fn solve_cell(
    planner: &mut Planner,
    setup: &CellSetup,
    road: (Option<f64>, LaneChangeSide),
    distance_m: f64,
    speed_m_s: f64,
) -> Result<CellResult, CellError> {
    let braking = braking_avoids(
        &setup.braking,
        &Encounter {
            gap_m: distance_m - setup.front_bumper_m(),
            speed_m_s,
            obstacle_speed_m_s: 0.0,
            lane_curvature_1_m: curvature_1_m(road.0),
        },
    )?;
    let mut cell = CellResult {
        distance_m,
        speed_m_s,
        feasible: false,
        peak_slip_deg: None,
        iterations: 0,
        solve_ms: 0.0,
        status: String::new(),
        reason: None,
        braking,
    };
    let spec = RoadSpec {
        radius_m: road.0,
        side: road.1,
        obstacle_m: distance_m,
        ..setup.road.clone()
    }
    .at_speed(speed_m_s, setup.options.horizon.duration_s());
    let scenario = match generate(&spec, &planner.options().params) {
        Ok(scenario) => scenario,
        // The car cannot even hold the curve at this speed: no manoeuvre.
        Err(RoadError::Steady(e)) => {
            cell.status = "no_steady_cornering".to_owned();
            cell.reason = Some(e.to_string());
            return Ok(cell);
        }
        Err(e) => return Err(e.into()),
    };
    match planner.solve(&scenario.initial_state, &scenario.tube, None) {
        Ok(plan) => {
            cell.feasible = plan.verdict.feasible;
            cell.peak_slip_deg = plan.verdict.feasible.then_some(plan.peak_slip_deg);
            cell.iterations = plan.info.iterations;
            cell.solve_ms = plan.solve_ms();
            cell.status = plan.info.status.to_string();
        }
        Err(PlanError::Infeasible {
            status,
            iterations,
            reason,
            rejected,
        }) => {
            cell.iterations = iterations;
            cell.solve_ms = rejected.solve_ms();
            cell.status = status.to_string();
            cell.reason = Some(reason);
        }
        // No plan at all (e.g. no stable end in the target lane): the
        // cell has nothing the verifier accepts; the reason says why.
        Err(e) => {
            cell.status = "no_plan".to_owned();
            cell.reason = Some(e.to_string());
        }
    }
    Ok(cell)
}
