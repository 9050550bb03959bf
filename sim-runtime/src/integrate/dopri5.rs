//! The Dormand–Prince 5(4) explicit Runge–Kutta pair with Hairer's dense
//! output and PI step-size control, following the Fortran code DOPRI5 of
//! Hairer & Wanner step for step.
//!
//! It is the workhorse for the non-stiff phases of a swing (and for models
//! without stiff shaft dampers): six right-hand-side evaluations per step
//! thanks to FSAL, a fourth-order continuous extension for event location,
//! and an error controller whose behaviour is well known from DOPRI5 so that
//! results can be compared with other implementations of the same code.

use super::control::StepControl;
use super::integrator::Integrator;
use super::system::{
    IntegrationError, OdeSystem, Quantity, Stats, check_dims, check_state, check_times, check_tolerances, error_norm,
    first_non_finite, hinit,
};

// Dormand & Prince (1980) coefficients, as in Hairer's CDOPRI.
const C2: f64 = 0.2;
const C3: f64 = 0.3;
const C4: f64 = 0.8;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 0.2;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
// Dense output of Shampine (1986), as in DOPRI5.
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// Options of [`DormandPrince54`]. The defaults are those of DOPRI5 except
/// the tolerances, which DOPRI5 requires from the caller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DormandPrinceOptions {
    /// Relative tolerance (default 1e-6).
    pub rtol: f64,
    /// Absolute tolerance (default 1e-8).
    pub atol: f64,
    /// Initial step size; `None` uses Hairer's heuristic (default).
    pub initial_step: Option<f64>,
    /// Maximum step size; `None` means `|t_end − t0|` (default).
    pub max_step: Option<f64>,
    /// Maximum number of step attempts (accepted + rejected) per start
    /// (default 100 000).
    pub max_steps: usize,
    /// Safety factor (default 0.9).
    pub safety: f64,
    /// Lower bound of `h_new / h` (default 0.2, DOPRI5's `FAC1`).
    pub facmin: f64,
    /// Upper bound of `h_new / h` (default 10, DOPRI5's `FAC2`).
    pub facmax: f64,
    /// PI stabilisation exponent (default 0.04; 0 gives the classical
    /// controller).
    pub beta: f64,
}

impl Default for DormandPrinceOptions {
    fn default() -> Self {
        Self {
            rtol: 1e-6,
            atol: 1e-8,
            initial_step: None,
            max_step: None,
            max_steps: 100_000,
            safety: 0.9,
            facmin: 0.2,
            facmax: 10.0,
            beta: 0.04,
        }
    }
}

/// Dormand–Prince 5(4) with FSAL, dense output of order 4 and PI control.
///
/// # Method
///
/// With `k1 = f(t, y)` (the last stage of the previous step, FSAL),
///
/// ```text
/// k_i = f(t + c_i h, y + h Σ_{j<i} a_ij k_j),  i = 2..7,
/// y1  = y + h Σ b_i k_i          (b = a_7·, so k7 = f(t + h, y1)),
/// err = h Σ e_i k_i              (difference to the embedded 4th-order solution)
/// ```
///
/// with the Dormand–Prince (1980) tableau (`c = 0, 1/5, 3/10, 4/5, 8/9, 1, 1`).
/// The error norm is `‖err‖ = sqrt(mean_i (err_i / (atol + rtol·max(|y_i|, |y1_i|)))²)`.
///
/// # Step-size control (as DOPRI5)
///
/// `fac11 = ‖err‖^(0.2 − 0.75 β)`, `fac = fac11 / facold^β`, clamped so that
/// `facmin ≤ h_new/h ≤ facmax` after division by the safety factor:
/// `h_new = h / max(1/facmax, min(1/facmin, fac/safety))`. A step is accepted
/// when `‖err‖ ≤ 1`; then `facold = max(‖err‖, 1e-4)`, `|h_new|` is limited to
/// the maximum step and, directly after a rejection, to `|h|`. A rejected step
/// is retried with `h / min(1/facmin, fac11/safety)`. The step is stretched to
/// hit `t_end` when `t + 1.01 h` would pass it. The initial step comes from
/// Hairer's `HINIT` heuristic (order 5). Stiffness detection of DOPRI5 is not
/// implemented.
///
/// # Dense output
///
/// Shampine's continuous extension of order 4 in DOPRI5's form, with
/// `θ = (t − t_old)/h`, `θ1 = 1 − θ`:
/// `u(θ) = r1 + θ (r2 + θ1 (r3 + θ (r4 + θ1 r5)))`, where `r1 = y`,
/// `r2 = y1 − y`, `r3 = h k1 − r2`, `r4 = r2 − h k7 − r3`,
/// `r5 = h Σ d_i k_i`.
///
/// # Restart
///
/// [`Integrator::start`] recomputes the FSAL derivative at the new state,
/// resets the PI memory (`facold = 1e-4`), the rejection flag and the step
/// counter, and takes a fresh initial step (heuristic or `initial_step`), so
/// an integration restarted from an event depends only on the restart state.
///
/// Non-finite values: a non-finite derivative at the initial point is an
/// error; a non-finite stage inside a step rejects the attempt and retries
/// with a quarter of the step, and after 10 such consecutive rejections (or if
/// the step then underflows) the [`IntegrationError::NonFinite`] is returned.
#[derive(Debug, Clone)]
pub struct DormandPrince54 {
    opts: DormandPrinceOptions,
    n: usize,
    t: f64,
    t_prev: f64,
    t_end: f64,
    h: f64,
    h_last: f64,
    ctl: StepControl,
    facold: f64,
    y: Vec<f64>,
    y1: Vec<f64>,
    ysti: Vec<f64>,
    k1: Vec<f64>,
    k2: Vec<f64>,
    k3: Vec<f64>,
    k4: Vec<f64>,
    k5: Vec<f64>,
    k6: Vec<f64>,
    k7: Vec<f64>,
    errv: Vec<f64>,
    rcont: [Vec<f64>; 5],
    stats: Stats,
}

/// Outcome of one step attempt.
enum Attempt {
    /// Stages computed; the error norm.
    Done(f64),
    /// A stage derivative or the new state was non-finite.
    NonFinite(f64, usize, Quantity),
}

impl DormandPrince54 {
    /// Creates the integrator and its workspace for `n` states.
    pub fn new(n: usize, opts: DormandPrinceOptions) -> Self {
        let v = || vec![0.0; n];
        Self {
            opts,
            n,
            t: 0.0,
            t_prev: 0.0,
            t_end: 0.0,
            h: 0.0,
            h_last: 0.0,
            ctl: StepControl::default(),
            facold: 1e-4,
            y: v(),
            y1: v(),
            ysti: v(),
            k1: v(),
            k2: v(),
            k3: v(),
            k4: v(),
            k5: v(),
            k6: v(),
            k7: v(),
            errv: v(),
            rcont: [v(), v(), v(), v(), v()],
            stats: Stats::default(),
        }
    }

    /// The step size that the next step will try.
    pub fn step_size(&self) -> f64 {
        self.h
    }

    /// One attempt with step `h` from `(t, y)`: fills `y1`, `k2..k7`,
    /// `errv`, `rcont[4]`; returns the error norm. Does not change the state.
    fn attempt<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        h: f64,
    ) -> Result<Attempt, IntegrationError> {
        let n = self.n;
        let t = self.t;
        macro_rules! stage {
            ($tt:expr, $y:expr, $k:expr) => {
                match stage_eval(sys, $tt, $y, $k, &mut self.stats)? {
                    Some((tt, i, q)) => return Ok(Attempt::NonFinite(tt, i, q)),
                    None => {}
                }
            };
        }
        for i in 0..n {
            self.y1[i] = self.y[i] + h * A21 * self.k1[i];
        }
        stage!(t + C2 * h, &self.y1, &mut self.k2);
        for i in 0..n {
            self.y1[i] = self.y[i] + h * (A31 * self.k1[i] + A32 * self.k2[i]);
        }
        stage!(t + C3 * h, &self.y1, &mut self.k3);
        for i in 0..n {
            self.y1[i] = self.y[i] + h * (A41 * self.k1[i] + A42 * self.k2[i] + A43 * self.k3[i]);
        }
        stage!(t + C4 * h, &self.y1, &mut self.k4);
        for i in 0..n {
            self.y1[i] = self.y[i]
                + h * (A51 * self.k1[i] + A52 * self.k2[i] + A53 * self.k3[i] + A54 * self.k4[i]);
        }
        stage!(t + C5 * h, &self.y1, &mut self.k5);
        for i in 0..n {
            self.ysti[i] = self.y[i]
                + h * (A61 * self.k1[i]
                    + A62 * self.k2[i]
                    + A63 * self.k3[i]
                    + A64 * self.k4[i]
                    + A65 * self.k5[i]);
        }
        let xph = t + h;
        stage!(xph, &self.ysti, &mut self.k6);
        for i in 0..n {
            self.y1[i] = self.y[i]
                + h * (A71 * self.k1[i]
                    + A73 * self.k3[i]
                    + A74 * self.k4[i]
                    + A75 * self.k5[i]
                    + A76 * self.k6[i]);
        }
        if let Some(i) = first_non_finite(&self.y1) {
            return Ok(Attempt::NonFinite(xph, i, Quantity::State));
        }
        stage!(xph, &self.y1, &mut self.k7);
        for i in 0..n {
            self.rcont[4][i] = h
                * (D1 * self.k1[i]
                    + D3 * self.k3[i]
                    + D4 * self.k4[i]
                    + D5 * self.k5[i]
                    + D6 * self.k6[i]
                    + D7 * self.k7[i]);
            self.errv[i] = (E1 * self.k1[i]
                + E3 * self.k3[i]
                + E4 * self.k4[i]
                + E5 * self.k5[i]
                + E6 * self.k6[i]
                + E7 * self.k7[i])
                * h;
        }
        Ok(Attempt::Done(error_norm(
            &self.errv,
            &self.y,
            &self.y1,
            self.opts.atol,
            self.opts.rtol,
        )))
    }

    /// Accepts the attempted step of size `h`: dense coefficients, FSAL,
    /// new state.
    fn commit(&mut self, h: f64, last: bool) {
        for i in 0..self.n {
            let ydiff = self.y1[i] - self.y[i];
            let bspl = h * self.k1[i] - ydiff;
            self.rcont[0][i] = self.y[i];
            self.rcont[1][i] = ydiff;
            self.rcont[2][i] = bspl;
            self.rcont[3][i] = -h * self.k7[i] + ydiff - bspl;
        }
        std::mem::swap(&mut self.k1, &mut self.k7);
        std::mem::swap(&mut self.y, &mut self.y1);
        self.t_prev = self.t;
        self.t = if last { self.t_end } else { self.t + h };
        self.h_last = h;
        self.stats.steps += 1;
    }
}

/// Evaluates a stage; a non-finite derivative is reported as `Some`
/// instead of an error so that the step can be retried.
fn stage_eval<S: OdeSystem + ?Sized>(
    sys: &mut S,
    t: f64,
    y: &[f64],
    k: &mut [f64],
    stats: &mut Stats,
) -> Result<Option<(f64, usize, Quantity)>, IntegrationError> {
    stats.rhs_evals += 1;
    sys.rhs(t, y, k)
        .map_err(|source| IntegrationError::Rhs { t, source })?;
    Ok(first_non_finite(k).map(|i| (t, i, Quantity::Derivative)))
}

impl Integrator for DormandPrince54 {
    fn dim(&self) -> usize {
        self.n
    }

    fn start<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        t0: f64,
        y0: &[f64],
        t_end: f64,
    ) -> Result<(), IntegrationError> {
        check_dims(self.n, sys, y0)?;
        check_times(t0, t_end)?;
        check_tolerances(self.opts.rtol, self.opts.atol)?;
        check_state(t0, y0)?;
        self.y.copy_from_slice(y0);
        self.t = t0;
        self.t_prev = t0;
        self.t_end = t_end;
        self.ctl.start(t0, t_end, self.opts.max_step);
        self.facold = 1e-4;
        self.h_last = 0.0;
        for r in self.rcont.iter_mut() {
            r.fill(0.0);
        }
        self.rcont[0].copy_from_slice(y0);
        if t_end == t0 {
            self.h = 0.0;
            return Ok(());
        }
        super::system::eval_rhs(sys, t0, y0, &mut self.k1, &mut self.stats)?;
        self.h = match self.opts.initial_step {
            Some(h0) if h0 != 0.0 => h0.abs().min(self.ctl.hmax).copysign(self.ctl.posneg),
            _ => hinit(
                sys,
                t0,
                &self.y,
                &self.k1,
                self.ctl.posneg,
                5.0,
                self.ctl.hmax,
                self.opts.atol,
                self.opts.rtol,
                &mut self.k2,
                &mut self.k3,
                &mut self.stats,
            )?,
        };
        Ok(())
    }

    fn step<S: OdeSystem + ?Sized>(&mut self, sys: &mut S) -> Result<(), IntegrationError> {
        if self.t == self.t_end {
            return Ok(());
        }
        let expo1 = 0.2 - self.opts.beta * 0.75;
        let facc1 = 1.0 / self.opts.facmin;
        let facc2 = 1.0 / self.opts.facmax;
        let safe = self.opts.safety;
        loop {
            let last = self.ctl.begin_attempt(self.t, &mut self.h, self.t_end, self.opts.max_steps)?;
            let h = self.h;
            let err = match self.attempt(sys, h)? {
                Attempt::Done(err) if err.is_finite() => err,
                Attempt::Done(_) => {
                    // Overflowing but finite stages: treat like a non-finite stage.
                    self.ctl.nonfinite(&mut self.h, &mut self.stats, self.t + h, 0, Quantity::State)?;
                    continue;
                }
                Attempt::NonFinite(t, i, q) => {
                    self.ctl.nonfinite(&mut self.h, &mut self.stats, t, i, q)?;
                    continue;
                }
            };
            let fac11 = err.powf(expo1);
            let fac = fac11 / self.facold.powf(self.opts.beta);
            let fac = facc2.max(facc1.min(fac / safe));
            let mut hnew = h / fac;
            if err <= 1.0 {
                self.facold = err.max(1.0e-4);
                self.ctl.clear_nonfinite();
                self.commit(h, last);
                if last {
                    self.h = hnew;
                    return Ok(());
                }
                self.h = self.ctl.next_step(h, hnew);
                return Ok(());
            }
            hnew = h / facc1.min(fac11 / safe);
            self.ctl.reject = true;
            self.stats.rejected += 1;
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
        if self.h_last == 0.0 {
            for (o, y) in out.iter_mut().zip(&self.y) {
                *o = *y;
            }
            return;
        }
        let theta = (t - self.t_prev) / self.h_last;
        let theta1 = 1.0 - theta;
        let r = &self.rcont;
        for (i, o) in out.iter_mut().enumerate().take(self.n) {
            *o = r[0][i]
                + theta * (r[1][i] + theta1 * (r[2][i] + theta * (r[3][i] + theta1 * r[4][i])));
        }
    }

    fn stats(&self) -> Stats {
        self.stats
    }

    fn replace_state<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, y: &[f64]) -> Result<(), IntegrationError> {
        // The interpolant gains the correction linearly over the step, so it
        // still starts where the step started and now ends at `y`.
        for i in 0..self.n {
            self.rcont[1][i] += y[i] - self.y[i];
        }
        self.y.copy_from_slice(y);
        super::system::eval_rhs(sys, self.t, y, &mut self.k1, &mut self.stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::events::NoObserver;
    use crate::integrate::system::RhsError;
    use crate::integrate::test_problems::*;

    /// Fixed-step integration with the raw method (no control).
    fn fixed<S: OdeSystem>(sys: &mut S, y0: &[f64], t1: f64, nsteps: usize) -> Vec<f64> {
        let mut dp = DormandPrince54::new(y0.len(), DormandPrinceOptions::default());
        dp.start(sys, 0.0, y0, t1).unwrap();
        let h = t1 / nsteps as f64;
        for k in 0..nsteps {
            let Attempt::Done(_) = dp.attempt(sys, h).unwrap() else {
                panic!()
            };
            dp.commit(h, k + 1 == nsteps);
        }
        dp.y.clone()
    }

    #[test]
    fn observed_order_is_five() {
        // (Riccati: the leading error terms cancel near 20-40 steps, so the
        // asymptotic regime starts later.)
        for p in problems() {
            let mut sys = p.sys();
            let n = match p.kind {
                Kind::Riccati => 80,
                _ => 10,
            };
            let e1 = max_err(&fixed(&mut sys, &p.y0, p.t1, n), &p.exact(p.t1));
            let e2 = max_err(&fixed(&mut sys, &p.y0, p.t1, 2 * n), &p.exact(p.t1));
            let order = (e1 / e2).log2();
            assert!(
                (order - 5.0).abs() < 0.35,
                "{}: order {order} ({e1:e}, {e2:e})",
                p.name
            );
        }
    }

    /// The stage times (the c_i) count only where f depends on t, which no
    /// problem above does: y' = cos(t)·y, y = exp(sin t).
    #[test]
    fn observed_order_is_five_where_f_depends_on_time() {
        struct Modulated;
        impl OdeSystem for Modulated {
            fn dim(&self) -> usize {
                1
            }
            fn rhs(&mut self, t: f64, y: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
                d[0] = t.cos() * y[0];
                Ok(())
            }
        }
        let exact = 3f64.sin().exp();
        let e1 = (fixed(&mut Modulated, &[1.0], 3.0, 20)[0] - exact).abs();
        let e2 = (fixed(&mut Modulated, &[1.0], 3.0, 40)[0] - exact).abs();
        let order = (e1 / e2).log2();
        assert!((order - 5.0).abs() < 0.35, "order {order} ({e1:e}, {e2:e})");
    }

    /// DOPRI5's convention: an initial step of 0 asks for the heuristic;
    /// another is used as given, in the direction of integration.
    #[test]
    fn zero_initial_step_means_the_heuristic() {
        let first_step = |initial_step| {
            let mut dp = DormandPrince54::new(2, DormandPrinceOptions { initial_step, ..Default::default() });
            dp.start(&mut VanDerPol { mu: 1.0 }, 0.0, &[2.0, 0.0], 1.0).unwrap();
            dp.h
        };
        let heuristic = first_step(None);
        assert!(heuristic > 0.0);
        assert_eq!(first_step(Some(0.0)), heuristic);
        assert_eq!(first_step(Some(-0.01)), 0.01);
    }

    /// After a projection (`replace_state`) the step's interpolant still
    /// starts where the step started and ends at the new state, moved
    /// linearly in between; the next step is the one a fresh start at the
    /// new state would take.
    #[test]
    fn replaced_state_moves_the_interpolant_end_and_the_next_step() {
        let opts = DormandPrinceOptions::default();
        let mut dp = DormandPrince54::new(2, opts);
        dp.start(&mut Oscillator, 0.0, &[1.0, 0.0], 1.0).unwrap();
        dp.step(&mut Oscillator).unwrap();
        let (t0, t1) = (dp.t_prev, dp.t);
        let thetas = [0.0, 0.3, 1.0];
        let mut before = [[0.0; 2]; 3];
        for (out, th) in before.iter_mut().zip(thetas) {
            dp.dense_output(t0 + th * (t1 - t0), out);
        }
        let delta = [1e-3, -2e-3];
        let moved = [dp.y[0] + delta[0], dp.y[1] + delta[1]];
        dp.replace_state(&mut Oscillator, &moved).unwrap();
        for (old, th) in before.iter().zip(thetas) {
            let mut out = [0.0; 2];
            dp.dense_output(t0 + th * (t1 - t0), &mut out);
            for i in 0..2 {
                assert!((out[i] - (old[i] + th * delta[i])).abs() < 1e-15, "θ = {th}: {out:?} from {old:?}");
            }
        }
        let mut fresh = DormandPrince54::new(2, opts);
        fresh.start(&mut Oscillator, t1, &moved, 1.0).unwrap();
        let h = dp.h;
        let (Attempt::Done(a), Attempt::Done(b)) = (dp.attempt(&mut Oscillator, h).unwrap(), fresh.attempt(&mut Oscillator, h).unwrap()) else {
            panic!()
        };
        assert_eq!((a, &dp.y1), (b, &fresh.y1));
    }

    #[test]
    fn error_estimate_has_order_five() {
        // local error estimate ~ h^5 (embedded 4th order solution).
        for p in problems() {
            let mut sys = p.sys();
            let mut est = |h: f64| {
                let mut dp = DormandPrince54::new(
                    p.y0.len(),
                    DormandPrinceOptions {
                        rtol: 0.0,
                        atol: 1.0,
                        ..Default::default()
                    },
                );
                dp.start(&mut sys, 0.0, &p.y0, p.t1).unwrap();
                let Attempt::Done(e) = dp.attempt(&mut sys, h).unwrap() else {
                    panic!()
                };
                e
            };
            let r = (est(0.04) / est(0.02)).log2();
            assert!((r - 5.0).abs() < 0.35, "{}: estimate order {r}", p.name);
        }
    }

    #[test]
    fn dense_output_order() {
        // Interpolation error at interior points of fixed steps ~ h^5.
        for p in problems() {
            let mut sys = p.sys();
            let mut err_for = |nsteps: usize| {
                let mut dp = DormandPrince54::new(p.y0.len(), DormandPrinceOptions::default());
                dp.start(&mut sys, 0.0, &p.y0, p.t1).unwrap();
                let h = p.t1 / nsteps as f64;
                let mut worst: f64 = 0.0;
                let mut out = vec![0.0; p.y0.len()];
                for k in 0..nsteps {
                    let Attempt::Done(_) = dp.attempt(&mut sys, h).unwrap() else {
                        panic!()
                    };
                    dp.commit(h, k + 1 == nsteps);
                    for th in [0.25, 0.5, 0.7] {
                        let t = dp.t_prev + th * h;
                        dp.dense_output(t, &mut out);
                        worst = worst.max(max_err(&out, &p.exact(t)));
                    }
                }
                worst
            };
            let r = (err_for(20) / err_for(40)).log2();
            assert!(r > 4.6, "{}: dense order {r}", p.name);
        }
    }

    #[test]
    fn adaptive_tolerance_proportionality() {
        let make = |n, tol| DormandPrince54::new(n, DormandPrinceOptions { rtol: tol, atol: tol, ..Default::default() });
        assert_error_falls_with_tolerance(make, &[1e-5, 1e-7, 1e-9, 1e-11], 100.0);
    }

    #[test]
    fn initial_step_heuristic_matches_hand_computation() {
        // y' = -y, y0 = 1, rtol = atol = 1e-6: sk = 1e-6 + 1e-6 = 2e-6
        // dnf = dny = (1/sk)^2 -> h = 0.01; Euler: y1 = 0.99, f1 = -0.99
        // der2 = |(-0.99+1)/sk| / 0.01 = 0.01/2e-6/0.01 = 5e5; der12 = 5e5
        // h1 = (0.01/5e5)^(1/5) = (2e-8)^(0.2); h = min(1, h1, hmax=10)
        let mut sys = Decay;
        let mut dp = DormandPrince54::new(
            1,
            DormandPrinceOptions {
                rtol: 1e-6,
                atol: 1e-6,
                ..Default::default()
            },
        );
        dp.start(&mut sys, 0.0, &[1.0], 10.0).unwrap();
        let expect = (2e-8f64).powf(0.2);
        assert!(
            (dp.step_size() - expect).abs() < 1e-12 * expect,
            "{}",
            dp.step_size()
        );
        assert_eq!(dp.stats().rhs_evals, 2);
    }

    #[test]
    fn underflow_past_singularity() {
        assert_underflows_at_the_pole(&mut DormandPrince54::new(1, DormandPrinceOptions::default()));
    }

    #[test]
    fn nan_derivative_is_reported_with_component() {
        let mut dp = DormandPrince54::new(3, DormandPrinceOptions::default());
        assert_reports_nan_derivative(&mut dp, 0.5);
        // NaN at the very start.
        assert_eq!(assert_reports_nan_derivative(&mut dp, -1.0), 0.0);
    }

    #[test]
    fn too_many_steps_and_rhs_errors() {
        let mut dp = DormandPrince54::new(
            2,
            DormandPrinceOptions {
                max_steps: 10,
                rtol: 1e-12,
                atol: 1e-12,
                ..Default::default()
            },
        );
        let mut y = [1.0, 0.0];
        let r = dp.solve(
            &mut Oscillator,
            0.0,
            &mut y,
            100.0,
            &mut [],
            &mut NoObserver,
        );
        assert!(
            matches!(r, Err(IntegrationError::TooManySteps { max_steps: 10, .. })),
            "{r:?}"
        );

        struct Failing;
        impl OdeSystem for Failing {
            fn dim(&self) -> usize {
                1
            }
            fn rhs(&mut self, t: f64, _y: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
                if t > 0.3 {
                    return Err(RhsError::new("singular mass matrix"));
                }
                d[0] = 1.0;
                Ok(())
            }
        }
        let mut dp = DormandPrince54::new(1, DormandPrinceOptions::default());
        let mut y = [0.0];
        let r = dp.solve(&mut Failing, 0.0, &mut y, 1.0, &mut [], &mut NoObserver);
        match r {
            Err(IntegrationError::Rhs { t, source }) => {
                assert!(t > 0.3);
                assert_eq!(source.message, "singular mass matrix");
            }
            other => panic!("{other:?}"),
        }
        assert!(y[0] <= 0.3 + 1e-12);
    }

    /// The counts and accepted points of a run of [`dopcor`].
    struct Reference {
        points: Vec<(f64, Vec<f64>)>,
        rhs_evals: u64,
        rejected: u64,
    }

    /// A literal transcription of the core loop of Hairer's DOPRI5 (its
    /// subroutine DOPCOR with `ITOL = 0`, a given initial step, no stiffness
    /// detection), goto structure and all, as the reference for the
    /// step-for-step test. One deviation, the type's: the last step ends on
    /// `XEND` itself rather than on `X + (XEND − X)`.
    #[allow(clippy::too_many_arguments)]
    fn dopcor(
        f: &mut dyn FnMut(f64, &[f64], &mut [f64]),
        mut x: f64,
        y0: &[f64],
        xend: f64,
        mut h: f64,
        hmax: f64,
        rtol: f64,
        atol: f64,
        o: &DormandPrinceOptions,
    ) -> Reference {
        let n = y0.len();
        let mut y = y0.to_vec();
        let v = || vec![0.0; n];
        let (mut k1, mut k2, mut k3, mut k4, mut k5, mut k6, mut y1, mut ysti) = (v(), v(), v(), v(), v(), v(), v(), v());
        let mut facold: f64 = 1e-4;
        let expo1 = 0.2 - o.beta * 0.75;
        let facc1 = 1.0 / o.facmin;
        let facc2 = 1.0 / o.facmax;
        let posneg = if xend >= x { 1.0 } else { -1.0 };
        let hmax = hmax.abs();
        let mut last = false;
        f(x, &y, &mut k1);
        let mut r = Reference { points: vec![], rhs_evals: 1, rejected: 0 };
        let mut reject = false;
        // 1: basic integration step.
        loop {
            assert!(0.1 * h.abs() > x.abs() * f64::EPSILON, "step size underflow");
            if (x + 1.01 * h - xend) * posneg > 0.0 {
                h = xend - x;
                last = true;
            }
            for i in 0..n {
                y1[i] = y[i] + h * A21 * k1[i];
            }
            f(x + C2 * h, &y1, &mut k2);
            for i in 0..n {
                y1[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i]);
            }
            f(x + C3 * h, &y1, &mut k3);
            for i in 0..n {
                y1[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
            }
            f(x + C4 * h, &y1, &mut k4);
            for i in 0..n {
                y1[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
            }
            f(x + C5 * h, &y1, &mut k5);
            for i in 0..n {
                ysti[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
            }
            let xph = x + h;
            f(xph, &ysti, &mut k6);
            for i in 0..n {
                y1[i] = y[i] + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
            }
            f(xph, &y1, &mut k2);
            for i in 0..n {
                k4[i] = (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k2[i]) * h;
            }
            r.rhs_evals += 6;
            let mut err: f64 = 0.0;
            for i in 0..n {
                let sk = atol + rtol * y[i].abs().max(y1[i].abs());
                err += (k4[i] / sk) * (k4[i] / sk);
            }
            err = (err / n as f64).sqrt();
            let fac11 = err.powf(expo1);
            let fac = fac11 / facold.powf(o.beta);
            let fac = facc2.max(facc1.min(fac / o.safety));
            let mut hnew = h / fac;
            if err <= 1.0 {
                facold = err.max(1.0e-4);
                k1.copy_from_slice(&k2);
                y.copy_from_slice(&y1);
                x = if last { xend } else { xph };
                r.points.push((x, y.clone()));
                if last {
                    return r;
                }
                if hnew.abs() > hmax {
                    hnew = posneg * hmax;
                }
                if reject {
                    hnew = posneg * hnew.abs().min(h.abs());
                }
                reject = false;
            } else {
                hnew = h / facc1.min(fac11 / o.safety);
                reject = true;
                r.rejected += 1;
                last = false;
            }
            h = hnew;
        }
    }

    /// Step for step, bit for bit, the Fortran's sequence: every accepted
    /// point and the counts, for the default controller and for others
    /// (classical, tighter bounds, another safety factor), forwards and
    /// backwards, with the maximum step binding or not.
    #[test]
    fn steps_match_the_fortran_transcription_bit_for_bit() {
        let defaults = DormandPrinceOptions::default();
        let cases = [
            ("default", defaults, 0.0, 6.0, 1e-3, None),
            ("backwards", defaults, 6.0, 0.0, 1e-3, None),
            ("classical", DormandPrinceOptions { beta: 0.0, ..defaults }, 0.0, 6.0, 1e-3, None),
            ("bounds", DormandPrinceOptions { facmin: 0.5, facmax: 3.0, safety: 0.8, ..defaults }, 0.0, 6.0, 0.3, None),
            ("max step", defaults, 0.0, 6.0, 1e-3, Some(0.2)),
        ];
        for (name, base, t0, t1, h0, max_step) in cases {
            let (mut rejections, mut bound) = (0, false);
            for tol in [1e-4, 1e-8] {
                let opts = DormandPrinceOptions { rtol: tol, atol: 0.1 * tol, initial_step: Some(h0), max_step, ..base };
                let mut sys = VanDerPol { mu: 6.0 };
                let y0 = [2.0, 0.0];
                let hmax = max_step.unwrap_or(t1 - t0);
                let reference = dopcor(
                    &mut |t, y, d| sys.rhs(t, y, d).unwrap(),
                    t0,
                    &y0,
                    t1,
                    h0.copysign(t1 - t0),
                    hmax,
                    opts.rtol,
                    opts.atol,
                    &opts,
                );
                let mut dp = DormandPrince54::new(2, opts);
                let mut y = y0;
                let mut seen = vec![];
                let mut obs = |t: f64, y: &[f64]| seen.push((t, y.to_vec()));
                dp.solve(&mut VanDerPol { mu: 6.0 }, t0, &mut y, t1, &mut [], &mut obs).unwrap();
                // The observer sees the start too.
                assert_eq!(seen[0].0, t0);
                let ours = &seen[1..];
                assert_eq!(ours.len(), reference.points.len(), "{name}, tol {tol}: accepted steps");
                for (k, ((ta, ya), (tb, yb))) in ours.iter().zip(&reference.points).enumerate() {
                    assert_eq!(ta.to_bits(), tb.to_bits(), "{name}, tol {tol}: time of step {k}");
                    assert_eq!(ya, yb, "{name}, tol {tol}: state after step {k}");
                }
                let s = dp.stats();
                assert_eq!((s.rhs_evals, s.rejected), (reference.rhs_evals, reference.rejected), "{name}, tol {tol}");
                rejections += reference.rejected;
                if let Some(m) = max_step {
                    bound |= ours.windows(2).any(|w| ((w[1].0 - w[0].0).abs() - m).abs() < 1e-12);
                }
            }
            assert!(rejections > 0, "{name}: the case should exercise rejections");
            assert!(bound || max_step.is_none(), "{name}: the maximum step should bind");
        }
    }

    #[test]
    fn deterministic_and_lands_on_t_end() {
        let run = || {
            let mut dp = DormandPrince54::new(2, DormandPrinceOptions::default());
            let mut y = [2.0, 0.0];
            let mut ts = Vec::new();
            let mut obs = |t: f64, _y: &[f64]| ts.push(t);
            dp.solve(
                &mut VanDerPol { mu: 5.0 },
                0.0,
                &mut y,
                7.3,
                &mut [],
                &mut obs,
            )
            .unwrap();
            (ts, y, dp.stats())
        };
        let (a, ya, sa) = run();
        let (b, yb, sb) = run();
        assert_eq!(a, b);
        assert_eq!(ya, yb);
        assert_eq!(sa, sb);
        assert_eq!(*a.last().unwrap(), 7.3);
        assert!(a.windows(2).all(|w| w[1] > w[0]));
        assert_eq!(sa.rhs_evals, 2 + 6 * (sa.steps + sa.rejected));
    }
}
