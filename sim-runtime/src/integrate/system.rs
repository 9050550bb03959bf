//! The problem interface shared by every integrator: the [`OdeSystem`] trait
//! (a right-hand side `dy/dt = f(t, y)` with an optional analytic Jacobian),
//! the error a right-hand side may report ([`RhsError`]), the error the
//! integrators report ([`IntegrationError`]) and the run statistics
//! ([`Stats`]).
//!
//! It exists so that a generated multibody model only has to implement one
//! small trait to be integrated by any of the methods of this module, and so
//! that every failure mode (step-size underflow, non-finite values, too many
//! steps, a failing model) comes back as a structured value instead of a
//! panic or a hang.

use std::error::Error as StdError;
use std::fmt;

use thiserror::Error;

/// A first-order system of ordinary differential equations `dy/dt = f(t, y)`.
///
/// For a multibody model the state is the generalised coordinates followed
/// by the generalised speeds. The methods take `&mut self` so that a model
/// may keep caches (mass matrix factorisations, kinematics) between calls;
/// the integrators assume that `rhs` is nevertheless a pure function of
/// `(t, y)`.
pub trait OdeSystem {
    /// Number of state variables `n`.
    fn dim(&self) -> usize;

    /// Evaluates `dydt = f(t, y)`. Both slices have length [`OdeSystem::dim`].
    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError>;

    /// Evaluates the Jacobian `J = ∂f/∂y` at `(t, y)` into `jac`, row-major
    /// `n × n` (`jac[i * n + j] = ∂f_i/∂y_j`).
    ///
    /// Returns `Ok(true)` when the Jacobian was written and `Ok(false)` when
    /// it is not provided, in which case the stiff integrator forms it by
    /// forward finite differences. The default implementation returns
    /// `Ok(false)`.
    fn jacobian(&mut self, t: f64, y: &[f64], jac: &mut [f64]) -> Result<bool, RhsError> {
        let _ = (t, y, jac);
        Ok(false)
    }

    /// Whether [`OdeSystem::project`] can change a state (the default:
    /// no). The driver skips projection for systems that say no.
    fn projects(&self) -> bool {
        false
    }

    /// Moves an accepted state `y` at `t` back onto the system's invariant
    /// manifold (a multibody model's closed loops: position and velocity
    /// constraints), in place; returns whether it changed `y`. The driver
    /// [`crate::integrate::solve`] calls it after every accepted step, and
    /// the step continues from the projected state. The default changes
    /// nothing.
    fn project(&mut self, t: f64, y: &mut [f64]) -> Result<bool, RhsError> {
        let _ = (t, y);
        Ok(false)
    }
}

impl<S: OdeSystem + ?Sized> OdeSystem for &mut S {
    fn dim(&self) -> usize {
        (**self).dim()
    }
    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        (**self).rhs(t, y, dydt)
    }
    fn jacobian(&mut self, t: f64, y: &[f64], jac: &mut [f64]) -> Result<bool, RhsError> {
        (**self).jacobian(t, y, jac)
    }
    fn projects(&self) -> bool {
        (**self).projects()
    }
    fn project(&mut self, t: f64, y: &mut [f64]) -> Result<bool, RhsError> {
        (**self).project(t, y)
    }
}

/// An [`OdeSystem`] built from a closure `f(t, y, dydt)`, for small problems
/// and tests. It provides no Jacobian.
pub struct FnSystem<F> {
    dim: usize,
    f: F,
}

impl<F> FnSystem<F>
where
    F: FnMut(f64, &[f64], &mut [f64]),
{
    /// Wraps the closure `f` as a system of dimension `dim`.
    pub fn new(dim: usize, f: F) -> Self {
        Self { dim, f }
    }
}

impl<F> OdeSystem for FnSystem<F>
where
    F: FnMut(f64, &[f64], &mut [f64]),
{
    fn dim(&self) -> usize {
        self.dim
    }
    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        (self.f)(t, y, dydt);
        Ok(())
    }
}

/// A failure reported by a model's right-hand side or Jacobian (for example
/// a singular mass matrix). The integrators wrap it in
/// [`IntegrationError::Rhs`] together with the time of the failing call.
#[derive(Debug, Error)]
#[error("{message}")]
pub struct RhsError {
    /// Human-readable description of the failure.
    pub message: String,
    /// The underlying error, if any.
    #[source]
    pub source: Option<Box<dyn StdError + Send + Sync + 'static>>,
}

impl RhsError {
    /// An error with a message and no underlying cause.
    pub fn new(message: impl Into<String>) -> Self {
        Self {
            message: message.into(),
            source: None,
        }
    }

    /// An error with a message and an underlying cause.
    pub fn with_source(
        message: impl Into<String>,
        source: impl Into<Box<dyn StdError + Send + Sync + 'static>>,
    ) -> Self {
        Self {
            message: message.into(),
            source: Some(source.into()),
        }
    }
}

/// Which quantity was found non-finite in [`IntegrationError::NonFinite`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// A component of the state `y`.
    State,
    /// A component of the derivative `f(t, y)` returned by the system.
    Derivative,
}

impl fmt::Display for Quantity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Quantity::State => f.write_str("state"),
            Quantity::Derivative => f.write_str("derivative"),
        }
    }
}

/// Why an integration stopped unsuccessfully. Every variant carries the
/// time at which the failure was detected.
#[derive(Debug, Error)]
pub enum IntegrationError {
    /// The step size became negligible relative to `t` (the step no longer
    /// changes the time in floating point, or `0.1 |h| <= |t| · uround` for
    /// the adaptive methods). Typical cause: a finite-time singularity.
    #[error("step size underflow at t = {t}: h = {h:e} is negligible")]
    StepSizeUnderflow {
        /// Time at which the underflow was detected.
        t: f64,
        /// The step size that was too small.
        h: f64,
    },
    /// Kutta–Merson only: the step was halved more often than the `NUMCUTS`
    /// budget of the original KUTTA routine allows (the 21st net halving,
    /// counted over the integrator's lifetime, is fatal).
    #[error("step halved too many times at t = {t} (h = {h:e})")]
    TooManyHalvings {
        /// Time of the last accepted state.
        t: f64,
        /// The step size after the last halving.
        h: f64,
    },
    /// A state or derivative component became NaN or infinite.
    #[error("non-finite {quantity} component {index} at t = {t}")]
    NonFinite {
        /// Time of the offending evaluation.
        t: f64,
        /// Index of the first non-finite component.
        index: usize,
        /// Whether the state or the derivative was non-finite.
        quantity: Quantity,
    },
    /// More than the allowed number of steps (accepted plus rejected) were
    /// attempted.
    #[error("more than {max_steps} steps needed; stopped at t = {t}")]
    TooManySteps {
        /// Time of the last accepted state.
        t: f64,
        /// The step budget that was exceeded.
        max_steps: usize,
    },
    /// The system's right-hand side (or Jacobian) returned an error.
    #[error("right-hand side failed at t = {t}: {source}")]
    Rhs {
        /// Time argument of the failing call.
        t: f64,
        /// The system's error.
        #[source]
        source: RhsError,
    },
    /// An event function returned NaN or an infinity.
    #[error("event function {index} returned a non-finite value at t = {t}")]
    NonFiniteEvent {
        /// Index of the event in the slice passed to the driver.
        index: usize,
        /// Time of the evaluation.
        t: f64,
    },
    /// A slice length or the system dimension differs from the integrator's.
    #[error("dimension mismatch: integrator has {expected} states, got {got}")]
    DimensionMismatch {
        /// The integrator's dimension.
        expected: usize,
        /// The offending length.
        got: usize,
    },
    /// An argument is invalid (zero print interval, non-finite time, ...).
    #[error("invalid argument: {0}")]
    InvalidArgument(&'static str),
}

/// Counters accumulated by an integrator over its lifetime: a restart does
/// not reset them, so the cost of one integration is the difference of
/// [`Integrator::stats`](crate::integrate::Integrator::stats) before and
/// after it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Accepted steps.
    pub steps: u64,
    /// Rejected step attempts (for Kutta–Merson: step halvings).
    pub rejected: u64,
    /// Right-hand side evaluations, including those spent on finite
    /// difference Jacobians and initial-step estimation.
    pub rhs_evals: u64,
    /// Jacobian evaluations (analytic or finite-difference).
    pub jacobian_evals: u64,
    /// LU decompositions of the iteration matrix.
    pub lu_decompositions: u64,
}

/// Calls `sys.rhs`, counts it, maps errors and checks the result for
/// non-finite components.
pub(crate) fn eval_rhs<S: OdeSystem + ?Sized>(
    sys: &mut S,
    t: f64,
    y: &[f64],
    out: &mut [f64],
    stats: &mut Stats,
) -> Result<(), IntegrationError> {
    stats.rhs_evals += 1;
    sys.rhs(t, y, out)
        .map_err(|source| IntegrationError::Rhs { t, source })?;
    match first_non_finite(out) {
        Some(index) => Err(IntegrationError::NonFinite {
            t,
            index,
            quantity: Quantity::Derivative,
        }),
        None => Ok(()),
    }
}

/// Index of the first NaN or infinite entry.
pub(crate) fn first_non_finite(v: &[f64]) -> Option<usize> {
    v.iter().position(|x| !x.is_finite())
}

/// Checks that the system and a state slice have dimension `n`.
pub(crate) fn check_dims<S: OdeSystem + ?Sized>(
    n: usize,
    sys: &S,
    y: &[f64],
) -> Result<(), IntegrationError> {
    if sys.dim() != n {
        return Err(IntegrationError::DimensionMismatch {
            expected: n,
            got: sys.dim(),
        });
    }
    if y.len() != n {
        return Err(IntegrationError::DimensionMismatch {
            expected: n,
            got: y.len(),
        });
    }
    Ok(())
}

/// Checks a state for non-finite entries.
pub(crate) fn check_state(t: f64, y: &[f64]) -> Result<(), IntegrationError> {
    match first_non_finite(y) {
        Some(index) => Err(IntegrationError::NonFinite {
            t,
            index,
            quantity: Quantity::State,
        }),
        None => Ok(()),
    }
}

/// Checks that an integration interval has finite ends.
pub(crate) fn check_times(t0: f64, t_end: f64) -> Result<(), IntegrationError> {
    if !t0.is_finite() || !t_end.is_finite() {
        return Err(IntegrationError::InvalidArgument(
            "t0 and t_end must be finite",
        ));
    }
    Ok(())
}

/// Checks the tolerances of an adaptive method: both non-negative, not both
/// zero.
pub(crate) fn check_tolerances(rtol: f64, atol: f64) -> Result<(), IntegrationError> {
    if !(rtol >= 0.0 && atol >= 0.0 && rtol + atol > 0.0) {
        return Err(IntegrationError::InvalidArgument(
            "tolerances must be >= 0, not both 0",
        ));
    }
    Ok(())
}

/// Unit roundoff used in the step-size underflow test of the adaptive
/// methods (the value of Hairer's codes).
pub(crate) const UROUND: f64 = 2.3e-16;

/// Weighted RMS norm `sqrt(mean((e_i / (atol + rtol·max(|a_i|, |b_i|)))²))`.
pub(crate) fn error_norm(err: &[f64], a: &[f64], b: &[f64], atol: f64, rtol: f64) -> f64 {
    let n = err.len();
    let mut sum = 0.0;
    for i in 0..n {
        let sk = atol + rtol * a[i].abs().max(b[i].abs());
        let q = err[i] / sk;
        sum += q * q;
    }
    (sum / n as f64).sqrt()
}

/// Hairer's initial step size heuristic (function `HINIT` of DOPRI5/RADAU):
/// an explicit Euler step of size `h0 = 0.01 ‖y0‖/‖f0‖` estimates the second
/// derivative, then `h = min(100 h0, (0.01 / max(‖f0‖, ‖y''‖))^(1/order), hmax)`.
/// The norms are *sums* of squares (not means), exactly as in the Fortran.
/// `work_y` and `work_f` are scratch vectors of length `n`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn hinit<S: OdeSystem + ?Sized>(
    sys: &mut S,
    t: f64,
    y: &[f64],
    f0: &[f64],
    posneg: f64,
    order: f64,
    hmax: f64,
    atol: f64,
    rtol: f64,
    work_y: &mut [f64],
    work_f: &mut [f64],
    stats: &mut Stats,
) -> Result<f64, IntegrationError> {
    let n = y.len();
    let mut dnf = 0.0;
    let mut dny = 0.0;
    for i in 0..n {
        let sk = atol + rtol * y[i].abs();
        dnf += (f0[i] / sk).powi(2);
        dny += (y[i] / sk).powi(2);
    }
    let mut h = if dnf <= 1e-10 || dny <= 1e-10 {
        1.0e-6
    } else {
        (dny / dnf).sqrt() * 0.01
    };
    h = h.min(hmax);
    h = h.abs().copysign(posneg);
    for i in 0..n {
        work_y[i] = y[i] + h * f0[i];
    }
    stats.rhs_evals += 1;
    sys.rhs(t + h, work_y, work_f)
        .map_err(|source| IntegrationError::Rhs { t: t + h, source })?;
    let mut der2 = 0.0;
    for i in 0..n {
        let sk = atol + rtol * y[i].abs();
        der2 += ((work_f[i] - f0[i]) / sk).powi(2);
    }
    der2 = der2.sqrt() / h;
    let der12 = der2.abs().max(dnf.sqrt());
    let h1 = if !der12.is_finite() {
        // The Euler probe left the domain of the model: fall back to a
        // small fraction of the probe step and let the controller adapt.
        h.abs() * 1.0e-3
    } else if der12 <= 1.0e-15 {
        (1.0e-6f64).max(h.abs() * 1.0e-3)
    } else {
        (0.01 / der12).powf(1.0 / order)
    };
    let h = (100.0 * h.abs()).min(h1).min(hmax);
    Ok(h.copysign(posneg))
}
