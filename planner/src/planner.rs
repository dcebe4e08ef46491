//! The planner: validates the inputs, builds the OCP, runs IPOPT (cold or
//! warm-started from the previous plan shifted by one interval) and has the
//! independent verifier judge the result.

use std::time::Instant;

use cis_core::state::{check_state, StateVector, SteeringRates, DELTA_F, DELTA_R, U, X, Y};
use cis_core::steady::steady_cornering;
use cis_core::tube::DEFAULT_MAX_QUADRANGLES;
use cis_core::verify::{verify_actuated, VerifierSetup};
use cis_core::DrivableTube;

use crate::error::PlanError;
use crate::ipopt::{IpoptSolver, Multipliers, OptionValue};
use crate::ocp::eval::{ensure_values, ProblemData, Workspace};
use crate::ocp::layout::{EdgeRows, Layout, SlipRows};
use crate::ocp::Ocp;
use crate::options::{ConstraintForm, IpoptOption, ObjectiveForm, PlannerOptions, SolverKind};
use crate::plan::{Plan, PlanStatus, SolveInfo, SolvedBy, WarmStart};
use crate::sqp::{SolveStops, Sqp, SqpStatus};

/// The solver behind a planner.
enum Backend {
    /// Separate applications for cold and warm solves: IPOPT reads most
    /// options only when an application first optimises, so the warm-start
    /// settings are fixed per application.
    Ipopt {
        cold: IpoptSolver,
        warm: IpoptSolver,
    },
    /// The SQP, with IPOPT (cold) behind it for the solves the SQP does
    /// not finish (iteration limit, a collapsed trust region, a failed QP).
    Sqp {
        sqp: Box<Sqp>,
        fallback: IpoptSolver,
    },
}

/// A reusable planner: one layout, one workspace and one solver, so
/// repeated solves (the MPC loop) reuse all buffers.
pub struct Planner {
    options: PlannerOptions,
    layout: Layout,
    workspace: Workspace,
    backend: Backend,
    start: Vec<f64>,
    /// The last tube that passed validation.
    validated_tube: Option<DrivableTube>,
    /// The steering actuator's actual rates at the next plan's start (with
    /// a modelled lag; set by the caller that tracks them).
    actuator_rates: SteeringRates,
}

/// How a solve treats the tube: strictly (with the back-off), or as a
/// recovery funnel from wherever the car is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TubeMode {
    Strict,
    Recovery,
}

/// The time over which a recovery plan must bring the car back into the
/// tube, s.
pub const RECOVERY_RETURN_S: f64 = 1.0;

/// The funnel's width beyond the start's excess, m. Zero: with room
/// beyond it, recovery plans rode the funnel's edge outwards and the
/// excess grew from cycle to cycle.
const RECOVERY_ALLOWANCE_M: f64 = 0.0;

/// A steering angle this close to steady cornering's needs no steer-back
/// guess (the seed's start differs from the target lane's by 4e-5 rad).
const STEADY_STEER_TOLERANCE_RAD: f64 = 1e-3;

/// IPOPT settings, chosen by measurement (README, Performance).
fn new_solver(options: &PlannerOptions, warm: bool) -> Result<IpoptSolver, PlanError> {
    let mut settings = vec![
        // Exact second derivatives through RK4 would cost more than they
        // save here; the quasi-Newton update converges in about 30 iterations.
        (
            "hessian_approximation",
            OptionValue::Str("limited-memory".into()),
        ),
        ("limited_memory_max_history", OptionValue::Int(6)),
        // The quasi-Newton update as extra rows of the one factorised KKT
        // system, instead of Sherman-Morrison with 2 x history extra solves
        // per iteration: 287 -> 155 ms on the seed.
        (
            "limited_memory_aug_solver",
            OptionValue::Str("extended".into()),
        ),
        // SCOTCH nested dissection: 155 -> 108 ms on the seed, against AMD
        // (which was 30% faster than MUMPS's automatic choice) on this KKT
        // of dense control prefixes per point.
        ("mumps_pivot_order", OptionValue::Int(3)),
        ("mu_strategy", OptionValue::Str("adaptive".into())),
        ("tol", OptionValue::Num(options.tolerance)),
        (
            "constr_viol_tol",
            OptionValue::Num(options.constraint_tolerance),
        ),
        ("max_iter", OptionValue::Int(options.max_iterations as i32)),
        ("print_level", OptionValue::Int(options.print_level)),
        ("sb", OptionValue::Str("yes".into())),
    ];
    if warm {
        settings.push(("warm_start_init_point", OptionValue::Str("yes".into())));
        for name in [
            "warm_start_bound_push",
            "warm_start_bound_frac",
            "warm_start_slack_bound_push",
            "warm_start_slack_bound_frac",
            "warm_start_mult_bound_push",
        ] {
            settings.push((name, OptionValue::Num(options.warm_start_push)));
        }
        settings.push(("mu_init", OptionValue::Num(options.warm_start_mu_init)));
    }
    let mut solver = IpoptSolver::new(&settings)?;
    for (name, value) in &options.ipopt_options {
        let value = match value {
            IpoptOption::Str(s) => OptionValue::Str(s.clone()),
            IpoptOption::Num(v) => OptionValue::Num(*v),
            IpoptOption::Int(v) => OptionValue::Int(*v),
        };
        solver.set_option(name, value)?;
    }
    Ok(solver)
}

impl Planner {
    pub fn new(options: PlannerOptions) -> Result<Self, PlanError> {
        options
            .robust
            .validate()
            .map_err(|e| PlanError::UnsupportedOptions(format!("robust options: {e}")))?;
        let layout = Layout::new(&options);
        let workspace = Workspace::new(&layout);
        let start = vec![0.0; layout.variables];
        let backend = match options.solver {
            SolverKind::Ipopt => Backend::Ipopt {
                cold: new_solver(&options, false)?,
                warm: new_solver(&options, true)?,
            },
            SolverKind::Sqp => {
                let per_point = ConstraintForm::PerPoint;
                if options.objective != ObjectiveForm::Epigraph
                    || options.slip_constraints != per_point
                    || options.edge_constraints != per_point
                {
                    return Err(PlanError::UnsupportedOptions(
                        "the SQP solver takes the epigraph objective with per-point slip and edge rows; use --solver ipopt for the others".into(),
                    ));
                }
                let settings = crate::sqp::SqpSettings {
                    max_iterations: options.max_iterations,
                    ..Default::default()
                };
                Backend::Sqp {
                    sqp: Box::new(Sqp::new(&options, settings)),
                    fallback: new_solver(&options, false)?,
                }
            }
        };
        Ok(Self {
            backend,
            options,
            layout,
            workspace,
            start,
            validated_tube: None,
            actuator_rates: [0.0, 0.0],
        })
    }

    /// The model to plan with from now on: the vehicle (e.g. estimated
    /// grip) and the actuator's lag.
    pub fn set_model(&mut self, params: cis_core::VehicleParams, actuator_lag_s: f64) {
        self.options.params = params;
        self.options.robust.actuator_lag_s = actuator_lag_s;
    }

    /// The actual steering rates at the next plan's start, for a modelled
    /// actuator lag (ignored without one).
    pub fn set_actuator_rates(&mut self, rates: SteeringRates) {
        self.actuator_rates = rates;
    }

    pub fn options(&self) -> &PlannerOptions {
        &self.options
    }

    /// Changes the anytime bound on a cold solve's wall time.
    pub fn set_cold_time_budget(&mut self, budget: Option<std::time::Duration>) {
        self.options.time_budget.cold = budget;
    }

    /// Changes the bound on each solve's wall time.
    pub fn set_max_solve_time(&mut self, limit: Option<std::time::Duration>) {
        self.options.max_solve_time = limit;
    }

    /// Plans from `initial_state` in `tube`. With `warm_start`, the previous
    /// plan shifted by one interval is the initial guess, with its multipliers.
    pub fn solve(
        &mut self,
        initial_state: &StateVector,
        tube: &DrivableTube,
        warm_start: Option<&Plan>,
    ) -> Result<Plan, PlanError> {
        match warm_start {
            None => {
                let guess = self.steer_back_guess(initial_state, tube);
                self.solve_from_guess(initial_state, tube, &guess)
            }
            Some(previous) => {
                let (x, multipliers) = self.shifted(previous)?;
                self.run(initial_state, tube, x, Some(multipliers), TubeMode::Strict)
            }
        }
    }

    /// The cold guess: steer at the rate limit back to the steering angles of
    /// steady cornering in the target lane, then hold them. From the seed's
    /// steady start this is all zeros; from a car caught mid-manoeuvre (a
    /// restarted planner, a held steering angle) it keeps the guess's
    /// trajectory near the road instead of spinning it out of the tube.
    pub fn steer_back_guess(&self, state: &StateVector, tube: &DrivableTube) -> Vec<SteeringRates> {
        let mut guess = vec![[0.0, 0.0]; self.layout.intervals];
        let Ok(target) = steady_cornering(
            &self.options.params,
            state[U],
            tube.target_lane.curvature_1_m(),
        ) else {
            return guess; // the solve reports the bad state or curvature
        };
        let limits = &self.options.limits;
        let axes = [
            (DELTA_F, target.delta_f_rad, limits.front_rate_max_rad_s),
            (DELTA_R, target.delta_r_rad, limits.rear_rate_max_rad_s),
        ];
        let interval_s = self.options.horizon.interval_s();
        for (axis, &(index, target_rad, rate_max)) in axes.iter().enumerate().take(self.layout.axes)
        {
            let mut angle = state[index];
            if (target_rad - angle).abs() <= STEADY_STEER_TOLERANCE_RAD {
                continue; // already steering as in steady cornering
            }
            for rates in guess.iter_mut() {
                let rate = ((target_rad - angle) / interval_s).clamp(-rate_max, rate_max);
                rates[axis] = if rate.is_finite() { rate } else { 0.0 };
                angle += rates[axis] * interval_s;
            }
        }
        guess
    }

    /// Cold solve from the given steering-rate guess (one per interval).
    pub fn solve_from_guess(
        &mut self,
        initial_state: &StateVector,
        tube: &DrivableTube,
        guess: &[SteeringRates],
    ) -> Result<Plan, PlanError> {
        let x = self.guess_point(guess)?;
        self.run(initial_state, tube, x, None, TubeMode::Strict)
    }

    /// The soft-constrained recovery solve, for a car outside the tube or a
    /// problem with no feasible plan: no back-off, and the tube relaxed by
    /// the start's excess, shrinking to nothing over [`RECOVERY_RETURN_S`]
    /// (a funnel back into the tube). Where even that is infeasible, the
    /// SQP's elastic mode ends at the least violation it finds and the
    /// lowest peak there. The verifier judges the result against the real
    /// tube: `Ok` only if it holds every constraint; otherwise the rejected
    /// plan is the recovery, never to be commanded as a plan.
    pub fn solve_recovery(
        &mut self,
        initial_state: &StateVector,
        tube: &DrivableTube,
        guess: &[SteeringRates],
    ) -> Result<Plan, PlanError> {
        let x = self.guess_point(guess)?;
        self.run(initial_state, tube, x, None, TubeMode::Recovery)
    }

    fn guess_point(&self, guess: &[SteeringRates]) -> Result<Vec<f64>, PlanError> {
        if guess.len() != self.layout.intervals || guess.iter().flatten().any(|v| !v.is_finite()) {
            return Err(PlanError::InvalidWarmStart(format!(
                "the guess needs {} finite steering-rate pairs, got {}",
                self.layout.intervals,
                guess.len()
            )));
        }
        let mut x = vec![0.0; self.layout.variables];
        for (j, rates) in guess.iter().enumerate() {
            for axis in 0..self.layout.axes {
                x[self.layout.control_column(axis, j)] = rates[axis];
            }
        }
        Ok(x)
    }

    fn run(
        &mut self,
        initial_state: &StateVector,
        tube: &DrivableTube,
        mut x: Vec<f64>,
        multipliers: Option<Multipliers>,
        mode: TubeMode,
    ) -> Result<Plan, PlanError> {
        let started = Instant::now();
        let build_span = tracing::info_span!("build").entered();
        check_state(initial_state)?;
        // Validation is quadratic in the quadrangles; an MPC loop sees the
        // same tube cycle after cycle, so it is checked once.
        if self.validated_tube.as_ref() != Some(tube) {
            tube.validate(DEFAULT_MAX_QUADRANGLES)?;
            self.validated_tube = Some(tube.clone());
        }
        let start_tolerance_m = match mode {
            TubeMode::Strict => self.options.verifier.tube_m,
            TubeMode::Recovery => f64::INFINITY, // the funnel starts where the car is
        };
        tube.check_start(
            [initial_state[X], initial_state[Y]],
            initial_state[U] * self.options.horizon.duration_s(),
            start_tolerance_m,
        )?;
        let terminal = steady_cornering(
            &self.options.params,
            initial_state[U],
            tube.target_lane.curvature_1_m(),
        )?;
        let mut data = ProblemData::new(&self.options, *initial_state, tube.clone(), terminal);
        data.actuator.start_rates = self.actuator_rates;
        if mode == TubeMode::Recovery {
            let excess_m = tube.distance_outside([initial_state[X], initial_state[Y]]);
            let step_s = self.options.horizon.step_s();
            for (p, offset) in data.edge_offset_m.iter_mut().enumerate() {
                let left = (1.0 - p as f64 * step_s / RECOVERY_RETURN_S).max(0.0);
                // The back-off stays: the least violation is then measured
                // against the tube the plans keep, so a recovery aims inside
                // the real tube rather than at its edge.
                *offset -= (excess_m.max(0.0) + RECOVERY_ALLOWANCE_M) * left;
            }
        }
        self.workspace.invalidate();

        if self.layout.epigraph && multipliers.is_none() {
            // Start s at the guess's own peak, inside its bounds.
            if ensure_values(&self.layout, &data, &mut self.workspace, &x) {
                let peak = self.workspace.peak_slip_deg();
                x[self.layout.epigraph_column()] = (peak + 0.1).min(data.slip_limit_deg - 1e-3);
            }
        }
        let warm = multipliers.is_some();
        self.start.copy_from_slice(&x);
        let deadline = self.options.max_solve_time.map(|limit| started + limit);
        let stops = SolveStops {
            deadline,
            budget: self
                .options
                .time_budget
                .for_start(warm)
                .map(|limit| started + limit),
        };
        let build_s = started.elapsed().as_secs_f64();
        drop(build_span);
        let solve_span = tracing::info_span!(
            "solve",
            iterations = tracing::field::Empty,
            status = tracing::field::Empty,
            warm_started = warm
        )
        .entered();
        // The SQP first, if it is the backend; IPOPT for its backend and
        // behind an SQP solve that did not finish (cold, from the same start).
        let iteration_limit = self.iteration_limit(warm);
        let attempt = match &mut self.backend {
            Backend::Sqp { sqp, .. } => Some({
                sqp.settings.max_iterations = iteration_limit;
                sqp_solve(
                    sqp,
                    &self.options,
                    &self.layout,
                    &data,
                    &self.start,
                    warm,
                    stops,
                )
            }),
            Backend::Ipopt { .. } => None,
        };
        let solution = match attempt {
            Some((sqp, end)) if !sqp_unfinished(end) || self.stopped_by_budget(end, warm) => sqp,
            attempt => {
                let (solver, multipliers) = match &mut self.backend {
                    Backend::Ipopt {
                        cold,
                        warm: warm_solver,
                    } => (if warm { warm_solver } else { cold }, multipliers.as_ref()),
                    Backend::Sqp { fallback, .. } => (fallback, None),
                };
                if let Some((sqp, end)) = &attempt {
                    tracing::info!(
                        status = ?end,
                        iterations = sqp.iterations,
                        "the SQP did not finish; IPOPT solves from the same start"
                    );
                }
                let mut ocp = Ocp {
                    layout: &self.layout,
                    data: &data,
                    workspace: &mut self.workspace,
                    options: &self.options,
                    start: &self.start,
                    multipliers,
                };
                let ipopt = solver.solve(&mut ocp, deadline)?;
                let mut solution = Solved {
                    status: ipopt.status.into(),
                    solved_by: SolvedBy::Ipopt(ipopt.status),
                    x: ipopt.x,
                    multipliers: ipopt.multipliers,
                    objective: ipopt.objective,
                    iterations: ipopt.iterations,
                    solve_time_s: ipopt.solve_time_s,
                };
                if let Some((sqp, end)) = attempt {
                    solution.iterations += sqp.iterations;
                    solution.solve_time_s += sqp.solve_time_s;
                    solution.solved_by = SolvedBy::IpoptAfterSqp {
                        sqp: end,
                        ipopt: ipopt.status,
                    };
                }
                solution
            }
        };
        solve_span.record("iterations", solution.iterations as u64);
        solve_span.record("status", solution.status.as_str());
        drop(solve_span);
        let verify_span = tracing::info_span!("verify", feasible = tracing::field::Empty).entered();
        let verify_started = Instant::now();

        let controls: Vec<SteeringRates> = (0..self.layout.intervals)
            .map(|j| crate::ocp::eval::rates(&self.layout, &solution.x, j))
            .collect();
        ensure_values(&self.layout, &data, &mut self.workspace, &solution.x);
        let setup = VerifierSetup {
            params: &self.options.params,
            limits: &self.options.limits,
            horizon: &self.options.horizon,
            tube,
            four_wheel: self.options.four_wheel,
            tolerances: &self.options.verifier,
        };
        let verdict = verify_actuated(&setup, initial_state, &data.actuator, &controls)?;
        let verify_s = verify_started.elapsed().as_secs_f64();
        verify_span.record("feasible", verdict.feasible);
        drop(verify_span);
        let plan = Plan {
            initial_state: *initial_state,
            controls,
            states: self.workspace.trajectory.clone(),
            four_wheel: self.options.four_wheel,
            peak_slip_deg: verdict.peak_slip_deg,
            info: SolveInfo {
                solved_by: solution.solved_by,
                status: solution.status,
                iterations: solution.iterations,
                solve_time_s: solution.solve_time_s,
                objective: solution.objective,
                warm_started: warm,
                build_s,
                verify_s,
            },
            verdict,
            warm: WarmStart {
                x: solution.x,
                multipliers: solution.multipliers,
            },
        };
        if plan.verdict.feasible {
            Ok(plan)
        } else {
            let reason = match plan.verdict.largest_violation() {
                Some(v) => format!("the verifier rejects the plan: {v}"),
                None => "the verifier rejects the plan".to_owned(),
            };
            Err(PlanError::Infeasible {
                status: plan.info.status,
                iterations: plan.info.iterations,
                reason,
                rejected: Box::new(plan),
            })
        }
    }

    /// Whether the SQP ended at the iteration budget (its iterate is the
    /// answer: a budget exists to keep IPOPT's longer solve out of the cycle).
    fn stopped_by_budget(&self, end: SqpStatus, warm: bool) -> bool {
        match end {
            SqpStatus::IterationLimit => self.iteration_limit(warm) < self.options.max_iterations,
            SqpStatus::TimeBudgetSpent => true,
            _ => false,
        }
    }

    /// The SQP's iteration limit for a solve that starts warm or cold.
    fn iteration_limit(&self, warm: bool) -> usize {
        self.options
            .iteration_budget
            .map_or(self.options.max_iterations, |b| {
                b.for_start(warm).min(self.options.max_iterations)
            })
    }

    /// The previous plan's point and multipliers shifted by one control
    /// interval (the last interval repeated).
    fn shifted(&self, previous: &Plan) -> Result<(Vec<f64>, Multipliers), PlanError> {
        let layout = &self.layout;
        let warm = &previous.warm;
        if previous.four_wheel != self.options.four_wheel
            || warm.x.len() != layout.variables
            || warm.multipliers.constraints.len() != layout.constraints
        {
            return Err(PlanError::InvalidWarmStart(
                "the previous plan has another formulation".into(),
            ));
        }
        let shift_columns = |v: &[f64]| {
            let mut out = v.to_vec();
            for axis in 0..layout.axes {
                let base = layout.control_column(axis, 0);
                shift_block(&mut out[base..base + layout.intervals], 1);
            }
            out
        };
        let x = shift_columns(&warm.x);
        let mut constraints = warm.multipliers.constraints.clone();
        let per_point = layout.slip_rows_per_point();
        if per_point > 0 {
            shift_block(
                &mut constraints[layout.slip_start..layout.edge_start],
                per_point * layout.steps_per_interval,
            );
        }
        match layout.edge_rows {
            EdgeRows::PerPoint => shift_block(
                &mut constraints[layout.edge_start..layout.angle_start],
                2 * layout.steps_per_interval,
            ),
            EdgeRows::IntervalKs => {
                shift_block(&mut constraints[layout.edge_start..layout.angle_start], 1)
            }
            EdgeRows::Ks => {}
        }
        if layout.slip_rows == SlipRows::IntervalKs {
            shift_block(&mut constraints[layout.slip_start..layout.edge_start], 1);
        }
        for axis in 0..layout.axes {
            let start = layout.angle_start + axis * layout.intervals;
            shift_block(&mut constraints[start..start + layout.intervals], 1);
        }
        let multipliers = Multipliers {
            lower_bounds: shift_columns(&warm.multipliers.lower_bounds),
            upper_bounds: shift_columns(&warm.multipliers.upper_bounds),
            constraints,
        };
        Ok((x, multipliers))
    }
}

/// An SQP end that IPOPT should retry: the iteration limit, a collapsed
/// trust region, a failed QP, a non-finite simulation. Not a deadline or a
/// locally infeasible problem (IPOPT would only spend longer on it).
fn sqp_unfinished(end: SqpStatus) -> bool {
    matches!(
        end,
        SqpStatus::IterationLimit
            | SqpStatus::TrustRegionCollapsed
            | SqpStatus::Qp(_)
            | SqpStatus::EvaluationFailed
    )
}

/// A solver's final point, in solver-independent terms.
struct Solved {
    status: PlanStatus,
    solved_by: SolvedBy,
    x: Vec<f64>,
    multipliers: Multipliers,
    objective: f64,
    iterations: usize,
    solve_time_s: f64,
}

/// One SQP solve from `start` (the epigraph layout's `[controls, s]`), with
/// the SQP's own end. A cold solve starts a fresh quasi-Newton matrix; a
/// warm one shifts the last solve's.
fn sqp_solve(
    sqp: &mut Sqp,
    options: &PlannerOptions,
    layout: &Layout,
    data: &ProblemData,
    start: &[f64],
    warm: bool,
    stops: SolveStops,
) -> (Solved, SqpStatus) {
    let started = Instant::now();
    if warm {
        sqp.shift();
    } else {
        sqp.forget();
    }
    let mut u = start[..layout.controls].to_vec();
    let peak = warm.then(|| start[layout.epigraph_column()]);
    let (s, info) = sqp.solve(data, &mut u, peak, stops);
    tracing::debug!(?info, "sqp solve");
    let mut x = u;
    x.push(if s.is_finite() {
        s
    } else {
        options.verifier.slip_limit_deg
    });
    let solved = Solved {
        status: info.status.into(),
        solved_by: SolvedBy::Sqp,
        x,
        multipliers: Multipliers {
            lower_bounds: vec![0.0; layout.variables],
            upper_bounds: vec![0.0; layout.variables],
            constraints: vec![0.0; layout.constraints],
        },
        objective: s,
        iterations: info.iterations,
        solve_time_s: started.elapsed().as_secs_f64(),
    };
    (solved, info.status)
}

/// Moves a block `by` elements towards its start and repeats the last
/// `by` elements (the last interval's values) at the end.
fn shift_block(block: &mut [f64], by: usize) {
    let n = block.len();
    if by == 0 || n < 2 * by {
        return;
    }
    block.copy_within(by.., 0);
    for i in n - by..n {
        block[i] = block[i - by];
    }
}

/// One-shot solve with a fresh planner: `solve(initial_state, tube, options, warm_start)`.
pub fn solve(
    initial_state: &StateVector,
    tube: &DrivableTube,
    options: &PlannerOptions,
    warm_start: Option<&Plan>,
) -> Result<Plan, PlanError> {
    Planner::new(options.clone())?.solve(initial_state, tube, warm_start)
}
