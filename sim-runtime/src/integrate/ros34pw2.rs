//! The Rosenbrock-W method ROS34PW2 of Rang & Angermann (2005): a linearly
//! implicit, L-stable, four-stage method of order 3 with an embedded
//! order-2 solution, for stiff problems.
//!
//! The golfer–club equations are stiff because of the shaft dampers
//! (eigenvalues near −1e5 1/s): an explicit method's step is then limited by
//! stability to ~1e-5 s even when the solution is smooth. ROS34PW2 needs one
//! LU factorisation of `(1/(γh)) I − J` and four right-hand-side evaluations
//! per step, no Newton iteration, and — being a W-method — keeps its order
//! with an approximate or outdated Jacobian, which lets the Jacobian be
//! reused across steps. Its step is limited by accuracy, not stability.

// Index loops mirror the formulas; coefficients are quoted as published.
#![allow(clippy::needless_range_loop, clippy::excessive_precision)]

use super::hermite::hermite;
use super::control::StepControl;
use super::integrator::Integrator;
use super::iteration::IterationMatrix;
use super::system::{
    IntegrationError, OdeSystem, Quantity, Stats, check_dims, check_state, check_times, check_tolerances, error_norm,
    eval_rhs, first_non_finite, hinit,
};

/// Number of stages.
const S: usize = 4;

/// `γ`, the diagonal of the stage matrix Γ.
pub(crate) const GAMMA: f64 = 0.435866521508459;

/// `α_ij` (strictly lower triangular), Rang & Angermann (2005), ROS34PW2.
pub(crate) const ALPHA: [[f64; S]; S] = [
    [0.0, 0.0, 0.0, 0.0],
    [8.7173304301691801e-1, 0.0, 0.0, 0.0],
    [8.4457060015369423e-1, -1.1299064236484185e-1, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
];

/// `γ_ij` (lower triangular, `γ_ii = γ`), Rang & Angermann (2005), ROS34PW2.
pub(crate) const GAMMA_IJ: [[f64; S]; S] = [
    [GAMMA, 0.0, 0.0, 0.0],
    [-8.7173304301691801e-1, GAMMA, 0.0, 0.0],
    [-9.0338057013044082e-1, 5.4180672388095326e-2, GAMMA, 0.0],
    [
        2.4212380706095346e-1,
        -1.2232505839045147,
        5.4526025533510214e-1,
        GAMMA,
    ],
];

/// Weights of the order-3 solution.
pub(crate) const B: [f64; S] = [
    2.4212380706095346e-1,
    -1.2232505839045147,
    1.5452602553351020,
    4.3586652150845900e-1,
];

/// Weights of the embedded order-2 solution.
pub(crate) const BHAT: [f64; S] = [
    3.7810903145819369e-1,
    -9.6042292212423178e-2,
    0.5,
    2.1793326075422950e-1,
];

/// A rejected step whose error norm exceeds this forces a fresh Jacobian.
const REFRESH_ERROR: f64 = 4.0;

/// Options of [`Ros34Pw2`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ros34Pw2Options {
    /// Relative tolerance (default 1e-6).
    pub rtol: f64,
    /// Absolute tolerance (default 1e-8).
    pub atol: f64,
    /// Initial step size; `None` uses Hairer's heuristic with order 3
    /// (default).
    pub initial_step: Option<f64>,
    /// Maximum step size; `None` means `|t_end − t0|` (default).
    pub max_step: Option<f64>,
    /// Maximum number of step attempts per start (default 100 000).
    pub max_steps: usize,
    /// Reuse a Jacobian for at most this many accepted steps (default 10;
    /// 1 means a fresh Jacobian every step).
    pub jacobian_max_age: usize,
    /// Safety factor (default 0.9).
    pub safety: f64,
    /// Lower bound of `h_new / h` (default 0.2).
    pub facmin: f64,
    /// Upper bound of `h_new / h` (default 6).
    pub facmax: f64,
    /// Use Gustafsson's predictive controller on accepted steps (default
    /// `true`).
    pub predictive: bool,
    /// Include the `∂f/∂t` term for non-autonomous systems, formed by a
    /// forward difference together with each Jacobian (default `true`).
    pub time_derivative: bool,
    /// On a restart ([`Integrator::start`]) keep the Jacobian and the step
    /// size of the previous integration instead of forming a new Jacobian and
    /// estimating a first step (default `false`). Meant for a simulation
    /// restarted at events with the same dimension, where the stiff part
    /// changes little: as a W-method ROS34PW2 keeps its order with any
    /// matrix, and a rejected step still forces a fresh Jacobian.
    pub warm_restart: bool,
}

impl Default for Ros34Pw2Options {
    fn default() -> Self {
        Self {
            rtol: 1e-6,
            atol: 1e-8,
            initial_step: None,
            max_step: None,
            max_steps: 100_000,
            jacobian_max_age: 10,
            safety: 0.9,
            facmin: 0.2,
            facmax: 6.0,
            predictive: true,
            time_derivative: true,
            warm_restart: false,
        }
    }
}

/// Transformed coefficients (Hairer–Wanner form, no matrix–vector products).
#[derive(Debug, Clone)]
struct Tableau {
    /// `A = α Γ⁻¹` (strictly lower).
    a: [[f64; S]; S],
    /// `C = −Γ⁻¹` below the diagonal.
    c: [[f64; S]; S],
    /// `m = bᵀ Γ⁻¹`.
    m: [f64; S],
    /// `m − m̂`, with `m̂ = b̂ᵀ Γ⁻¹`.
    e: [f64; S],
    /// Stage times `α_i = Σ_j α_ij`.
    alpha: [f64; S],
    /// `γ_i = Σ_{j≤i} γ_ij`.
    gsum: [f64; S],
}

impl Tableau {
    fn new() -> Self {
        let g = &GAMMA_IJ;
        let mut ginv = [[0.0; S]; S];
        for i in 0..S {
            ginv[i][i] = 1.0 / g[i][i];
            for j in 0..i {
                let mut s = 0.0;
                for k in j..i {
                    s += g[i][k] * ginv[k][j];
                }
                ginv[i][j] = -s / g[i][i];
            }
        }
        let mut t = Tableau {
            a: [[0.0; S]; S],
            c: [[0.0; S]; S],
            m: [0.0; S],
            e: [0.0; S],
            alpha: [0.0; S],
            gsum: [0.0; S],
        };
        for i in 0..S {
            for j in 0..i {
                let mut s = 0.0;
                for k in j..i {
                    s += ALPHA[i][k] * ginv[k][j];
                }
                t.a[i][j] = s;
                t.c[i][j] = -ginv[i][j];
            }
            t.alpha[i] = ALPHA[i].iter().sum();
            t.gsum[i] = g[i][..=i].iter().sum();
        }
        for j in 0..S {
            let mut m = 0.0;
            let mut mh = 0.0;
            for i in j..S {
                m += B[i] * ginv[i][j];
                mh += BHAT[i] * ginv[i][j];
            }
            t.m[j] = m;
            t.e[j] = m - mh;
        }
        t
    }
}

/// ROS34PW2: L-stable Rosenbrock-W method of order 3(2) with a reused
/// (finite-difference or analytic) Jacobian and cubic Hermite dense output.
///
/// # Method
///
/// For `y' = f(t, y)` with `W ≈ ∂f/∂y` and `f_t ≈ ∂f/∂t` (both evaluated at
/// some earlier point: a W-method only needs *some* matrix), each step solves
///
/// ```text
/// (I − γ h W) k_i = h f(t + α_i h, y + Σ_{j<i} α_ij k_j) + h W Σ_{j<i} γ_ij k_j + γ_i h² f_t,
/// y1 = y + Σ b_i k_i,     ŷ1 = y + Σ b̂_i k_i,     i = 1..4,
/// ```
///
/// with `α_i = Σ_j α_ij`, `γ_i = Σ_{j≤i} γ_ij` and the coefficients of Rang &
/// Angermann (2005), "New Rosenbrock W-methods of order 3 for partial
/// differential algebraic equations of index 1", BIT 45, Table "ROS34PW2":
/// `γ = 0.435866521508459`, `α21 = 0.87173304301691801`,
/// `α31 = 0.84457060015369423`, `α32 = −0.11299064236484185`, `α43 = 1`,
/// `γ21 = −0.87173304301691801`, `γ31 = −0.90338057013044082`,
/// `γ32 = 0.054180672388095326`, `γ41 = 0.24212380706095346`,
/// `γ42 = −1.2232505839045147`, `γ43 = 0.54526025533510214`,
/// `b = (0.24212380706095346, −1.2232505839045147, 1.5452602553351020, γ)`,
/// `b̂ = (0.37810903145819369, −0.096042292212423178, 0.5, 0.2179332607542295)`.
/// The method has order 3 for any `W` (W-method), the embedded solution
/// order 2; its stability function has `R(∞) = 0` (L-stable), and it is
/// stiffly accurate (`b_i = α_4i + γ_4i`, `α_4 = 1`).
///
/// It is implemented in the transformed variables `u_i = Σ_{j≤i} γ_ij k_j`,
/// which avoid products with `W`:
/// `((1/(γh)) I − W) u_i = f(t + α_i h, y + Σ a_ij u_j) + Σ (c_ij/h) u_j + γ_i h f_t`,
/// `y1 = y + Σ m_i u_i`, error `Σ (m_i − m̂_i) u_i`, where `A = αΓ⁻¹`,
/// `C = −Γ⁻¹` (off-diagonal), `m = bᵀΓ⁻¹`, `m̂ = b̂ᵀΓ⁻¹` are computed from
/// the published tableau when the integrator is created. The first stage
/// uses `f(t, y)`, which is the derivative at the end of the previous step.
///
/// # Jacobian
///
/// `W` is the system's [`OdeSystem::jacobian`] when it returns `Ok(true)`,
/// otherwise forward differences: column `j` is
/// `(f(t, y + δ_j e_j) − f(t, y)) / δ_j` with
/// `δ_j = sqrt(ε · max(1e-5, |y_j|))`, `ε = 2.22e-16` (the increment actually
/// used is the representable `(y_j + δ_j) − y_j`); `n` evaluations. With
/// [`Ros34Pw2Options::time_derivative`], `f_t` is the forward difference
/// `(f(t + δ_t, y) − f(t, y)) / δ_t`, `δ_t = sqrt(ε · max(1e-5, |t|))`, one
/// more evaluation (it is exactly zero for autonomous systems).
///
/// Reuse policy: `W` and `f_t` are evaluated at the start of a step when
/// none is available (after [`Integrator::start`]), when the current one has
/// served `jacobian_max_age` accepted steps, or when a step was rejected and
/// the current `W` was not evaluated at the current state. The iteration
/// matrix is refactorised (own dense LU with partial pivoting) for every
/// attempt, since `h` changes. A singular iteration matrix halves the step.
///
/// # Step-size control
///
/// Error norm `sqrt(mean_i (err_i / (atol + rtol·max(|y_i|, |y1_i|)))²)`;
/// `h_new = h / max(1/facmax, min(1/facmin, ‖err‖^(1/3) / safety))`. On
/// accepted steps after the first, Gustafsson's predictive controller (as in
/// Hairer's RODAS, exponent 1/3) may reduce the step further:
/// `fac_gus = (h_acc/h) (‖err‖²/err_acc)^(1/3) / safety`. After a rejection
/// the step may not grow. `|h|` is limited by the maximum step, and the step
/// is stretched to hit `t_end` when `t + 1.01 h` would pass it.
///
/// # Dense output
///
/// Cubic Hermite interpolation between `(t, y, f(t, y))` and
/// `(t + h, y1, f(t + h, y1))`. The end derivative is evaluated once per
/// accepted step and is the next step's first stage, so the interpolant costs
/// nothing extra and is C¹; it is third-order accurate in the interior (the
/// method itself is order 3).
///
/// # Restart
///
/// [`Integrator::start`] evaluates `f` at the restart state, discards the
/// Jacobian (the model may have changed at an event), the controller memory
/// and the rejection flag, and computes a fresh initial step, so a restarted
/// integration depends only on the restart state.
///
/// Non-finite values: a non-finite derivative at the initial point, in a
/// Jacobian or in a difference quotient is an error at once; a non-finite
/// stage rejects the attempt and retries with a quarter of the step, up to 10
/// consecutive times.
#[derive(Debug, Clone)]
pub struct Ros34Pw2 {
    opts: Ros34Pw2Options,
    tab: Tableau,
    n: usize,
    t: f64,
    t_prev: f64,
    t_end: f64,
    h: f64,
    h_last: f64,
    ctl: StepControl,
    /// Whether a step was accepted since the start: Gustafsson's
    /// controller needs the previous accepted step.
    accepted_before: bool,
    hacc: f64,
    erracc: f64,
    jac_valid: bool,
    jac_age: usize,
    jac_current: bool,
    jac_refresh: bool,
    y: Vec<f64>,
    f0: Vec<f64>,
    y_prev: Vec<f64>,
    f_prev: Vec<f64>,
    ynew: Vec<f64>,
    fnew: Vec<f64>,
    errv: Vec<f64>,
    ystage: Vec<f64>,
    fstage: Vec<f64>,
    u: Vec<f64>,
    jac: Vec<f64>,
    ft: Vec<f64>,
    w: IterationMatrix,
    stats: Stats,
}

enum Attempt {
    Done(f64),
    NonFinite(f64, usize, Quantity),
    Singular,
}

impl Ros34Pw2 {
    /// Creates the integrator and its workspace (including the `n × n`
    /// Jacobian and LU buffers) for `n` states.
    pub fn new(n: usize, opts: Ros34Pw2Options) -> Self {
        let v = |k: usize| vec![0.0; k];
        Self {
            opts,
            tab: Tableau::new(),
            n,
            t: 0.0,
            t_prev: 0.0,
            t_end: 0.0,
            h: 0.0,
            h_last: 0.0,
            ctl: StepControl::default(),
            accepted_before: false,
            hacc: 0.0,
            erracc: 0.0,
            jac_valid: false,
            jac_age: 0,
            jac_current: false,
            jac_refresh: false,
            y: v(n),
            f0: v(n),
            y_prev: v(n),
            f_prev: v(n),
            ynew: v(n),
            fnew: v(n),
            errv: v(n),
            ystage: v(n),
            fstage: v(n),
            u: v(S * n),
            jac: v(n * n),
            ft: v(n),
            w: IterationMatrix::new(n),
            stats: Stats::default(),
        }
    }

    /// The step size that the next step will try.
    pub fn step_size(&self) -> f64 {
        self.h
    }

    /// Evaluates `W` and `f_t` at the current state if the reuse policy
    /// asks for it.
    fn update_jacobian<Sy: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut Sy,
    ) -> Result<(), IntegrationError> {
        let max_age = self.opts.jacobian_max_age.max(1);
        let needed =
            !self.jac_valid || self.jac_age >= max_age || (self.jac_refresh && !self.jac_current);
        if !needed {
            return Ok(());
        }
        let n = self.n;
        let t = self.t;
        self.stats.jacobian_evals += 1;
        let provided = sys
            .jacobian(t, &self.y, &mut self.jac)
            .map_err(|source| IntegrationError::Rhs { t, source })?;
        let eps = f64::EPSILON;
        if provided {
            if let Some(k) = first_non_finite(&self.jac) {
                return Err(IntegrationError::NonFinite {
                    t,
                    index: k / n,
                    quantity: Quantity::Derivative,
                });
            }
        } else {
            self.ystage.copy_from_slice(&self.y);
            for j in 0..n {
                let yj = self.y[j];
                let delta = (eps * yj.abs().max(1e-5)).sqrt();
                self.ystage[j] = yj + delta;
                let d = self.ystage[j] - yj;
                eval_rhs(sys, t, &self.ystage, &mut self.fstage, &mut self.stats)?;
                for i in 0..n {
                    self.jac[i * n + j] = (self.fstage[i] - self.f0[i]) / d;
                }
                self.ystage[j] = yj;
            }
        }
        if self.opts.time_derivative {
            let dt = (eps * t.abs().max(1e-5)).sqrt();
            let t1 = t + dt;
            let d = t1 - t;
            eval_rhs(sys, t1, &self.y, &mut self.fstage, &mut self.stats)?;
            for i in 0..n {
                self.ft[i] = (self.fstage[i] - self.f0[i]) / d;
            }
        } else {
            self.ft.fill(0.0);
        }
        self.w.set_jacobian(&self.jac);
        self.jac_valid = true;
        self.jac_age = 0;
        self.jac_current = true;
        self.jac_refresh = false;
        Ok(())
    }

    /// One attempt with step `h` using the current `W`: factorises the
    /// iteration matrix, computes the stages, `ynew` and the error norm.
    fn attempt<Sy: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut Sy,
        h: f64,
    ) -> Result<Attempt, IntegrationError> {
        let n = self.n;
        let t = self.t;
        let tab = &self.tab;
        let diag = 1.0 / (h * GAMMA);
        self.stats.lu_decompositions += 1;
        if self.w.factor(diag, &self.jac).is_err() {
            return Ok(Attempt::Singular);
        }
        for i in 0..S {
            let ts = t + tab.alpha[i] * h;
            if i == 0 {
                self.fstage.copy_from_slice(&self.f0);
            } else {
                self.ystage.copy_from_slice(&self.y);
                for j in 0..i {
                    let a = tab.a[i][j];
                    let uj = &self.u[j * n..(j + 1) * n];
                    for (ys, u) in self.ystage.iter_mut().zip(uj) {
                        *ys += a * u;
                    }
                }
                if let Some(k) = first_non_finite(&self.ystage) {
                    return Ok(Attempt::NonFinite(ts, k, Quantity::State));
                }
                self.stats.rhs_evals += 1;
                sys.rhs(ts, &self.ystage, &mut self.fstage)
                    .map_err(|source| IntegrationError::Rhs { t: ts, source })?;
                if let Some(k) = first_non_finite(&self.fstage) {
                    return Ok(Attempt::NonFinite(ts, k, Quantity::Derivative));
                }
            }
            let (done, rest) = self.u.split_at_mut(i * n);
            let ui = &mut rest[..n];
            ui.copy_from_slice(&self.fstage);
            for j in 0..i {
                let c = tab.c[i][j] / h;
                for (x, u) in ui.iter_mut().zip(&done[j * n..(j + 1) * n]) {
                    *x += c * u;
                }
            }
            if self.opts.time_derivative {
                let g = tab.gsum[i] * h;
                for (x, ft) in ui.iter_mut().zip(&self.ft) {
                    *x += g * ft;
                }
            }
            self.w.solve(ui);
        }
        self.ynew.copy_from_slice(&self.y);
        self.errv.fill(0.0);
        for j in 0..S {
            let (m, e) = (tab.m[j], tab.e[j]);
            let uj = &self.u[j * n..(j + 1) * n];
            for k in 0..n {
                self.ynew[k] += m * uj[k];
                self.errv[k] += e * uj[k];
            }
        }
        if let Some(k) = first_non_finite(&self.ynew) {
            return Ok(Attempt::NonFinite(t + h, k, Quantity::State));
        }
        Ok(Attempt::Done(error_norm(
            &self.errv,
            &self.y,
            &self.ynew,
            self.opts.atol,
            self.opts.rtol,
        )))
    }

    /// Evaluates `f(t + h, ynew)` and, if finite, accepts the step.
    fn commit<Sy: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut Sy,
        h: f64,
        last: bool,
    ) -> Result<Option<(f64, usize, Quantity)>, IntegrationError> {
        let t1 = if last { self.t_end } else { self.t + h };
        self.stats.rhs_evals += 1;
        sys.rhs(t1, &self.ynew, &mut self.fnew)
            .map_err(|source| IntegrationError::Rhs { t: t1, source })?;
        if let Some(k) = first_non_finite(&self.fnew) {
            return Ok(Some((t1, k, Quantity::Derivative)));
        }
        std::mem::swap(&mut self.y_prev, &mut self.y);
        std::mem::swap(&mut self.f_prev, &mut self.f0);
        std::mem::swap(&mut self.y, &mut self.ynew);
        std::mem::swap(&mut self.f0, &mut self.fnew);
        self.t_prev = self.t;
        self.t = t1;
        self.h_last = h;
        self.jac_age += 1;
        self.jac_current = false;
        self.jac_refresh = false;
        self.stats.steps += 1;
        Ok(None)
    }

    /// An attempt met a non-finite value: shrink and retry with a fresh
    /// Jacobian, or give up (see [`StepControl::nonfinite`]).
    fn nonfinite_retry(&mut self, t: f64, index: usize, quantity: Quantity) -> Result<(), IntegrationError> {
        self.ctl.nonfinite(&mut self.h, &mut self.stats, t, index, quantity)?;
        self.jac_refresh = true;
        Ok(())
    }
}

/// Whether a rejected step (error norm `err`) asks for a fresh Jacobian:
/// a first rejection by a small margin is the step-size controller's doing,
/// not the matrix's; a second rejection in a row, or a large error, is.
fn wants_fresh_jacobian(rejected_before: bool, err: f64) -> bool {
    rejected_before || err > REFRESH_ERROR
}

/// Gustafsson's predictive step-size factor (`h_new = h / fac`), as in
/// Hairer's RODAS: from this step's error `err` and the previous accepted
/// step's size `h_acc` and error `err_acc`,
/// `fac = (h_acc / h) (err² / err_acc)^(1/3) / safe`, clamped to
/// `[1/facmax, 1/facmin] = [facc2, facc1]`.
fn gustafsson_factor(h: f64, err: f64, h_acc: f64, err_acc: f64, safe: f64, facc1: f64, facc2: f64) -> f64 {
    let fac = (h_acc / h) * (err * err / err_acc).cbrt() / safe;
    facc2.max(facc1.min(fac))
}

impl Integrator for Ros34Pw2 {
    fn dim(&self) -> usize {
        self.n
    }

    fn start<Sy: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut Sy,
        t0: f64,
        y0: &[f64],
        t_end: f64,
    ) -> Result<(), IntegrationError> {
        check_dims(self.n, sys, y0)?;
        check_times(t0, t_end)?;
        check_tolerances(self.opts.rtol, self.opts.atol)?;
        check_state(t0, y0)?;
        self.y.copy_from_slice(y0);
        self.y_prev.copy_from_slice(y0);
        self.t = t0;
        self.t_prev = t0;
        self.t_end = t_end;
        self.h_last = 0.0;
        self.ctl.start(t0, t_end, self.opts.max_step);
        self.accepted_before = false;
        self.hacc = 0.0;
        self.erracc = 0.0;
        let warm = self.opts.warm_restart && self.jac_valid && self.h.is_finite() && self.h != 0.0;
        let h_warm = self.h.abs();
        if !warm {
            self.jac_valid = false;
            self.jac_age = 0;
        }
        self.jac_current = false;
        self.jac_refresh = false;
        if t_end == t0 {
            self.h = 0.0;
            return Ok(());
        }
        eval_rhs(sys, t0, y0, &mut self.f0, &mut self.stats)?;
        self.f_prev.copy_from_slice(&self.f0);
        self.h = match self.opts.initial_step {
            _ if warm => h_warm.min(self.ctl.hmax).copysign(self.ctl.posneg),
            Some(h0) if h0 != 0.0 => h0.abs().min(self.ctl.hmax).copysign(self.ctl.posneg),
            _ => hinit(
                sys,
                t0,
                &self.y,
                &self.f0,
                self.ctl.posneg,
                3.0,
                self.ctl.hmax,
                self.opts.atol,
                self.opts.rtol,
                &mut self.ystage,
                &mut self.fstage,
                &mut self.stats,
            )?,
        };
        Ok(())
    }

    fn step<Sy: OdeSystem + ?Sized>(&mut self, sys: &mut Sy) -> Result<(), IntegrationError> {
        if self.t == self.t_end {
            return Ok(());
        }
        let facc1 = 1.0 / self.opts.facmin;
        let facc2 = 1.0 / self.opts.facmax;
        let safe = self.opts.safety;
        loop {
            let last = self.ctl.begin_attempt(self.t, &mut self.h, self.t_end, self.opts.max_steps)?;
            self.update_jacobian(sys)?;
            let h = self.h;
            let err = match self.attempt(sys, h)? {
                Attempt::Done(err) if err.is_finite() => err,
                Attempt::Done(_) => {
                    self.nonfinite_retry(self.t + h, 0, Quantity::State)?;
                    continue;
                }
                Attempt::NonFinite(t, k, q) => {
                    self.nonfinite_retry(t, k, q)?;
                    continue;
                }
                Attempt::Singular => {
                    self.stats.rejected += 1;
                    self.ctl.reject = true;
                    self.h *= 0.5;
                    continue;
                }
            };
            let mut fac = facc2.max(facc1.min(err.cbrt() / safe));
            let mut hnew = h / fac;
            if err <= 1.0 {
                if let Some((t, k, q)) = self.commit(sys, h, last)? {
                    self.nonfinite_retry(t, k, q)?;
                    continue;
                }
                if self.opts.predictive {
                    if self.accepted_before {
                        fac = fac.max(gustafsson_factor(h, err, self.hacc, self.erracc, safe, facc1, facc2));
                        hnew = h / fac;
                    }
                    self.hacc = h;
                    self.erracc = err.max(1.0e-2);
                }
                self.accepted_before = true;
                self.ctl.clear_nonfinite();
                self.h = self.ctl.next_step(h, hnew);
                return Ok(());
            }
            self.stats.rejected += 1;
            self.jac_refresh = wants_fresh_jacobian(self.ctl.reject, err);
            self.ctl.reject = true;
            self.h = hnew;
        }
    }

    fn t(&self) -> f64 {
        self.t
    }

    fn y(&self) -> &[f64] {
        &self.y
    }

    fn t_prev(&self) -> f64 {
        self.t_prev
    }

    fn dense_output(&self, t: f64, out: &mut [f64]) {
        hermite(
            self.t_prev,
            self.h_last,
            &self.y_prev,
            &self.f_prev,
            &self.y,
            &self.f0,
            t,
            out,
        );
    }

    fn stats(&self) -> Stats {
        self.stats
    }

    fn replace_state<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, y: &[f64]) -> Result<(), IntegrationError> {
        self.y.copy_from_slice(y);
        eval_rhs(sys, self.t, y, &mut self.f0, &mut self.stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::events::NoObserver;
    use crate::integrate::test_problems::*;

    #[test]
    fn rosenbrock_order_conditions() {
        // Classical Rosenbrock conditions up to order 3 (Hairer–Wanner IV.7,
        // Table 7.1) with β_ij = α_ij + γ_ij, β'_i = Σ_{j<i} β_ij.
        let g = GAMMA;
        let mut beta = [[0.0; S]; S];
        for i in 0..S {
            for j in 0..i {
                beta[i][j] = ALPHA[i][j] + GAMMA_IJ[i][j];
            }
        }
        let alpha: Vec<f64> = (0..S).map(|i| ALPHA[i].iter().sum()).collect();
        let betap: Vec<f64> = (0..S).map(|i| beta[i].iter().sum()).collect();
        let sum = |f: &dyn Fn(usize) -> f64| (0..S).map(f).sum::<f64>();
        let tol = 1e-14;
        assert!((sum(&|i| B[i]) - 1.0).abs() < tol);
        assert!((sum(&|i| B[i] * betap[i]) - (0.5 - g)).abs() < tol);
        assert!((sum(&|i| B[i] * alpha[i] * alpha[i]) - 1.0 / 3.0).abs() < tol);
        let s3 = sum(&|i| B[i] * (0..S).map(|j| beta[i][j] * betap[j]).sum::<f64>());
        assert!((s3 - (1.0 / 6.0 - g + g * g)).abs() < tol);
        // Embedded method: order 2.
        assert!((sum(&|i| BHAT[i]) - 1.0).abs() < tol);
        assert!((sum(&|i| BHAT[i] * betap[i]) - (0.5 - g)).abs() < tol);
        // W-method conditions of order 2 (W arbitrary): Σ b_i α'_i = 1/2 and
        // Σ b_i γ'_i = −γ separately.
        let gammap: Vec<f64> = (0..S).map(|i| GAMMA_IJ[i][..i].iter().sum()).collect();
        assert!((sum(&|i| B[i] * alpha[i]) - 0.5).abs() < tol);
        assert!((sum(&|i| B[i] * gammap[i]) + g).abs() < tol);
        // Stiffly accurate: b_i = α_4i + γ_4i, α_4 = 1.
        for i in 0..S {
            assert!((B[i] - (ALPHA[3][i] + GAMMA_IJ[3][i])).abs() < tol);
        }
        assert_eq!(alpha[3], 1.0);
    }

    #[test]
    fn l_stable() {
        // R(z) = 1 + z bᵀ (I − z Bm)⁻¹ 1 with Bm = α + Γ; R(∞) = 1 − bᵀ Bm⁻¹ 1.
        let mut bm = [[0.0; S]; S];
        for i in 0..S {
            for j in 0..=i {
                bm[i][j] = ALPHA[i][j] + GAMMA_IJ[i][j];
            }
        }
        // Solve Bm x = 1 (lower triangular).
        let mut x = [0.0; S];
        for i in 0..S {
            let mut s = 1.0;
            for j in 0..i {
                s -= bm[i][j] * x[j];
            }
            x[i] = s / bm[i][i];
        }
        let r_inf = 1.0 - (0..S).map(|i| B[i] * x[i]).sum::<f64>();
        assert!(r_inf.abs() < 1e-14, "R(inf) = {r_inf}");
        // |R(iy)| <= 1 on the imaginary axis (A-stability spot check).
        for k in 0..200 {
            let y = 10f64.powf(-3.0 + 9.0 * k as f64 / 200.0);
            let r = stability_function_abs(&bm, 0.0, y);
            assert!(r <= 1.0 + 1e-12, "|R({y}i)| = {r}");
        }
    }

    /// |R(x + iy)| by complex forward substitution.
    fn stability_function_abs(bm: &[[f64; S]; S], x: f64, y: f64) -> f64 {
        // (I - z Bm) w = 1, R = 1 + z bᵀ w
        let (zr, zi) = (x, y);
        let mut wr = [0.0; S];
        let mut wi = [0.0; S];
        for i in 0..S {
            let (mut sr, mut si) = (1.0, 0.0);
            for j in 0..i {
                // + z bm_ij w_j
                let (ar, ai) = (zr * bm[i][j], zi * bm[i][j]);
                sr += ar * wr[j] - ai * wi[j];
                si += ar * wi[j] + ai * wr[j];
            }
            // divide by 1 - z bm_ii
            let (dr, di) = (1.0 - zr * bm[i][i], -zi * bm[i][i]);
            let d = dr * dr + di * di;
            wr[i] = (sr * dr + si * di) / d;
            wi[i] = (si * dr - sr * di) / d;
        }
        let (mut rr, mut ri) = (1.0, 0.0);
        for i in 0..S {
            let (ar, ai) = (zr * B[i], zi * B[i]);
            rr += ar * wr[i] - ai * wi[i];
            ri += ar * wi[i] + ai * wr[i];
        }
        (rr * rr + ri * ri).sqrt()
    }

    fn fixed(p: &Problem, jac: JacMode, max_age: usize, nsteps: usize) -> (f64, f64) {
        fixed_steps(&mut p.sys_with(jac), &p.y0, p.t1, &|t| p.exact(t), max_age, nsteps)
    }

    /// `nsteps` equal steps from 0 to `t1` (the Jacobian reused for
    /// `max_age` steps): the error at `t1` and the worst dense-output error.
    fn fixed_steps<Sy: OdeSystem>(
        sys: &mut Sy,
        y0: &[f64],
        t1: f64,
        exact: &dyn Fn(f64) -> Vec<f64>,
        max_age: usize,
        nsteps: usize,
    ) -> (f64, f64) {
        let mut r = Ros34Pw2::new(
            y0.len(),
            Ros34Pw2Options {
                jacobian_max_age: max_age,
                ..Default::default()
            },
        );
        r.start(sys, 0.0, y0, t1).unwrap();
        let h = t1 / nsteps as f64;
        let mut worst_dense: f64 = 0.0;
        let mut out = vec![0.0; y0.len()];
        for k in 0..nsteps {
            r.update_jacobian(sys).unwrap();
            let Attempt::Done(_) = r.attempt(sys, h).unwrap() else {
                panic!()
            };
            assert!(r.commit(sys, h, k + 1 == nsteps).unwrap().is_none());
            for th in [0.3, 0.6] {
                let t = r.t_prev + th * h;
                r.dense_output(t, &mut out);
                worst_dense = worst_dense.max(max_err(&out, &exact(t)));
            }
        }
        (max_err(&r.y, &exact(t1)), worst_dense)
    }

    #[test]
    fn observed_order_is_three() {
        for p in problems() {
            // Reused Jacobians (W-method): the reuse window is kept fixed in
            // time (age doubles with the number of steps) so that W − J is the
            // same function of t in both runs.
            for (jac, age) in [
                (JacMode::Exact, 1),
                (JacMode::None, 1),
                (JacMode::None, 5),
                (JacMode::Perturbed(0.7), 1),
                (JacMode::Perturbed(-0.3), 5),
            ] {
                let (e1, d1) = fixed(&p, jac, age, 20);
                let (e2, d2) = fixed(&p, jac, 2 * age - (age == 1) as usize, 40);
                let order = (e1 / e2).log2();
                assert!(
                    (order - 3.0).abs() < 0.3,
                    "{} {jac:?} age {age}: order {order} ({e1:e} {e2:e})",
                    p.name
                );
                let dorder = (d1 / d2).log2();
                assert!(dorder > 2.7, "{} {jac:?}: dense order {dorder}", p.name);
            }
        }
    }

    #[test]
    fn observed_order_is_three_with_explicit_time() {
        // y' = -2y + sin 3t: the explicit time enters at the stage times
        // t + α_i h (the f_t term does not show in the order: a W-method
        // keeps it with any matrix, the augmented one [J f_t; 0 0] too).
        struct Forcing;
        impl OdeSystem for Forcing {
            fn dim(&self) -> usize {
                1
            }
            fn rhs(&mut self, t: f64, y: &[f64], d: &mut [f64]) -> Result<(), super::super::RhsError> {
                d[0] = -2.0 * y[0] + (3.0 * t).sin();
                Ok(())
            }
        }
        // y = A e^{-2t} + (2 sin 3t - 3 cos 3t) / 13, y(0) = 1.
        let exact = |t: f64| vec![(16.0 / 13.0) * (-2.0 * t).exp() + (2.0 * (3.0 * t).sin() - 3.0 * (3.0 * t).cos()) / 13.0];
        let (e1, d1) = fixed_steps(&mut Forcing, &[1.0], 2.0, &exact, 1, 20);
        let (e2, d2) = fixed_steps(&mut Forcing, &[1.0], 2.0, &exact, 1, 40);
        let order = (e1 / e2).log2();
        assert!((order - 3.0).abs() < 0.3, "order {order} ({e1:e} {e2:e})");
        assert!((d1 / d2).log2() > 2.7, "dense order {}", (d1 / d2).log2());
        assert!(e2 < 1e-5, "{e2:e}");
    }

    #[test]
    fn embedded_estimate_has_order_three_locally() {
        // Local error of the order-2 embedded solution ~ h^3.
        for p in problems() {
            let mut sys = p.sys_with(JacMode::Exact);
            let mut est = |h: f64| {
                let mut r = Ros34Pw2::new(
                    p.y0.len(),
                    Ros34Pw2Options {
                        rtol: 0.0,
                        atol: 1.0,
                        ..Default::default()
                    },
                );
                r.start(&mut sys, 0.0, &p.y0, p.t1).unwrap();
                r.update_jacobian(&mut sys).unwrap();
                let Attempt::Done(e) = r.attempt(&mut sys, h).unwrap() else {
                    panic!()
                };
                e
            };
            let q = (est(0.02) / est(0.01)).log2();
            assert!((q - 3.0).abs() < 0.3, "{}: estimate order {q}", p.name);
        }
    }

    /// y' = A y, eigenvalues -1 and -1e5, A = Q diag(-1, -1e5) Qᵀ.
    struct StiffLinear {
        a: [f64; 4],
    }
    impl StiffLinear {
        fn new() -> Self {
            let (c, s) = (0.6f64, 0.8f64);
            let (l1, l2) = (-1.0, -1e5);
            Self {
                a: [
                    c * c * l1 + s * s * l2,
                    c * s * (l1 - l2),
                    c * s * (l1 - l2),
                    s * s * l1 + c * c * l2,
                ],
            }
        }
        fn exact(&self, t: f64, y0: &[f64]) -> Vec<f64> {
            let (c, s) = (0.6f64, 0.8f64);
            let z1 = c * y0[0] + s * y0[1];
            let z2 = -s * y0[0] + c * y0[1];
            let (w1, w2) = (z1 * (-t).exp(), z2 * (-1e5 * t).exp());
            vec![c * w1 - s * w2, s * w1 + c * w2]
        }
    }
    impl OdeSystem for StiffLinear {
        fn dim(&self) -> usize {
            2
        }
        fn rhs(&mut self, _t: f64, y: &[f64], d: &mut [f64]) -> Result<(), super::super::RhsError> {
            d[0] = self.a[0] * y[0] + self.a[1] * y[1];
            d[1] = self.a[2] * y[0] + self.a[3] * y[1];
            Ok(())
        }
    }

    #[test]
    fn stiff_linear_problem_takes_few_steps() {
        let mut sys = StiffLinear::new();
        let y0 = [1.0, 0.5];
        let mut r = Ros34Pw2::new(
            2,
            Ros34Pw2Options {
                rtol: 1e-6,
                atol: 1e-8,
                ..Default::default()
            },
        );
        let mut y = y0;
        r.solve(&mut sys, 0.0, &mut y, 10.0, &mut [], &mut NoObserver)
            .unwrap();
        let exact = sys.exact(10.0, &y0);
        let err = max_err(&y, &exact);
        let s = r.stats();
        println!("stiff linear: err {err:e}, {s:?}");
        // An explicit method would need > 10 / 3e-5 ≈ 3e5 steps for stability.
        assert!(s.steps < 400, "{s:?}");
        assert!(err < 1e-6 * 5.0, "err {err}");
        assert!(s.jacobian_evals < s.steps, "{s:?}");
    }

    #[test]
    fn van_der_pol_stiff_against_tight_reference() {
        let mu = 1000.0;
        let t_end = 2000.0;
        let run = |tol: f64| {
            let mut r = Ros34Pw2::new(
                2,
                Ros34Pw2Options {
                    rtol: tol,
                    atol: tol,
                    max_steps: 2_000_000,
                    ..Default::default()
                },
            );
            let mut y = [2.0, 0.0];
            r.solve(
                &mut VanDerPol { mu },
                0.0,
                &mut y,
                t_end,
                &mut [],
                &mut NoObserver,
            )
            .unwrap();
            (y, r.stats())
        };
        let (yref, sref) = run(1e-11);
        let (y, s) = run(1e-6);
        println!("vdp mu=1000: tol 1e-6 {y:?} {s:?}; reference {yref:?} {sref:?}");
        let rel = ((y[0] - yref[0]) / yref[0]).abs();
        assert!(
            rel < 1e-4,
            "y1 {} vs {} (rel {rel}); {s:?} ref {sref:?}",
            y[0],
            yref[0]
        );
        // Two relaxation jumps, yet only a few thousand steps: the step is
        // limited by accuracy, not by the ~1e3·(y1²−1) stiffness.
        assert!(s.steps < 3000, "{s:?}");
        // Independent check of the reference with the explicit method (which
        // needs ~1e6 stability-limited steps here).
        let mut dp = crate::integrate::DormandPrince54::new(
            2,
            crate::integrate::DormandPrinceOptions {
                max_steps: 5_000_000,
                ..Default::default()
            },
        );
        let mut ydp = [2.0, 0.0];
        dp.solve(
            &mut VanDerPol { mu },
            0.0,
            &mut ydp,
            t_end,
            &mut [],
            &mut NoObserver,
        )
        .unwrap();
        assert!(
            ((ydp[0] - yref[0]) / yref[0]).abs() < 1e-5,
            "dopri5 {ydp:?} vs {yref:?}"
        );
        assert!(dp.stats().steps > 100 * s.steps);
        // Finite-difference Jacobian gives the same answer within tolerance.
        struct VdpFd(VanDerPol);
        impl OdeSystem for VdpFd {
            fn dim(&self) -> usize {
                2
            }
            fn rhs(
                &mut self,
                t: f64,
                y: &[f64],
                d: &mut [f64],
            ) -> Result<(), super::super::RhsError> {
                self.0.rhs(t, y, d)
            }
        }
        let mut r = Ros34Pw2::new(
            2,
            Ros34Pw2Options {
                rtol: 1e-6,
                atol: 1e-6,
                ..Default::default()
            },
        );
        let mut yfd = [2.0, 0.0];
        r.solve(
            &mut VdpFd(VanDerPol { mu }),
            0.0,
            &mut yfd,
            t_end,
            &mut [],
            &mut NoObserver,
        )
        .unwrap();
        let rel = ((yfd[0] - yref[0]) / yref[0]).abs();
        assert!(rel < 1e-3, "fd: rel {rel}");
    }

    #[test]
    fn adaptive_tolerance_proportionality() {
        let make = |n, tol| Ros34Pw2::new(n, Ros34Pw2Options { rtol: tol, atol: tol, ..Default::default() });
        assert_error_falls_with_tolerance(make, &[1e-4, 1e-6, 1e-8, 1e-10], 100.0);
    }

    #[test]
    fn non_autonomous_stiff_forcing() {
        // y' = -1e4 (y - sin t) + cos t, y(0) = 0: y = sin t (Prothero–Robinson).
        struct Pr;
        impl OdeSystem for Pr {
            fn dim(&self) -> usize {
                1
            }
            fn rhs(
                &mut self,
                t: f64,
                y: &[f64],
                d: &mut [f64],
            ) -> Result<(), super::super::RhsError> {
                d[0] = -1e4 * (y[0] - t.sin()) + t.cos();
                Ok(())
            }
        }
        let mut r = Ros34Pw2::new(
            1,
            Ros34Pw2Options {
                rtol: 1e-6,
                atol: 1e-8,
                ..Default::default()
            },
        );
        let mut y = [0.0];
        r.solve(&mut Pr, 0.0, &mut y, 3.0, &mut [], &mut NoObserver)
            .unwrap();
        assert!((y[0] - 3f64.sin()).abs() < 1e-5, "{}", y[0]);
        assert!(r.stats().steps < 300, "{:?}", r.stats());
    }

    #[test]
    fn underflow_past_singularity() {
        assert_underflows_at_the_pole(&mut Ros34Pw2::new(1, Ros34Pw2Options::default()));
    }

    #[test]
    fn nan_derivative_is_reported_with_component() {
        assert_reports_nan_derivative(&mut Ros34Pw2::new(3, Ros34Pw2Options::default()), 0.5);
    }

    #[test]
    fn jacobian_reuse_policy() {
        let mut r = Ros34Pw2::new(
            2,
            Ros34Pw2Options {
                jacobian_max_age: 4,
                rtol: 1e-8,
                atol: 1e-8,
                ..Default::default()
            },
        );
        let mut y = [1.0, 0.0];
        r.solve(&mut Oscillator, 0.0, &mut y, 20.0, &mut [], &mut NoObserver)
            .unwrap();
        let s = r.stats();
        assert!(s.jacobian_evals >= s.steps / 4, "{s:?}");
        assert!(s.jacobian_evals <= s.steps / 4 + s.rejected + 1, "{s:?}");
        assert!((y[0] - 20f64.cos()).abs() < 1e-6);
        // One factorisation per attempt.
        assert_eq!(s.lu_decompositions, s.steps + s.rejected, "{s:?}");
        // Each FD Jacobian costs n + 1 (f_t) evaluations; each step 4; hinit 1; start 1.
        assert_eq!(
            s.rhs_evals,
            2 + 3 * s.jacobian_evals + 3 * (s.steps + s.rejected) + s.steps
        );
    }

    #[test]
    fn first_step_size() {
        // Hairer's heuristic with order 3 on y' = -y, y0 = 1,
        // rtol = atol = 1e-6 (the hand computation of dopri5's test):
        // h = min(1, (0.01 / 5e5)^(1/3), 10).
        let opts = Ros34Pw2Options { rtol: 1e-6, atol: 1e-6, ..Default::default() };
        let mut r = Ros34Pw2::new(1, opts);
        r.start(&mut Decay, 0.0, &[1.0], 10.0).unwrap();
        let expect = (2e-8f64).powf(1.0 / 3.0);
        assert!((r.step_size() - expect).abs() < 1e-12 * expect, "{}", r.step_size());
        // The step taken is the one announced, when accepted at once.
        r.step(&mut Decay).unwrap();
        assert_eq!(r.stats().rejected, 0);
        assert!((r.t() - r.t_prev() - expect).abs() < 1e-15, "{}", r.t() - r.t_prev());
        let next = r.step_size();
        assert!(next > expect, "{next}");
        r.step(&mut Decay).unwrap();
        assert!((r.t() - r.t_prev() - next).abs() < 1e-15, "{}", r.t() - r.t_prev());
        // A given first step keeps its size, points the way time runs and
        // is capped by the maximum step.
        for (t_end, h0, hmax, expect) in [
            (10.0, 0.1, None, 0.1),
            (-10.0, 0.1, None, -0.1),
            (10.0, -0.1, None, 0.1),
            (10.0, 0.1, Some(0.05), 0.05),
            (10.0, 0.0, None, expect), // zero: the heuristic
        ] {
            let opts = Ros34Pw2Options { initial_step: Some(h0), max_step: hmax, ..opts };
            let mut r = Ros34Pw2::new(1, opts);
            r.start(&mut Decay, 0.0, &[1.0], t_end).unwrap();
            assert!((r.step_size() - expect).abs() < 1e-15, "h0 {h0}, t_end {t_end}, hmax {hmax:?}: {}", r.step_size());
        }
    }

    /// A non-autonomous nonlinear system with its Jacobian and `∂f/∂t`.
    struct Forced;
    impl Forced {
        fn jacobian(t: f64, y: &[f64]) -> [f64; 4] {
            [-2.0 * y[0], (3.0 * t).sin(), y[1], y[0] - 0.5 * y[1]]
        }
        fn time_derivative(t: f64, y: &[f64]) -> [f64; 2] {
            [3.0 * (3.0 * t).cos() * y[1], 2.0 * t]
        }
    }
    impl OdeSystem for Forced {
        fn dim(&self) -> usize {
            2
        }
        fn rhs(&mut self, t: f64, y: &[f64], d: &mut [f64]) -> Result<(), super::super::RhsError> {
            d[0] = -y[0] * y[0] + (3.0 * t).sin() * y[1];
            d[1] = y[0] * y[1] - 0.25 * y[1] * y[1] + t * t;
            Ok(())
        }
    }

    #[test]
    fn finite_difference_jacobian_and_time_derivative() {
        // As a W-method the integrator keeps its order with a wrong matrix,
        // so the solution alone cannot tell a wrong Jacobian: compare it.
        for t in [2.0, -0.3, 5.0] {
            let y = [0.7, -1.3];
            let mut r = Ros34Pw2::new(2, Ros34Pw2Options::default());
            r.start(&mut Forced, t, &y, t + 1.0).unwrap();
            r.update_jacobian(&mut Forced).unwrap();
            let (jac, ft) = (Forced::jacobian(t, &y), Forced::time_derivative(t, &y));
            for k in 0..4 {
                assert!((r.jac[k] - jac[k]).abs() < 1e-6 * (1.0 + jac[k].abs()), "t {t}: J[{k}] {} vs {}", r.jac[k], jac[k]);
            }
            for i in 0..2 {
                assert!((r.ft[i] - ft[i]).abs() < 1e-6 * (1.0 + ft[i].abs()), "t {t}: ft[{i}] {} vs {}", r.ft[i], ft[i]);
            }
        }
    }

    /// y' = λ(t) y with λ going from -1 to -1e5 around t = 1, its Jacobian
    /// provided; records the times at which the Jacobian is formed.
    struct Stiffening {
        jac_times: Vec<f64>,
    }
    impl Stiffening {
        fn lambda(t: f64) -> f64 {
            -1.0 - 0.5e5 * (1.0 + (50.0 * (t - 1.0)).tanh())
        }
    }
    impl OdeSystem for Stiffening {
        fn dim(&self) -> usize {
            1
        }
        fn rhs(&mut self, t: f64, y: &[f64], d: &mut [f64]) -> Result<(), super::super::RhsError> {
            d[0] = Self::lambda(t) * y[0];
            Ok(())
        }
        fn jacobian(&mut self, t: f64, _y: &[f64], jac: &mut [f64]) -> Result<bool, super::super::RhsError> {
            self.jac_times.push(t);
            jac[0] = Self::lambda(t);
            Ok(true)
        }
    }

    #[test]
    fn a_badly_rejected_step_refreshes_the_jacobian() {
        // With reuse for up to 10 000 steps, the Jacobian of the mild phase
        // would make every stiff step explicit-like (h ≲ 3e-5, ~3e4
        // steps): only the refresh after a rejection keeps it implicit.
        let opts = Ros34Pw2Options { jacobian_max_age: 10_000, time_derivative: false, ..Default::default() };
        let mut r = Ros34Pw2::new(1, opts);
        let mut sys = Stiffening { jac_times: vec![] };
        let mut y = [1.0];
        r.solve(&mut sys, 0.0, &mut y, 2.0, &mut [], &mut NoObserver).unwrap();
        let s = r.stats();
        assert!(s.steps < 2000, "{s:?}");
        assert!(s.jacobian_evals >= 2, "{s:?}");
        assert!(sys.jac_times.iter().any(|&t| Stiffening::lambda(t) < -1e4), "{:?}", sys.jac_times);
        // Never formed twice at the same point.
        for w in sys.jac_times.windows(2) {
            assert!(w[1] > w[0], "{:?}", sys.jac_times);
        }
        assert_eq!(s.jacobian_evals as usize, sys.jac_times.len());
        assert!(y[0].abs() < 1e-6, "{}", y[0]);
    }

    #[test]
    fn a_non_finite_provided_jacobian_names_its_row() {
        struct BadJacobian;
        impl OdeSystem for BadJacobian {
            fn dim(&self) -> usize {
                3
            }
            fn rhs(&mut self, _t: f64, y: &[f64], d: &mut [f64]) -> Result<(), super::super::RhsError> {
                d.copy_from_slice(y);
                Ok(())
            }
            fn jacobian(&mut self, _t: f64, _y: &[f64], jac: &mut [f64]) -> Result<bool, super::super::RhsError> {
                jac.fill(0.0);
                jac[2 * 3 + 1] = f64::INFINITY; // ∂f_2/∂y_1
                Ok(true)
            }
        }
        let mut r = Ros34Pw2::new(3, Ros34Pw2Options::default());
        let mut y = [1.0, 2.0, 3.0];
        let e = r.solve(&mut BadJacobian, 0.5, &mut y, 1.0, &mut [], &mut NoObserver).unwrap_err();
        assert!(
            matches!(e, IntegrationError::NonFinite { t, index: 2, quantity: Quantity::Derivative } if t == 0.5),
            "{e:?}"
        );
    }

    #[test]
    fn one_step_is_the_textbook_rosenbrock_formula() {
        // The integrator runs the transformed coefficients (Hairer–Wanner
        // IV.7.25: A, C, m); here one step in the textbook form IV.7.4',
        //   (I − hγJ) k_i = h f(t0 + α_i h, y0 + Σ α_ij k_j)
        //                   + γ_i h² f_t + hJ Σ γ_ij k_j,   y1 = y0 + Σ b_i k_i,
        // with J and f_t exact, on the nonlinear forced system (on a linear
        // problem with constant J the f_t term cancels from y1, and as a
        // W-method the order never sees it: the step's value does).
        struct ForcedExactJacobian;
        impl OdeSystem for ForcedExactJacobian {
            fn dim(&self) -> usize {
                2
            }
            fn rhs(&mut self, t: f64, y: &[f64], d: &mut [f64]) -> Result<(), super::super::RhsError> {
                Forced.rhs(t, y, d)
            }
            fn jacobian(&mut self, t: f64, y: &[f64], jac: &mut [f64]) -> Result<bool, super::super::RhsError> {
                jac.copy_from_slice(&Forced::jacobian(t, y));
                Ok(true)
            }
        }
        let f = |t: f64, y: [f64; 2]| {
            let mut d = [0.0; 2];
            Forced.rhs(t, &y, &mut d).unwrap();
            d
        };
        let (t0, y0) = (0.4, [0.7, -1.3]);
        let (jac, ft) = (Forced::jacobian(t0, &y0), Forced::time_derivative(t0, &y0));
        let jv = |v: [f64; 2]| [jac[0] * v[0] + jac[1] * v[1], jac[2] * v[0] + jac[3] * v[1]];
        for h in [0.2, -0.1] {
            // I − hγJ by Cramer's rule.
            let m = [1.0 - h * GAMMA * jac[0], -h * GAMMA * jac[1], -h * GAMMA * jac[2], 1.0 - h * GAMMA * jac[3]];
            let det = m[0] * m[3] - m[1] * m[2];
            let solve = |r: [f64; 2]| [(m[3] * r[0] - m[1] * r[1]) / det, (m[0] * r[1] - m[2] * r[0]) / det];
            let mut k = [[0.0; 2]; S];
            for i in 0..S {
                let alpha_i: f64 = ALPHA[i].iter().sum();
                let gamma_i: f64 = GAMMA_IJ[i][..=i].iter().sum();
                let mut yi = y0;
                let mut coupling = [0.0; 2];
                for j in 0..i {
                    for c in 0..2 {
                        yi[c] += ALPHA[i][j] * k[j][c];
                        coupling[c] += GAMMA_IJ[i][j] * k[j][c];
                    }
                }
                let (fi, jc) = (f(t0 + alpha_i * h, yi), jv(coupling));
                k[i] = solve([0, 1].map(|c| h * fi[c] + gamma_i * h * h * ft[c] + h * jc[c]));
            }
            let y1 = [0, 1].map(|c| y0[c] + (0..S).map(|i| B[i] * k[i][c]).sum::<f64>());
            let mut r = Ros34Pw2::new(2, Ros34Pw2Options::default());
            r.start(&mut ForcedExactJacobian, t0, &y0, t0 + 10.0 * h).unwrap();
            r.update_jacobian(&mut ForcedExactJacobian).unwrap();
            let Attempt::Done(_) = r.attempt(&mut ForcedExactJacobian, h).unwrap() else {
                panic!()
            };
            // f_t is a forward difference (~1e-8 relative): ~1e-10 here.
            for c in 0..2 {
                assert!((r.ynew[c] - y1[c]).abs() < 1e-9, "h {h}: y[{c}] {} vs {}", r.ynew[c], y1[c]);
            }
        }
    }

    #[test]
    fn predictive_controller() {
        // (0.08 / 0.1) (0.5² / 0.8)^(1/3) / 0.9, inside the clamp.
        let fac = gustafsson_factor(0.1, 0.5, 0.08, 0.8, 0.9, 5.0, 1.0 / 6.0);
        let expect = 0.8 * (0.3125f64).cbrt() / 0.9;
        assert!((fac - expect).abs() < 1e-15, "{fac} vs {expect}");
        assert_eq!(gustafsson_factor(0.1, 0.5, 8.0, 0.8, 0.9, 5.0, 1.0 / 6.0), 5.0);
        assert_eq!(gustafsson_factor(0.1, 1e-6, 0.08, 0.8, 0.9, 5.0, 1.0 / 6.0), 1.0 / 6.0);
        // In use it changes the steps: on van der Pol (μ = 10) it avoids
        // rejections that the standard controller makes.
        let run = |predictive: bool| {
            let opts = Ros34Pw2Options { predictive, rtol: 1e-6, atol: 1e-6, ..Default::default() };
            let mut r = Ros34Pw2::new(2, opts);
            let mut y = [2.0, 0.0];
            r.solve(&mut VanDerPol { mu: 10.0 }, 0.0, &mut y, 20.0, &mut [], &mut NoObserver).unwrap();
            r.stats()
        };
        let (with, without) = (run(true), run(false));
        assert!(with.rejected < without.rejected, "{with:?} vs {without:?}");
    }

    #[test]
    fn a_singular_iteration_matrix_halves_the_step() {
        // y' = λy with λ = 1 / (h0 γ): W = I/(h0 γ) − J is exactly zero at
        // the first step size.
        struct Resonant;
        impl OdeSystem for Resonant {
            fn dim(&self) -> usize {
                1
            }
            fn rhs(&mut self, _t: f64, y: &[f64], d: &mut [f64]) -> Result<(), super::super::RhsError> {
                d[0] = y[0] / (0.1 * GAMMA);
                Ok(())
            }
            fn jacobian(&mut self, _t: f64, _y: &[f64], jac: &mut [f64]) -> Result<bool, super::super::RhsError> {
                jac[0] = 1.0 / (0.1 * GAMMA);
                Ok(true)
            }
        }
        let opts = Ros34Pw2Options { initial_step: Some(0.1), rtol: 1.0, atol: 1.0, ..Default::default() };
        let mut r = Ros34Pw2::new(1, opts);
        r.start(&mut Resonant, 0.0, &[1.0], 1.0).unwrap();
        r.step(&mut Resonant).unwrap();
        let s = r.stats();
        assert_eq!((s.rejected, s.steps, s.lu_decompositions), (1, 1, 2), "{s:?}");
        assert_eq!(r.t(), 0.05);
    }

    #[test]
    fn warm_restart_keeps_the_jacobian_and_the_step() {
        for warm_restart in [false, true] {
            let opts = Ros34Pw2Options { warm_restart, ..Default::default() };
            let mut r = Ros34Pw2::new(2, opts);
            let mut y = [1.0, 0.0];
            r.solve(&mut Oscillator, 0.0, &mut y, 1.0, &mut [], &mut NoObserver).unwrap();
            let (before, h_before) = (r.stats(), r.step_size());
            r.start(&mut Oscillator, 1.0, &y, 2.0).unwrap();
            let after_start = r.stats();
            r.step(&mut Oscillator).unwrap();
            let after = r.stats();
            if warm_restart {
                let h = r.t() - 1.0;
                assert!((h - h_before).abs() < 1e-15, "the last proposed step: {h} vs {h_before}");
                assert_eq!(after.jacobian_evals, before.jacobian_evals, "no new Jacobian");
                assert_eq!(after_start.rhs_evals, before.rhs_evals + 1, "f(t0) only, no first-step probe");
            } else {
                assert_eq!(after.jacobian_evals, before.jacobian_evals + 1);
                assert_eq!(after_start.rhs_evals, before.rhs_evals + 2, "f(t0) and the first-step probe");
            }
        }
        // A restart after the integrator reached its end (h = 0 for a
        // zero-length interval) cannot reuse a step: it estimates one.
        let mut r = Ros34Pw2::new(1, Ros34Pw2Options { warm_restart: true, ..Default::default() });
        r.start(&mut Decay, 0.0, &[1.0], 0.0).unwrap();
        let before = r.stats();
        r.start(&mut Decay, 0.0, &[1.0], 1.0).unwrap();
        assert_eq!(r.stats().rhs_evals, before.rhs_evals + 2);
        assert!(r.step_size() > 0.0);
    }

    #[test]
    fn which_rejections_refresh_the_jacobian() {
        assert!(!wants_fresh_jacobian(false, 1.5));
        assert!(!wants_fresh_jacobian(false, REFRESH_ERROR));
        assert!(wants_fresh_jacobian(false, REFRESH_ERROR * 1.001));
        assert!(wants_fresh_jacobian(true, 1.5));
        assert!(wants_fresh_jacobian(true, 1e3));
    }
}
