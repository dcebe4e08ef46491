//! The `extern "C"` callbacks IPOPT calls, forwarding to an [`Nlp`] behind
//! a type-erased context. Each one catches panics.

use std::os::raw::c_void;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

use ipopt_sys as sys;

use super::Nlp;

/// Object-safe subset of [`Nlp`] the callbacks need.
pub(super) trait NlpObject {
    fn sizes(&self) -> super::NlpSizes;
    fn bounds(&self, xl: &mut [f64], xu: &mut [f64], gl: &mut [f64], gu: &mut [f64]);
    fn initial_point(&self, x: &mut [f64]);
    fn initial_multipliers(&self) -> Option<&super::Multipliers>;
    fn jacobian_structure(&self, rows: &mut [i32], cols: &mut [i32]);
    fn objective(&mut self, x: &[f64]) -> Option<f64>;
    fn objective_gradient(&mut self, x: &[f64], g: &mut [f64]) -> bool;
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> bool;
    fn jacobian_values(&mut self, x: &[f64], v: &mut [f64]) -> bool;
    fn hessian_structure(&self, rows: &mut [i32], cols: &mut [i32]);
    fn hessian_values(&mut self, x: &[f64], obj_factor: f64, lambda: &[f64], v: &mut [f64])
        -> bool;
}

impl<P: Nlp> NlpObject for P {
    fn sizes(&self) -> super::NlpSizes {
        Nlp::sizes(self)
    }
    fn bounds(&self, xl: &mut [f64], xu: &mut [f64], gl: &mut [f64], gu: &mut [f64]) {
        Nlp::bounds(self, xl, xu, gl, gu)
    }
    fn initial_point(&self, x: &mut [f64]) {
        Nlp::initial_point(self, x)
    }
    fn initial_multipliers(&self) -> Option<&super::Multipliers> {
        Nlp::initial_multipliers(self)
    }
    fn jacobian_structure(&self, rows: &mut [i32], cols: &mut [i32]) {
        Nlp::jacobian_structure(self, rows, cols)
    }
    fn objective(&mut self, x: &[f64]) -> Option<f64> {
        Nlp::objective(self, x)
    }
    fn objective_gradient(&mut self, x: &[f64], g: &mut [f64]) -> bool {
        Nlp::objective_gradient(self, x, g)
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> bool {
        Nlp::constraints(self, x, g)
    }
    fn jacobian_values(&mut self, x: &[f64], v: &mut [f64]) -> bool {
        Nlp::jacobian_values(self, x, v)
    }
    fn hessian_structure(&self, rows: &mut [i32], cols: &mut [i32]) {
        Nlp::hessian_structure(self, rows, cols)
    }
    fn hessian_values(
        &mut self,
        x: &[f64],
        obj_factor: f64,
        lambda: &[f64],
        v: &mut [f64],
    ) -> bool {
        Nlp::hessian_values(self, x, obj_factor, lambda, v)
    }
}

/// What the callbacks see through IPOPT's user-data pointer.
pub(super) struct Context<'a> {
    nlp: &'a mut dyn NlpObject,
    deadline: Option<Instant>,
    pub iterations: usize,
    pub deadline_hit: bool,
    pub callback_panicked: bool,
}

impl<'a> Context<'a> {
    pub fn new<P: Nlp>(nlp: &'a mut P, deadline: Option<Instant>) -> Self {
        Self {
            nlp,
            deadline,
            iterations: 0,
            deadline_hit: false,
            callback_panicked: false,
        }
    }

    pub fn as_user_data(&mut self) -> sys::CNLP_UserDataPtr {
        self as *mut Context<'a> as *mut c_void
    }
}

/// Runs `body` on the context, turning a panic into `false`.
fn with_context(
    user_data: sys::CNLP_UserDataPtr,
    body: impl FnOnce(&mut Context<'_>) -> bool,
) -> sys::CNLP_Bool {
    // SAFETY: IPOPT hands back the pointer `IpoptSolver::solve` gave it,
    // which points to a live `Context` for the whole solve.
    let context = unsafe { &mut *(user_data as *mut Context<'_>) };
    match catch_unwind(AssertUnwindSafe(|| body(context))) {
        Ok(ok) => sys::CNLP_Bool::from(ok),
        Err(_) => {
            context.callback_panicked = true;
            0
        }
    }
}

/// # Safety
/// `ptr` must be null or point to `len` valid values (IPOPT's arrays).
unsafe fn slice<'a>(ptr: *const f64, len: sys::CNLP_Index) -> &'a [f64] {
    if ptr.is_null() || len <= 0 {
        &[]
    } else {
        unsafe { std::slice::from_raw_parts(ptr, len as usize) }
    }
}

/// # Safety
/// As [`slice`], for writing.
unsafe fn slice_mut<'a, T>(ptr: *mut T, len: sys::CNLP_Index) -> &'a mut [T] {
    if ptr.is_null() || len <= 0 {
        &mut []
    } else {
        unsafe { std::slice::from_raw_parts_mut(ptr, len as usize) }
    }
}

pub(super) unsafe extern "C" fn sizes(
    n: *mut sys::CNLP_Index,
    m: *mut sys::CNLP_Index,
    nnz_jac: *mut sys::CNLP_Index,
    nnz_hess: *mut sys::CNLP_Index,
    user_data: sys::CNLP_UserDataPtr,
) -> sys::CNLP_Bool {
    with_context(user_data, |c| {
        let s = c.nlp.sizes();
        // SAFETY: IPOPT passes valid output pointers.
        unsafe {
            *n = s.variables as sys::CNLP_Index;
            *m = s.constraints as sys::CNLP_Index;
            *nnz_jac = s.jacobian_nonzeros as sys::CNLP_Index;
            *nnz_hess = s.hessian_nonzeros as sys::CNLP_Index;
        }
        true
    })
}

pub(super) unsafe extern "C" fn init(
    n: sys::CNLP_Index,
    init_x: sys::CNLP_Bool,
    x: *mut sys::CNLP_Number,
    init_z: sys::CNLP_Bool,
    z_l: *mut sys::CNLP_Number,
    z_u: *mut sys::CNLP_Number,
    m: sys::CNLP_Index,
    init_lambda: sys::CNLP_Bool,
    lambda: *mut sys::CNLP_Number,
    user_data: sys::CNLP_UserDataPtr,
) -> sys::CNLP_Bool {
    with_context(user_data, |c| {
        let nlp = &mut *c.nlp;
        if init_x != 0 {
            nlp.initial_point(unsafe { slice_mut(x, n) });
        }
        if init_z != 0 || init_lambda != 0 {
            let Some(multipliers) = nlp.initial_multipliers() else {
                return false; // IPOPT asked for a warm start we cannot give
            };
            if init_z != 0 {
                unsafe { slice_mut(z_l, n) }.copy_from_slice(&multipliers.lower_bounds);
                unsafe { slice_mut(z_u, n) }.copy_from_slice(&multipliers.upper_bounds);
            }
            if init_lambda != 0 {
                unsafe { slice_mut(lambda, m) }.copy_from_slice(&multipliers.constraints);
            }
        }
        true
    })
}

pub(super) unsafe extern "C" fn bounds(
    n: sys::CNLP_Index,
    x_l: *mut sys::CNLP_Number,
    x_u: *mut sys::CNLP_Number,
    m: sys::CNLP_Index,
    g_l: *mut sys::CNLP_Number,
    g_u: *mut sys::CNLP_Number,
    user_data: sys::CNLP_UserDataPtr,
) -> sys::CNLP_Bool {
    with_context(user_data, |c| {
        unsafe {
            c.nlp.bounds(
                slice_mut(x_l, n),
                slice_mut(x_u, n),
                slice_mut(g_l, m),
                slice_mut(g_u, m),
            )
        };
        true
    })
}

pub(super) unsafe extern "C" fn eval_f(
    n: sys::CNLP_Index,
    x: *const sys::CNLP_Number,
    _new_x: sys::CNLP_Bool,
    obj: *mut sys::CNLP_Number,
    user_data: sys::CNLP_UserDataPtr,
) -> sys::CNLP_Bool {
    with_context(user_data, |c| {
        match c.nlp.objective(unsafe { slice(x, n) }) {
            Some(value) => {
                unsafe { *obj = value };
                true
            }
            None => false,
        }
    })
}

pub(super) unsafe extern "C" fn eval_grad_f(
    n: sys::CNLP_Index,
    x: *const sys::CNLP_Number,
    _new_x: sys::CNLP_Bool,
    grad: *mut sys::CNLP_Number,
    user_data: sys::CNLP_UserDataPtr,
) -> sys::CNLP_Bool {
    with_context(user_data, |c| unsafe {
        c.nlp.objective_gradient(slice(x, n), slice_mut(grad, n))
    })
}

pub(super) unsafe extern "C" fn eval_g(
    n: sys::CNLP_Index,
    x: *const sys::CNLP_Number,
    _new_x: sys::CNLP_Bool,
    m: sys::CNLP_Index,
    g: *mut sys::CNLP_Number,
    user_data: sys::CNLP_UserDataPtr,
) -> sys::CNLP_Bool {
    with_context(user_data, |c| unsafe {
        c.nlp.constraints(slice(x, n), slice_mut(g, m))
    })
}

pub(super) unsafe extern "C" fn eval_jac_g(
    n: sys::CNLP_Index,
    x: *const sys::CNLP_Number,
    _new_x: sys::CNLP_Bool,
    _m: sys::CNLP_Index,
    nele: sys::CNLP_Index,
    rows: *mut sys::CNLP_Index,
    cols: *mut sys::CNLP_Index,
    values: *mut sys::CNLP_Number,
    user_data: sys::CNLP_UserDataPtr,
) -> sys::CNLP_Bool {
    with_context(user_data, |c| {
        if values.is_null() {
            unsafe {
                c.nlp
                    .jacobian_structure(slice_mut(rows, nele), slice_mut(cols, nele))
            };
            true
        } else {
            unsafe { c.nlp.jacobian_values(slice(x, n), slice_mut(values, nele)) }
        }
    })
}

pub(super) unsafe extern "C" fn eval_h(
    n: sys::CNLP_Index,
    x: *const sys::CNLP_Number,
    _new_x: sys::CNLP_Bool,
    obj_factor: sys::CNLP_Number,
    m: sys::CNLP_Index,
    lambda: *const sys::CNLP_Number,
    _new_lambda: sys::CNLP_Bool,
    nele: sys::CNLP_Index,
    rows: *mut sys::CNLP_Index,
    cols: *mut sys::CNLP_Index,
    values: *mut sys::CNLP_Number,
    user_data: sys::CNLP_UserDataPtr,
) -> sys::CNLP_Bool {
    with_context(user_data, |c| {
        if values.is_null() {
            unsafe {
                c.nlp
                    .hessian_structure(slice_mut(rows, nele), slice_mut(cols, nele))
            };
            true
        } else {
            unsafe {
                c.nlp.hessian_values(
                    slice(x, n),
                    obj_factor,
                    slice(lambda, m),
                    slice_mut(values, nele),
                )
            }
        }
    })
}

pub(super) unsafe extern "C" fn intermediate(
    _mode: sys::CNLP_AlgorithmMode,
    iter: sys::CNLP_Index,
    _obj: sys::CNLP_Number,
    _inf_pr: sys::CNLP_Number,
    _inf_du: sys::CNLP_Number,
    _mu: sys::CNLP_Number,
    _d_norm: sys::CNLP_Number,
    _reg: sys::CNLP_Number,
    _alpha_du: sys::CNLP_Number,
    _alpha_pr: sys::CNLP_Number,
    _ls: sys::CNLP_Index,
    user_data: sys::CNLP_UserDataPtr,
) -> sys::CNLP_Bool {
    with_context(user_data, |c| {
        c.iterations = iter.max(0) as usize;
        if c.deadline.is_some_and(|d| Instant::now() >= d) {
            c.deadline_hit = true;
            return false;
        }
        true
    })
}
