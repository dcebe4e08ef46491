//! A thin, safe layer over `ipopt-sys` (IPOPT's C++ `TNLP` through the
//! crate's C shim). A problem implements [`Nlp`]; an [`IpoptSolver`] owns one
//! IPOPT application for problems of one shape, so that repeated solves
//! (the MPC loop) reuse it through `ReOptimizeTNLP` instead of rebuilding.
//!
//! Callbacks never unwind into C++: a panic in a callback is caught and
//! reported to IPOPT as a failed evaluation.
//!
//! Debian's IPOPT 3.11 with sequential MUMPS is not thread-safe (two
//! concurrent solves crash in MUMPS), so every call into IPOPT in this
//! process holds one global lock. Run planners in separate processes for
//! parallelism.

mod callbacks;
mod status;

use std::ffi::CString;
use std::sync::{Mutex, MutexGuard};
use std::time::Instant;

use ipopt_sys as sys;

pub use status::SolveStatus;

/// Sizes of a nonlinear program: variables, constraints, Jacobian nonzeros.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NlpSizes {
    pub variables: usize,
    pub constraints: usize,
    pub jacobian_nonzeros: usize,
    /// Nonzeros of the lower triangle of the Lagrangian Hessian; 0 when the
    /// problem leaves the Hessian to IPOPT's limited-memory approximation.
    pub hessian_nonzeros: usize,
}

/// Multipliers of a solution, used to warm-start the next solve.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Multipliers {
    pub lower_bounds: Vec<f64>,
    pub upper_bounds: Vec<f64>,
    pub constraints: Vec<f64>,
}

/// A nonlinear program `min f(x) s.t. g_l <= g(x) <= g_u, x_l <= x <= x_u`
/// with first derivatives and, optionally, a Hessian of the Lagrangian
/// `obj_factor * f + lambda^T g` (exact or the problem's own approximation).
/// Evaluations return `false` when they cannot be done.
pub trait Nlp {
    fn sizes(&self) -> NlpSizes;
    fn bounds(
        &self,
        x_lower: &mut [f64],
        x_upper: &mut [f64],
        g_lower: &mut [f64],
        g_upper: &mut [f64],
    );
    fn initial_point(&self, x: &mut [f64]);
    /// Multipliers for a warm start, if the problem has them.
    fn initial_multipliers(&self) -> Option<&Multipliers> {
        None
    }
    fn jacobian_structure(&self, rows: &mut [i32], cols: &mut [i32]);
    fn objective(&mut self, x: &[f64]) -> Option<f64>;
    fn objective_gradient(&mut self, x: &[f64], gradient: &mut [f64]) -> bool;
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> bool;
    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) -> bool;
    /// Lower-triangle structure of the Hessian (only if `hessian_nonzeros > 0`).
    fn hessian_structure(&self, _rows: &mut [i32], _cols: &mut [i32]) {}
    /// Hessian values in the order of [`Nlp::hessian_structure`].
    fn hessian_values(
        &mut self,
        _x: &[f64],
        _obj_factor: f64,
        _lambda: &[f64],
        _values: &mut [f64],
    ) -> bool {
        false
    }
}

/// An IPOPT option value.
#[derive(Debug, Clone, PartialEq)]
pub enum OptionValue {
    Str(String),
    Num(f64),
    Int(i32),
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IpoptError {
    #[error("IPOPT could not create the problem (status {0})")]
    Create(u32),
    #[error("IPOPT rejected option {name} = {value:?}")]
    InvalidOption { name: String, value: OptionValue },
    #[error("problem sizes changed from {expected:?} to {got:?}; build a new solver")]
    ShapeChanged { expected: NlpSizes, got: NlpSizes },
}

/// The outcome of one solve: the final point with its multipliers, status,
/// iterations and wall time.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    pub status: SolveStatus,
    pub x: Vec<f64>,
    pub multipliers: Multipliers,
    pub objective: f64,
    pub iterations: usize,
    pub solve_time_s: f64,
}

/// Serialises all use of IPOPT and MUMPS in this process.
static IPOPT_LOCK: Mutex<()> = Mutex::new(());

fn ipopt_lock() -> MutexGuard<'static, ()> {
    // A panic while holding the lock cannot leave IPOPT half-called (the
    // callbacks catch panics), so a poisoned lock is still usable.
    IPOPT_LOCK
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// One IPOPT application for problems of one shape.
pub struct IpoptSolver {
    problem: sys::CNLP_ProblemPtr,
    sizes: Option<NlpSizes>,
}

// The application is only touched through `&mut self`.
unsafe impl Send for IpoptSolver {}

impl IpoptSolver {
    /// Creates the IPOPT application and applies `options`.
    pub fn new(options: &[(&str, OptionValue)]) -> Result<Self, IpoptError> {
        let mut problem: sys::CNLP_ProblemPtr = std::ptr::null_mut();
        let _guard = ipopt_lock();
        // SAFETY: all callbacks are valid `extern "C"` functions; the user
        // data pointer they receive is set anew by every `cnlp_solve` call.
        let status = unsafe {
            sys::cnlp_create_problem(
                &mut problem,
                0,
                Some(callbacks::sizes),
                Some(callbacks::init),
                Some(callbacks::bounds),
                Some(callbacks::eval_f),
                Some(callbacks::eval_g),
                Some(callbacks::eval_grad_f),
                Some(callbacks::eval_jac_g),
                Some(callbacks::eval_h),
                None,
            )
        };
        if status != sys::CNLP_CreateProblemStatus_CNLP_SUCCESS || problem.is_null() {
            return Err(IpoptError::Create(status));
        }
        // SAFETY: `problem` is valid.
        unsafe { sys::cnlp_set_intermediate_callback(problem, Some(callbacks::intermediate)) };
        drop(_guard);
        let mut solver = Self {
            problem,
            sizes: None,
        };
        for (name, value) in options {
            solver.set_option(name, value.clone())?;
        }
        Ok(solver)
    }

    /// Sets one option; IPOPT's answer is checked.
    pub fn set_option(&mut self, name: &str, value: OptionValue) -> Result<(), IpoptError> {
        let invalid = || IpoptError::InvalidOption {
            name: name.to_owned(),
            value: value.clone(),
        };
        let _guard = ipopt_lock();
        let key = CString::new(name).map_err(|_| invalid())?;
        // SAFETY: `self.problem` is valid and the strings are NUL-terminated.
        let accepted = unsafe {
            match &value {
                OptionValue::Str(s) => {
                    let v = CString::new(s.as_str()).map_err(|_| invalid())?;
                    sys::cnlp_add_str_option(self.problem, key.as_ptr(), v.as_ptr())
                }
                OptionValue::Num(v) => sys::cnlp_add_num_option(self.problem, key.as_ptr(), *v),
                OptionValue::Int(v) => sys::cnlp_add_int_option(self.problem, key.as_ptr(), *v),
            }
        };
        if accepted == 0 {
            return Err(invalid());
        }
        Ok(())
    }

    /// Solves `nlp`, stopping early (status [`SolveStatus::DeadlineExceeded`])
    /// once `deadline` has passed.
    pub fn solve<P: Nlp>(
        &mut self,
        nlp: &mut P,
        deadline: Option<Instant>,
    ) -> Result<Solution, IpoptError> {
        let sizes = nlp.sizes();
        if let Some(expected) = self.sizes {
            if expected != sizes {
                return Err(IpoptError::ShapeChanged {
                    expected,
                    got: sizes,
                });
            }
        }
        self.sizes = Some(sizes);
        let _guard = ipopt_lock();
        let started = Instant::now();
        let mut context = callbacks::Context::new(nlp, deadline);
        // SAFETY: `context` outlives the call; the callbacks cast the pointer
        // back to `Context` of the same erased type.
        let result = unsafe { sys::cnlp_solve(self.problem, context.as_user_data()) };
        let solve_time_s = started.elapsed().as_secs_f64();
        let copy = |ptr: *const f64, len: usize| -> Vec<f64> {
            if ptr.is_null() {
                vec![f64::NAN; len]
            } else {
                // SAFETY: IPOPT's solution arrays have the problem's sizes.
                unsafe { std::slice::from_raw_parts(ptr, len) }.to_vec()
            }
        };
        let status = if context.deadline_hit {
            SolveStatus::DeadlineExceeded
        } else if context.callback_panicked {
            SolveStatus::EvaluationError
        } else {
            SolveStatus::from_raw(result.status)
        };
        Ok(Solution {
            status,
            x: copy(result.data.x, sizes.variables),
            multipliers: Multipliers {
                lower_bounds: copy(result.data.mult_x_L, sizes.variables),
                upper_bounds: copy(result.data.mult_x_U, sizes.variables),
                constraints: copy(result.data.mult_g, sizes.constraints),
            },
            objective: result.obj_val,
            iterations: context.iterations,
            solve_time_s,
        })
    }
}

impl Drop for IpoptSolver {
    fn drop(&mut self) {
        let _guard = ipopt_lock();
        // SAFETY: created by `cnlp_create_problem`, freed once.
        unsafe { sys::cnlp_free_problem(self.problem) };
    }
}
