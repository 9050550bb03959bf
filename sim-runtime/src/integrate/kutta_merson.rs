//! A bit-for-bit reproduction of the Kutta–Merson integrator `KUTTA` that
//! Autolev wrote into its generated Fortran programs, the scheme the thesis
//! used for all its golf-swing simulations (listed in its Appendix E).
//!
//! Reproducing the thesis's results requires the same step sequence, not
//! just "a Merson method": the step size is persistent across calls, the
//! error test is per component with a quirky weighting, steps are halved
//! and doubled (never otherwise changed), and the derivative at a step start
//! is by default reused from the last stage of the previous step. All of
//! this, including the original's quirks, is kept and documented on
//! [`KuttaMerson`]. The type also implements [`Integrator`] so that the
//! common event driver can run it, with a cubic Hermite dense output.

use super::hermite::hermite;
use super::integrator::Integrator;
use super::system::{IntegrationError, OdeSystem, Stats, check_dims, check_state, check_times, eval_rhs};

/// The `COM` argument of KUTTA for an integration call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KuttaMode {
    /// `COM = 1`: "no recalculation at boundaries". The derivative at the
    /// start of a step is taken from the last stage evaluation of the
    /// previous step, `F0 = F1 = f(t, Y1)`, where `Y1` is the 4th-stage
    /// (third-order) solution rather than the accepted `Y2`. Only the first
    /// step of each call evaluates `f` at the accepted state. This is what
    /// Autolev's main program uses.
    ReuseBoundaryDerivative,
    /// `COM = 2`: the derivative at the start of every step attempt is
    /// recomputed at the accepted state (one more evaluation per attempt).
    RecomputeEachStep,
}

/// The Autolev `KUTTA` subroutine (Kutta–Merson, 5 stages, order 4).
///
/// # Method
///
/// One step of size `H` from `(T, Y)` with `TT = T + H` (all quantities as
/// in the Fortran, `F0 = f(T, Y)` or reused, see [`KuttaMode`]):
///
/// ```text
/// Y1 = Y + H/3 · F0                    F1 = f(TT − 2H/3, Y1)
/// Y1 = Y + H/6 · (F0 + F1)             F1 = f(TT − 2H/3, Y1)
/// Y1 = Y + H/8 · (F0 + 3 F1)           F2 = f(TT − H/2, Y1)
/// Y1 = Y + H/2 · (F0 − 3 F1 + 4 F2)    F1 = f(TT, Y1)
/// Y2 = Y + H/6 · (F0 + 4 F2 + F1)
/// ```
///
/// `Y1` (the 4th-stage value, third order in general) and `Y2` (the
/// 5th-stage value, fourth order) are compared per component (for a linear
/// problem `y' = λy`, `Y1 = Σ_{k≤4} z^k/k!` and `Y2 = Y1 + z⁵/144` with
/// `z = λH`, so `0.2 |Y1 − Y2| = |z|⁵/720` is exactly the leading local
/// error of `Y2`): with `ERROR = 0.2 |Y1_i − Y2_i|` and
/// `TEST = RELERR |Y1_i|`, the step fails as soon as one component has
/// `ERROR >= TEST` *and* `ERROR >= ABSERR`. The accepted solution is `Y2`.
///
/// # Step-size logic (exactly the original's)
///
/// * `HC` (the current step) and `NUMCUTS` (starting at 20) are `SAVE`d
///   variables: they persist across calls — and across restarts of
///   [`Integrator::start`], so across events and across separate
///   [`Integrator::solve`] runs — for the lifetime of the integrator.
///   `HC = 0` initially, so the first call starts with `HC = INTEGSTP`.
/// * On failure the step is halved (`HC = H/2`, `NUMCUTS −= 1`) and retried
///   from the same state; when `NUMCUTS` becomes negative the call fails
///   with [`IntegrationError::TooManyHalvings`]: the 21st net halving
///   (halvings minus doublings, counted over the *lifetime* of the
///   integrator, not per call) is fatal.
/// * After an accepted step the step is doubled (`NUMCUTS += 1`) when every
///   component had `64·ERROR <= TEST` or `64·ERROR <= ABSERR`, provided
///   `|2H| <= |INTEGSTP|` and `|TT + 2H| <= |TFINAL|` (a comparison of
///   absolute times, as in the original). A consequence: over positive
///   times, once halved, `HC` never climbs back to `INTEGSTP`, since a
///   doubled step of `INTEGSTP` taken from inside a print interval cannot
///   end by its `TFINAL`; after the first halving the longest step is
///   `INTEGSTP/2`. Over negative times (forwards; positive times
///   backwards) the test turns round: a step doubles only where the
///   doubled step would end past `TFINAL`. `HC` may then return to
///   `INTEGSTP`, but a sliver step cannot double within its call and the
///   integration crawls: with a print interval that is not a power of two,
///   `HC` can be `TFINAL − T` short of `INTEGSTP` in its last bits
///   (0.09999999999997655 for 0.1), the call ends with a 2e-14 step, and
///   that step becomes `HC`. The step limit ([`KuttaMerson::with_max_steps`])
///   reports it as [`IntegrationError::TooManySteps`]. The thesis's swings,
///   over positive times, are not affected.
/// * Each call advances exactly one print interval `INTEGSTP`
///   (`TFINAL = T + INTEGSTP`). When the next step would end within
///   `0.1 H` of `TFINAL` (or past it), it is stretched or shortened to end on
///   `TFINAL`; that adjusted `H` is not stored in `HC`.
/// * Round-off check: if `TT + H == TT` the call fails with
///   [`IntegrationError::StepSizeUnderflow`].
/// * At the end of a successful call, `f(TFINAL, Y)` is evaluated once more
///   (Autolev's `CALL EQNS(TFINAL, Y, F0, 2)`); on the failure exits
///   `f(T, Y)` is evaluated (`CALL EQNS(T, Y, F0, 0)`). These calls are kept
///   so that the sequence of right-hand-side calls is the original's.
///
/// The right-hand-side arguments (times `TT − 2.0·H3`, `TT − H2`, `TT`, stage
/// states) are computed with the same floating-point operations in the same
/// order as the Fortran, so a run reproduces the original's step sequence
/// and its sequence of right-hand-side calls bit for bit (given an IEEE
/// double-precision Fortran build without fused multiply–add contraction).
///
/// # Calls and print intervals
///
/// The type is driven through [`Integrator`] (usually
/// [`Integrator::solve`]). Each [`Integrator::step`] returns after one
/// accepted internal step, and a new KUTTA call (print interval) starts
/// automatically when the previous one has finished. Against Autolev's main
/// program, which calls KUTTA once per print interval, the differences are
/// confined to the call structure:
///
/// * the print intervals start at `t0` (and, after an event restart, at the
///   event time) and have length `|INTEGSTP|` in the direction of `t_end`;
/// * the last interval ends exactly on `t_end`: when at most
///   `|INTEGSTP|·(1 + 1e-10)` remains, the call's `TFINAL` is `t_end`;
/// * at the start of that last call, if `|HC| >= |interval|·(1 − 1e-10)`
///   the first step is exactly the interval (where the original would step
///   past `TFINAL`). Every other call starts, as the original's, with
///   `H = HC` and `TT = T + HC`.
///
/// [`Integrator::start`] abandons any unfinished call; the next step
/// starts a new call at the restart state, which re-evaluates `F0` there
/// (the original's `ENTRY` logic), so an FSAL-like stale derivative is never
/// used across a restart. `HC` and `NUMCUTS` are kept (see above).
///
/// # Dense output
///
/// Cubic Hermite interpolation on each accepted step between `(T, Y, F0)`
/// and `(TT, Y2, F1)`, where `F0` is the start derivative the step actually
/// used and `F1 = f(TT, Y1)` is its last stage. With
/// [`KuttaMode::ReuseBoundaryDerivative`] the next step's `F0` is this same
/// `F1`, so the interpolant is C¹ across steps and costs no evaluations;
/// because `F1` is evaluated at `Y1` rather than `Y2` the end slope differs
/// from `f(TT, Y2)` by `O(L·|Y1 − Y2|)`, i.e. within the error tolerance.
/// The interpolant matches `Y` and `Y2` exactly at the step ends.
///
/// Non-finite derivatives are not tolerated (the original has no such
/// check; a NaN would pass its error test): any non-finite right-hand side
/// value is returned as [`IntegrationError::NonFinite`] at once.
#[derive(Debug, Clone)]
pub struct KuttaMerson {
    n: usize,
    integstp: f64,
    abserr: f64,
    relerr: f64,
    mode: KuttaMode,
    max_steps: usize,
    // SAVEd variables of the Fortran.
    hc: f64,
    numcuts: i32,
    // State of the current call.
    tt: f64,
    h: f64,
    tfinal: f64,
    entry: bool,
    in_call: bool,
    attempts: usize,
    // Integrator-level state.
    t: f64,
    t_end: f64,
    y: Vec<f64>,
    // Dense output of the last accepted step.
    dense_t0: f64,
    y_prev: Vec<f64>,
    f_prev: Vec<f64>,
    f_end: Vec<f64>,
    // Workspace (the Fortran's F0, F1, F2, Y1, Y2).
    f0: Vec<f64>,
    f1: Vec<f64>,
    f2: Vec<f64>,
    y1: Vec<f64>,
    y2: Vec<f64>,
    stats: Stats,
}

/// Slack for deciding that the remaining time is one (last) print interval.
const LAST_INTERVAL_SLACK: f64 = 1e-10;

impl KuttaMerson {
    /// Creates the integrator for `n` states with print interval (maximum
    /// step) `integstp` and the absolute/relative error bounds `abserr`,
    /// `relerr` of the original. Mode [`KuttaMode::ReuseBoundaryDerivative`]
    /// (`COM = 1`), `HC = 0`, `NUMCUTS = 20`, at most 1 000 000 step attempts
    /// per [`Integrator::start`].
    pub fn new(n: usize, integstp: f64, abserr: f64, relerr: f64) -> Self {
        let v = || vec![0.0; n];
        Self {
            n,
            integstp,
            abserr,
            relerr,
            mode: KuttaMode::ReuseBoundaryDerivative,
            max_steps: 1_000_000,
            hc: 0.0,
            numcuts: 20,
            tt: 0.0,
            h: 0.0,
            tfinal: 0.0,
            entry: true,
            in_call: false,
            attempts: 0,
            t: 0.0,
            t_end: 0.0,
            y: v(),
            dense_t0: 0.0,
            y_prev: v(),
            f_prev: v(),
            f_end: v(),
            f0: v(),
            f1: v(),
            f2: v(),
            y1: v(),
            y2: v(),
            stats: Stats::default(),
        }
    }

    /// Sets the `COM` mode used by integration calls.
    pub fn with_mode(mut self, mode: KuttaMode) -> Self {
        self.mode = mode;
        self
    }

    /// Sets the maximum number of step attempts (accepted and rejected) per
    /// [`Integrator::start`]; one more fails with
    /// [`IntegrationError::TooManySteps`]. Not in the original, whose only
    /// limit is `NUMCUTS`.
    pub fn with_max_steps(mut self, max_steps: usize) -> Self {
        self.max_steps = max_steps;
        self
    }

    /// The persistent step size `HC`.
    pub fn hc(&self) -> f64 {
        self.hc
    }

    /// The persistent halving budget `NUMCUTS`.
    pub fn numcuts(&self) -> i32 {
        self.numcuts
    }

    /// Starts a KUTTA call at `t` with the print interval `integstp` (signed
    /// in the direction of integration) ending at `tfinal`: the entry code
    /// of the subroutine. `tfinal` is `t + integstp` except on the last,
    /// shortened interval.
    fn begin_call(&mut self, t: f64, integstp: f64, tfinal: f64) {
        if self.hc * integstp < 0.0 {
            self.hc = -self.hc;
        }
        if self.hc == 0.0 {
            self.hc = integstp;
        }
        self.h = self.hc;
        self.tt = t + self.h;
        self.tfinal = tfinal;
        self.entry = true;
        // The last interval, cut to end on t_end: a step that would pass its
        // end is cut too. (Not on a full interval: there `t + HC` is TFINAL
        // itself when HC = INTEGSTP, while `tfinal − t` may differ from
        // INTEGSTP in its last bit, and the original steps by HC.)
        let interval = tfinal - t;
        if tfinal != t + integstp && self.hc.abs() >= interval.abs() * (1.0 - LAST_INTERVAL_SLACK) {
            self.h = interval;
            self.tt = tfinal;
        }
        self.t = t;
        self.in_call = true;
    }

    /// Runs the body of KUTTA from label 100 until one step is accepted
    /// (with the post-acceptance logic) or the call fails. Returns whether
    /// the call has finished (`TT == TFINAL`).
    fn kutta_step<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        y: &mut [f64],
    ) -> Result<bool, IntegrationError> {
        let r = self.kutta_step_inner(sys, y);
        if r.is_err() {
            self.in_call = false;
        }
        r
    }

    fn kutta_step_inner<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        y: &mut [f64],
    ) -> Result<bool, IntegrationError> {
        let n = self.n;
        loop {
            // 100: round-off check.
            if self.tt + self.h == self.tt {
                let t = self.tt;
                // CALL EQNS(T, Y, F0, 0); its outcome does not change the error.
                let _ = eval_rhs(sys, t, y, &mut self.f0, &mut self.stats);
                return Err(IntegrationError::StepSizeUnderflow { t, h: self.h });
            }
            if self.attempts >= self.max_steps {
                return Err(IntegrationError::TooManySteps {
                    t: self.t,
                    max_steps: self.max_steps,
                });
            }
            self.attempts += 1;
            let h = self.h;
            let tt = self.tt;
            let h2 = h * 0.5;
            let h3 = h / 3.0;
            let h6 = h / 6.0;
            let h8 = h * 0.125;
            if self.mode == KuttaMode::RecomputeEachStep || self.entry {
                eval_rhs(sys, tt - h, y, &mut self.f0, &mut self.stats)?;
            }
            self.entry = false;
            let (f0, f1, f2, y1, y2) = (
                &mut self.f0,
                &mut self.f1,
                &mut self.f2,
                &mut self.y1,
                &mut self.y2,
            );
            for i in 0..n {
                y1[i] = y[i] + h3 * f0[i];
            }
            eval_rhs(sys, tt - 2.0 * h3, y1, f1, &mut self.stats)?;
            for i in 0..n {
                y1[i] = y[i] + h6 * (f0[i] + f1[i]);
            }
            eval_rhs(sys, tt - 2.0 * h3, y1, f1, &mut self.stats)?;
            for i in 0..n {
                y1[i] = y[i] + h8 * (f0[i] + 3.0 * f1[i]);
            }
            eval_rhs(sys, tt - h2, y1, f2, &mut self.stats)?;
            for i in 0..n {
                y1[i] = y[i] + h2 * (f0[i] - 3.0 * f1[i] + 4.0 * f2[i]);
            }
            eval_rhs(sys, tt, y1, f1, &mut self.stats)?;
            for i in 0..n {
                y2[i] = y[i] + h6 * (f0[i] + 4.0 * f2[i] + f1[i]);
            }

            let mut stepdbl = true;
            let mut failed = false;
            for i in 0..n {
                let error = (y1[i] - y2[i]).abs() * 0.2;
                let test = y1[i].abs() * self.relerr;
                if error >= test && error >= self.abserr {
                    failed = true;
                    break;
                }
                if stepdbl && 64.0 * error > test && 64.0 * error > self.abserr {
                    stepdbl = false;
                }
            }
            if failed {
                self.hc = h2;
                self.h = self.hc;
                self.tt -= h2;
                self.numcuts -= 1;
                self.stats.rejected += 1;
                if self.numcuts >= 0 {
                    continue;
                }
                let t = self.tt - self.h;
                let _ = eval_rhs(sys, t, y, &mut self.f0, &mut self.stats);
                return Err(IntegrationError::TooManyHalvings { t, h: self.h });
            }

            // Accepted: record the dense-output data, then Y = Y2.
            check_state(tt, &self.y2)?;
            self.y_prev.copy_from_slice(y);
            self.f_prev.copy_from_slice(&self.f0);
            self.f_end.copy_from_slice(&self.f1);
            self.dense_t0 = self.t;
            y.copy_from_slice(&self.y2);
            self.t = tt;
            self.stats.steps += 1;

            if stepdbl
                && (h + h).abs() <= self.integstp.abs()
                && (tt + h + h).abs() <= self.tfinal.abs()
            {
                self.hc = h + h;
                self.h = self.hc;
                self.numcuts += 1;
            }
            if tt == self.tfinal {
                // CALL EQNS(TFINAL, Y, F0, 2)
                eval_rhs(sys, self.tfinal, y, &mut self.f0, &mut self.stats)?;
                self.in_call = false;
                return Ok(true);
            }
            self.tt = tt + self.h;
            if (self.h > 0.0 && self.tt > self.tfinal - 0.1 * self.h)
                || (self.h < 0.0 && self.tt < self.tfinal - 0.1 * self.h)
            {
                self.h = self.tfinal - (self.tt - self.h);
                self.tt = self.tfinal;
            }
            if self.mode == KuttaMode::ReuseBoundaryDerivative {
                self.f0.copy_from_slice(&self.f1);
            }
            return Ok(false);
        }
    }
}

impl Integrator for KuttaMerson {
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
        if self.integstp == 0.0 || !self.integstp.is_finite() {
            return Err(IntegrationError::InvalidArgument(
                "INTEGSTP must be non-zero and finite",
            ));
        }
        check_state(t0, y0)?;
        self.y.copy_from_slice(y0);
        self.y_prev.copy_from_slice(y0);
        self.f_prev.fill(0.0);
        self.f_end.fill(0.0);
        self.t = t0;
        self.dense_t0 = t0;
        self.t_end = t_end;
        self.in_call = false;
        self.attempts = 0;
        Ok(())
    }

    fn step<S: OdeSystem + ?Sized>(&mut self, sys: &mut S) -> Result<(), IntegrationError> {
        if self.t == self.t_end {
            return Ok(());
        }
        if !self.in_call {
            let remaining = self.t_end - self.t;
            let integstp = self.integstp.abs().copysign(remaining);
            let tf = if remaining.abs() <= self.integstp.abs() * (1.0 + LAST_INTERVAL_SLACK) {
                self.t_end
            } else {
                self.t + integstp
            };
            self.begin_call(self.t, integstp, tf);
        }
        let mut y = std::mem::take(&mut self.y);
        let r = self.kutta_step(sys, &mut y);
        self.y = y;
        r.map(|_| ())
    }

    fn t(&self) -> f64 {
        self.t
    }

    fn y(&self) -> &[f64] {
        &self.y
    }

    fn t_prev(&self) -> f64 {
        self.dense_t0
    }

    fn dense_output(&self, t: f64, out: &mut [f64]) {
        let h = self.t - self.dense_t0;
        hermite(
            self.dense_t0,
            h,
            &self.y_prev,
            &self.f_prev,
            &self.y,
            &self.f_end,
            t,
            out,
        );
    }

    fn replace_state<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, y: &[f64]) -> Result<(), IntegrationError> {
        self.y.copy_from_slice(y);
        eval_rhs(sys, self.t, y, &mut self.f_end, &mut self.stats)?;
        // The next step starts from the new state: its F0 is evaluated there.
        self.f0.copy_from_slice(&self.f_end);
        Ok(())
    }

    fn stats(&self) -> Stats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::events::{NoObserver, StopReason};
    use crate::integrate::system::RhsError;
    use crate::integrate::test_problems::*;

    /// Records every right-hand-side call (time and state, bitwise).
    struct Recorder<S> {
        inner: S,
        calls: Vec<(f64, Vec<f64>)>,
    }
    impl<S: OdeSystem> OdeSystem for Recorder<S> {
        fn dim(&self) -> usize {
            self.inner.dim()
        }
        fn rhs(&mut self, t: f64, y: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
            self.calls.push((t, y.to_vec()));
            self.inner.rhs(t, y, d)
        }
    }

    /// A literal, goto-structured transcription of the Fortran subroutine,
    /// as the reference for the bit-for-bit tests.
    struct RefKutta {
        hc: f64,
        numcuts: i32,
        f0: Vec<f64>,
        f1: Vec<f64>,
        f2: Vec<f64>,
        y1: Vec<f64>,
        y2: Vec<f64>,
    }
    impl RefKutta {
        fn new(n: usize) -> Self {
            Self {
                hc: 0.0,
                numcuts: 20,
                f0: vec![0.0; n],
                f1: vec![0.0; n],
                f2: vec![0.0; n],
                y1: vec![0.0; n],
                y2: vec![0.0; n],
            }
        }
        #[allow(clippy::too_many_arguments, clippy::type_complexity)]
        fn kutta(
            &mut self,
            eqns: &mut dyn FnMut(f64, &[f64], &mut [f64]),
            numy: usize,
            y: &mut [f64],
            t: &mut f64,
            integstp: f64,
            abserr: f64,
            relerr: f64,
            com: i32,
        ) -> bool {
            let Self {
                hc,
                numcuts,
                f0,
                f1,
                f2,
                y1,
                y2,
            } = self;
            if com == 0 {
                eqns(*t, y, f0);
                return true;
            }
            if numy == 0 {
                *hc = integstp;
                return true;
            }
            if integstp == 0.0 {
                return false;
            }
            if *hc * integstp < 0.0 {
                *hc = -*hc;
            }
            if *hc == 0.0 {
                *hc = integstp;
            }
            let mut h = *hc;
            let mut tt = *t + h;
            let tfinal = *t + integstp;
            *t = tfinal;
            let mut entry = true;
            'l100: loop {
                if tt + h == tt {
                    *t = tt;
                    eqns(*t, y, f0);
                    return false;
                }
                let h2 = h * 0.5;
                let h3 = h / 3.0;
                let h6 = h / 6.0;
                let h8 = h * 0.125;
                if com == 2 || entry {
                    eqns(tt - h, y, f0);
                }
                entry = false;
                for i in 0..numy {
                    y1[i] = y[i] + h3 * f0[i];
                }
                eqns(tt - 2.0 * h3, y1, f1);
                for i in 0..numy {
                    y1[i] = y[i] + h6 * (f0[i] + f1[i]);
                }
                eqns(tt - 2.0 * h3, y1, f1);
                for i in 0..numy {
                    y1[i] = y[i] + h8 * (f0[i] + 3.0 * f1[i]);
                }
                eqns(tt - h2, y1, f2);
                for i in 0..numy {
                    y1[i] = y[i] + h2 * (f0[i] - 3.0 * f1[i] + 4.0 * f2[i]);
                }
                eqns(tt, y1, f1);
                for i in 0..numy {
                    y2[i] = y[i] + h6 * (f0[i] + 4.0 * f2[i] + f1[i]);
                }
                let mut stepdbl = true;
                for i in 0..numy {
                    let error = (y1[i] - y2[i]).abs() * 0.2;
                    let test = y1[i].abs() * relerr;
                    if error >= test && error >= abserr {
                        *hc = h2;
                        h = *hc;
                        tt -= h2;
                        *numcuts -= 1;
                        if *numcuts >= 0 {
                            continue 'l100;
                        }
                        *t = tt - h;
                        eqns(*t, y, f0);
                        return false;
                    }
                    if stepdbl && 64.0 * error > test && 64.0 * error > abserr {
                        stepdbl = false;
                    }
                }
                y[..numy].copy_from_slice(&y2[..numy]);
                if stepdbl && (h + h).abs() <= integstp.abs() && (tt + h + h).abs() <= tfinal.abs()
                {
                    *hc = h + h;
                    h = *hc;
                    *numcuts += 1;
                }
                if tt == tfinal {
                    eqns(tfinal, y, f0);
                    return true;
                }
                tt += h;
                if (h > 0.0 && tt > tfinal - 0.1 * h) || (h < 0.0 && tt < tfinal - 0.1 * h) {
                    h = tfinal - (tt - h);
                    tt = tfinal;
                }
                if com == 1 {
                    f0.copy_from_slice(f1);
                }
            }
        }
    }

    #[test]
    fn first_step_matches_hand_computation() {
        // y' = -y, y(0) = 1, INTEGSTP = 0.1. For y' = λy Merson's stages give
        // Y1 = 1 + z + z²/2 + z³/6 + z⁴/24 and
        // Y2 = Y1 + z⁵/144 (z = hλ), so ERROR = |z|⁵/720 = 1.389e-8 <
        // TEST = 1e-6·|Y1|: accepted; 64·ERROR = 8.9e-7 < TEST, but 2H > INTEGSTP,
        // so no doubling; TT = TFINAL: one step, call finished.
        let mut sys = Recorder {
            inner: Decay,
            calls: vec![],
        };
        let mut km = KuttaMerson::new(1, 0.1, 1e-12, 1e-6);
        let mut y = [1.0];
        km.solve(&mut sys, 0.0, &mut y, 0.1, &mut [], &mut NoObserver).unwrap();
        let t = km.t();
        let z: f64 = -0.1;
        let y2 = 1.0 + z + z * z / 2.0 + z.powi(3) / 6.0 + z.powi(4) / 24.0 + z.powi(5) / 144.0;
        assert!((y[0] - y2).abs() < 2e-16, "{} vs {y2}", y[0]);
        assert_eq!(t, 0.1);
        // Bitwise: the stage arithmetic written out by hand.
        let h: f64 = 0.1;
        let (h2, h3, h6, h8) = (h * 0.5, h / 3.0, h / 6.0, h * 0.125);
        let f0 = -1.0;
        let y1a = 1.0 + h3 * f0;
        let f1a = -y1a;
        let y1b = 1.0 + h6 * (f0 + f1a);
        let f1b = -y1b;
        let y1c = 1.0 + h8 * (f0 + 3.0 * f1b);
        let f2 = -y1c;
        let y1d = 1.0 + h2 * (f0 - 3.0 * f1b + 4.0 * f2);
        let f1d = -y1d;
        let y2h = 1.0 + h6 * (f0 + 4.0 * f2 + f1d);
        assert_eq!(y[0].to_bits(), y2h.to_bits());
        // Call sequence: F0 at TT-H, stages at TT-2H3 (twice), TT-H2, TT, final at TFINAL.
        let times: Vec<f64> = sys.calls.iter().map(|c| c.0).collect();
        let tt = 0.1f64;
        assert_eq!(
            times,
            vec![tt - h, tt - 2.0 * h3, tt - 2.0 * h3, tt - h2, tt, 0.1]
        );
        assert_eq!(sys.calls[3].1, vec![y1c]);
        assert_eq!(km.hc(), 0.1);
        assert_eq!(km.numcuts(), 20);
        assert_eq!(km.stats().steps, 1);
        assert_eq!(km.stats().rhs_evals, 6);
    }

    /// The error estimate is Merson's, to its coefficient: for `y' = -y`
    /// the stages give `ERROR = 0.2 |Y1 - Y2| = h⁵/720` per unit of `y`
    /// (see the type's docs), so with `RELERR` 5% above the ratio
    /// `ERROR / |Y1|` at `h = 0.1/2^k` the call takes `k` halvings, and 5%
    /// below it `k + 1`. The order and tolerance tests cannot see a
    /// coefficient off by less than a factor of ~30; this sees 5%.
    #[test]
    fn steps_are_halved_exactly_where_mersons_error_estimate_says() {
        // Down to h = 0.00625 (ERROR ~1e-14): below, roundoff in Y1 - Y2 is
        // no longer small against 5%.
        for k in 0..5 {
            let h = 0.1 / f64::from(1u32 << k);
            let z = -h;
            let y1 = 1.0 + z + z * z / 2.0 + z.powi(3) / 6.0 + z.powi(4) / 24.0;
            let ratio = h.powi(5) / 720.0 / y1;
            for (relerr, halvings) in [(1.05 * ratio, k), (0.95 * ratio, k + 1)] {
                let mut km = KuttaMerson::new(1, 0.1, 1e-300, relerr);
                km.solve(&mut Decay, 0.0, &mut [1.0], 0.1, &mut [], &mut NoObserver).unwrap();
                let s = km.stats();
                // For a linear problem the ratio is the same at every step:
                // once accepted, the step neither halves nor doubles again.
                assert_eq!((s.rejected, s.steps), (halvings, 1 << halvings), "h = {h}, RELERR = {relerr:e}");
            }
        }
    }

    #[test]
    fn halving_then_clamped_second_step() {
        // RELERR = 1e-9: ERROR(0.1) = 1.39e-8 fails, ERROR(0.05) = 4.3e-10 passes,
        // 64·ERROR > TEST: no doubling; the second step ends on TFINAL.
        for (mode, evals) in [
            (KuttaMode::ReuseBoundaryDerivative, 14),
            (KuttaMode::RecomputeEachStep, 16),
        ] {
            let mut km = KuttaMerson::new(1, 0.1, 1e-15, 1e-9).with_mode(mode);
            let mut y = [1.0];
            km.solve(&mut Decay, 0.0, &mut y, 0.1, &mut [], &mut NoObserver).unwrap();
            assert_eq!(km.t(), 0.1);
            assert_eq!(km.hc(), 0.05);
            assert_eq!(km.numcuts(), 19);
            let s = km.stats();
            assert_eq!(
                (s.steps, s.rejected, s.rhs_evals),
                (2, 1, evals),
                "{mode:?}"
            );
            assert!((y[0] - (-0.1f64).exp()).abs() < 1e-9);
        }
    }

    /// `calls` KUTTA calls of the transcription from `(t0, y0)` (backwards
    /// for a negative `integstp`) against one `solve` over the same
    /// interval: the same right-hand-side calls, print points, HC and
    /// NUMCUTS, bit for bit.
    #[allow(clippy::too_many_arguments)]
    fn compare_with_reference<S: OdeSystem + Clone>(
        t0: f64,
        sys: S,
        y0: &[f64],
        integstp: f64,
        abserr: f64,
        relerr: f64,
        mode: KuttaMode,
        calls: usize,
    ) {
        let n = y0.len();
        let com = match mode {
            KuttaMode::ReuseBoundaryDerivative => 1,
            KuttaMode::RecomputeEachStep => 2,
        };
        // Reference transcription.
        let mut rsys = Recorder {
            inner: sys.clone(),
            calls: vec![],
        };
        let mut rk = RefKutta::new(n);
        let mut ry = y0.to_vec();
        let mut rt = t0;
        let mut rpoints = vec![];
        for _ in 0..calls {
            let mut eq = |t: f64, y: &[f64], d: &mut [f64]| rsys.rhs(t, y, d).unwrap();
            assert!(rk.kutta(&mut eq, n, &mut ry, &mut rt, integstp, abserr, relerr, com));
            rpoints.push((rt, ry.clone()));
        }
        // The Integrator path (binary-exact print grid): same calls and states.
        let mut isys = Recorder {
            inner: sys,
            calls: vec![],
        };
        // A run that strays from the reference fails, rather than wanders.
        let mut km = KuttaMerson::new(n, integstp, abserr, relerr)
            .with_mode(mode)
            .with_max_steps(rsys.calls.len() + 1);
        let mut iy = y0.to_vec();
        let t_end = rpoints.last().unwrap().0;
        let mut seen = vec![];
        let mut obs = |t: f64, y: &[f64]| seen.push((t, y.to_vec()));
        let r = km
            .solve(&mut isys, t0, &mut iy, t_end, &mut [], &mut obs)
            .unwrap();
        assert_eq!(r, StopReason::Reached);
        for (pt, py) in &rpoints {
            let hit = seen
                .iter()
                .find(|(t, _)| t == pt)
                .expect("print point visited");
            assert_eq!(&hit.1, py);
        }
        assert_eq!(iy, rpoints.last().unwrap().1);
        assert_eq!(isys.calls.len(), rsys.calls.len());
        for (a, b) in isys.calls.iter().zip(&rsys.calls) {
            assert_eq!(a.0.to_bits(), b.0.to_bits());
            assert_eq!(a.1, b.1);
        }
        assert_eq!(km.hc().to_bits(), rk.hc.to_bits());
        assert_eq!(km.numcuts(), rk.numcuts);
        assert!(km.stats().rejected > 0, "test should exercise halvings");
    }

    #[derive(Clone)]
    struct Vdp(f64);
    impl OdeSystem for Vdp {
        fn dim(&self) -> usize {
            2
        }
        fn rhs(&mut self, t: f64, y: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
            VanDerPol { mu: self.0 }.rhs(t, y, d)
        }
    }

    #[test]
    fn matches_literal_transcription_bit_for_bit() {
        for mode in [
            KuttaMode::ReuseBoundaryDerivative,
            KuttaMode::RecomputeEachStep,
        ] {
            compare_with_reference(0.0, Vdp(8.0), &[2.0, 0.0], 0.125, 1e-8, 1e-7, mode, 160);
            compare_with_reference(0.0, Vdp(1.0), &[0.5, 0.3], 0.5, 1e-10, 1e-10, mode, 30);
            // A print interval that is not a power of two (the thesis's is
            // 0.001): `T + INTEGSTP − T` is not INTEGSTP in every last bit.
            compare_with_reference(0.0, Vdp(1.0), &[0.5, 0.3], 0.1, 1e-6, 1e-6, mode, 60);
            compare_with_reference(0.0, Vdp(8.0), &[2.0, 0.0], 0.001, 1e-14, 1e-14, mode, 1000);
        }
    }

    /// Where the error falls (here under ABSERR as `y` decays), the step is
    /// doubled back (`64·ERROR <= ABSERR`) and the halving budget restored,
    /// but never back to INTEGSTP: the doubled step must end by TFINAL
    /// (`TT + 2H <= TFINAL`), which a step of INTEGSTP from inside the print
    /// interval cannot. With ABSERR = 1e-10 the first call halves twice
    /// (`ERROR = h⁵/720·y`: 1.4e-8 at 0.1, 4.3e-10 at 0.05, 1.4e-11 at
    /// 0.025); 0.025 doubles to 0.05 once `64·1.4e-11·y <= 1e-10`
    /// (`y < 0.115`, t ≈ 2.2), and 0.05 stays.
    #[test]
    fn step_is_doubled_back_where_the_error_falls_but_not_to_integstp() {
        compare_with_reference(0.0, Decay, &[1.0], 0.1, 1e-10, 0.0, KuttaMode::ReuseBoundaryDerivative, 50);
        let mut km = KuttaMerson::new(1, 0.1, 1e-10, 0.0);
        let mut y = [1.0];
        km.solve(&mut Decay, 0.0, &mut y, 5.0, &mut [], &mut NoObserver).unwrap();
        assert_eq!((km.hc(), km.numcuts(), km.stats().rejected), (0.05, 19, 2));
        // The same under RELERR: for y' = -y², y = 1/(1 + t), the relative
        // local error falls like y⁴, and the step is doubled back.
        #[derive(Clone)]
        struct Hyperbolic;
        impl OdeSystem for Hyperbolic {
            fn dim(&self) -> usize {
                1
            }
            fn rhs(&mut self, _t: f64, y: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
                d[0] = -y[0] * y[0];
                Ok(())
            }
        }
        compare_with_reference(0.0, Hyperbolic, &[1.0], 0.4, 1e-300, 1e-9, KuttaMode::ReuseBoundaryDerivative, 50);
        let mut km = KuttaMerson::new(1, 0.4, 1e-300, 1e-9);
        let mut y = [1.0];
        km.solve(&mut Hyperbolic, 0.0, &mut y, 20.0, &mut [], &mut NoObserver).unwrap();
        let doublings = i64::from(km.numcuts()) - 20 + km.stats().rejected as i64;
        assert!(doublings > 0, "NUMCUTS {}, {:?}", km.numcuts(), km.stats());
        assert!((y[0] - 1.0 / 21.0).abs() < 1e-9);
        // Backwards, and over negative times, where the original's test of
        // absolute times `|TT + 2H| <= |TFINAL|` turns round (the doubled
        // step must then pass TFINAL) and `|2H| <= |INTEGSTP|` alone keeps
        // HC within the print interval.
        compare_with_reference(0.0, Hyperbolic, &[1.0], -0.4, 1e-300, 1e-9, KuttaMode::ReuseBoundaryDerivative, 2);
        compare_with_reference(-5.0, Decay, &[1.0], 0.1, 1e-10, 0.0, KuttaMode::ReuseBoundaryDerivative, 50);
        compare_with_reference(5.0, Decay, &[1.0], -0.1, 1e-10, 1e-10, KuttaMode::ReuseBoundaryDerivative, 50);
        // Over negative times the step returns to INTEGSTP (at y < 3.7e-5,
        // t ≈ -10), and there only `|2H| <= |INTEGSTP|` stops it doubling
        // past the print interval. (A dyadic INTEGSTP: see the module's
        // note on slivers over negative times.)
        compare_with_reference(-20.0, Decay, &[1.0], 0.125, 1e-10, 0.0, KuttaMode::ReuseBoundaryDerivative, 100);
        // With an error far below ABSERR from the start, the step stays at INTEGSTP.
        let mut km = KuttaMerson::new(1, 0.1, 1e-6, 0.0);
        km.solve(&mut Decay, 0.0, &mut [1.0], 5.0, &mut [], &mut NoObserver).unwrap();
        assert_eq!((km.hc(), km.numcuts(), km.stats().steps, km.stats().rejected), (0.1, 20, 50, 0));
    }

    /// The original's crawl over negative times (see the type's docs): the
    /// step is doubled back to 0.1 minus a few ulps, a 2.3e-14 sliver ends
    /// the next call and becomes HC, and no step of the call after it can
    /// double. The step limit turns the crawl into an error.
    #[test]
    fn sliver_step_over_negative_times_is_reported_not_endless() {
        let mut km = KuttaMerson::new(1, 0.1, 1e-10, 0.0).with_max_steps(20_000);
        let mut y = [1.0];
        let r = km.solve(&mut Decay, -20.0, &mut y, -10.0, &mut [], &mut NoObserver);
        match r {
            Err(IntegrationError::TooManySteps { t, .. }) => assert!((t - -14.2).abs() < 0.05, "t = {t}"),
            other => panic!("{other:?}"),
        }
        assert!(km.hc() > 0.0 && km.hc() < 1e-12, "HC {}", km.hc());
    }

    #[test]
    fn deterministic_step_sequence() {
        let run = || {
            let mut km = KuttaMerson::new(2, 0.01, 1e-7, 1e-7);
            let mut ts = vec![];
            let mut obs = |t: f64, _: &[f64]| ts.push(t.to_bits());
            let mut y = [2.0, 0.0];
            km.solve(
                &mut VanDerPol { mu: 10.0 },
                0.0,
                &mut y,
                3.0,
                &mut [],
                &mut obs,
            )
            .unwrap();
            (ts, y, km.stats(), km.hc(), km.numcuts())
        };
        assert_eq!(run(), run());
    }

    /// Fixed-step integration: huge ABSERR disables rejections, and the
    /// doubling limit |2H| <= INTEGSTP pins H = INTEGSTP.
    fn fixed(p: &Problem, mode: KuttaMode, nsteps: usize) -> f64 {
        let h = p.t1 / nsteps as f64;
        let mut km = KuttaMerson::new(p.y0.len(), h, 1e30, 0.0).with_mode(mode);
        let mut y = p.y0.clone();
        km.solve(&mut p.sys(), 0.0, &mut y, p.t1, &mut [], &mut NoObserver).unwrap();
        assert_eq!(km.stats().steps as usize, nsteps);
        max_err(&y, &p.exact(p.t1))
    }

    #[test]
    fn observed_orders() {
        // Merson's Y2 is fourth order (R(z) − e^z = −z⁵/720 on y' = λy). COM=1
        // reuses f(Y1) with Y1 third order, which perturbs F0 by O(h⁴) and the
        // step by O(h⁵): still order 4.
        for p in problems() {
            for (mode, expect) in [
                (KuttaMode::RecomputeEachStep, 4.0),
                (KuttaMode::ReuseBoundaryDerivative, 4.0),
            ] {
                let e1 = fixed(&p, mode, 16);
                let e2 = fixed(&p, mode, 32);
                let order = (e1 / e2).log2();
                assert!(
                    (order - expect).abs() < 0.3,
                    "{} {mode:?}: order {order} ({e1:e} {e2:e})",
                    p.name
                );
            }
        }
    }

    #[test]
    fn adaptive_errors_decrease_with_tolerance() {
        // INTEGSTP (the maximum step) large enough not to cap the step.
        assert_error_falls_with_tolerance(|n, tol| KuttaMerson::new(n, 0.5, tol, tol), &[1e-5, 1e-7, 1e-9, 1e-11], 1000.0);
    }

    #[test]
    fn singularity_gives_an_error_not_a_hang() {
        // y' = y², y(0) = 1 blows up at t = 1: the halving budget (NUMCUTS)
        // runs out, or the round-off check fires.
        let mut km = KuttaMerson::new(1, 0.1, 1e-8, 1e-8);
        let mut y = [1.0];
        let r = km.solve(&mut Riccati, 0.0, &mut y, 2.0, &mut [], &mut NoObserver);
        match r {
            // The time of the last accepted state, from which no step could be taken.
            Err(IntegrationError::TooManyHalvings { t, .. }) => {
                assert!(t > 0.9 && t < 1.0, "t = {t}");
                assert!((t - km.t()).abs() < 1e-14, "{t} vs {}", km.t());
            }
            // The end of the step that could not be taken (`T = TT`, as the original).
            Err(IntegrationError::StepSizeUnderflow { t, h }) => {
                assert!(t > 0.9 && t < 1.0, "t = {t}");
                assert!((t - (km.t() + h)).abs() < 1e-14, "{t} vs {} + {h}", km.t());
            }
            other => panic!("{other:?}"),
        }
        assert!(km.numcuts() < 0 || km.hc().abs() < 1e-15, "NUMCUTS {} HC {}", km.numcuts(), km.hc());
    }

    /// `HC` and `NUMCUTS` are the Fortran's `SAVE`d variables: a second run
    /// on the same integrator starts with the step the first one ended with.
    #[test]
    fn step_size_and_halving_budget_persist_across_runs() {
        // As in `halving_then_clamped_second_step`: the first call halves once to 0.05.
        let mut km = KuttaMerson::new(1, 0.1, 1e-15, 1e-9);
        let mut y = [1.0];
        km.solve(&mut Decay, 0.0, &mut y, 0.1, &mut [], &mut NoObserver).unwrap();
        assert_eq!((km.hc(), km.numcuts(), km.stats().rejected), (0.05, 19, 1));
        km.solve(&mut Decay, 0.1, &mut y, 0.3, &mut [], &mut NoObserver).unwrap();
        let s = km.stats();
        assert_eq!((s.steps, s.rejected), (6, 1), "no new halving: the run started with HC = 0.05");
        assert_eq!((km.hc(), km.numcuts()), (0.05, 19));
        assert!((y[0] - (-0.3f64).exp()).abs() < 1e-8);

        // Backwards, HC takes the direction's sign and keeps its size: six
        // steps of -0.05 back to 0, none rejected.
        km.solve(&mut Decay, 0.3, &mut y, 0.0, &mut [], &mut NoObserver).unwrap();
        let s = km.stats();
        assert_eq!((s.steps, s.rejected), (12, 1));
        assert_eq!((km.hc(), km.numcuts()), (-0.05, 19));
        assert!((y[0] - 1.0).abs() < 1e-8);
    }

    /// A run whose length is within `1e-10` relative of a whole number of
    /// print intervals takes no sliver of a last step, on either side.
    #[test]
    fn no_sliver_step_at_the_end() {
        for t_end in [0.3 - 1e-12, 0.3 + 1e-12, -0.3 + 1e-12, -0.3 - 1e-12] {
            // Huge ABSERR: no rejections; |2H| <= INTEGSTP caps the step at 0.1.
            let mut km = KuttaMerson::new(2, 0.1, 1e30, 0.0);
            let mut y = [1.0, 0.0];
            km.solve(&mut Oscillator, 0.0, &mut y, t_end, &mut [], &mut NoObserver).unwrap();
            assert_eq!(km.t(), t_end);
            assert_eq!((km.stats().steps, km.stats().rejected), (3, 0), "t_end = {t_end}");
        }
    }

    #[test]
    fn step_limit_is_reported_where_it_was_reached() {
        let mut km = KuttaMerson::new(1, 0.1, 1e30, 0.0).with_max_steps(5);
        let mut y = [1.0];
        let r = km.solve(&mut Decay, 0.0, &mut y, 1.0, &mut [], &mut NoObserver);
        match r {
            Err(IntegrationError::TooManySteps { t, max_steps: 5 }) => assert!((t - 0.5).abs() < 1e-12, "t = {t}"),
            other => panic!("{other:?}"),
        }
        assert_eq!(km.stats().steps, 5);
    }

    #[test]
    fn nan_derivative_is_reported() {
        let t = assert_reports_nan_derivative(&mut KuttaMerson::new(3, 0.1, 1e-8, 1e-8), 0.25);
        assert!(t > 0.25);
    }

    #[test]
    fn zero_interval_is_an_error() {
        for integstp in [0.0, f64::NAN, f64::INFINITY] {
            let mut km = KuttaMerson::new(1, integstp, 1e-8, 1e-8);
            let r = km.solve(&mut Decay, 0.0, &mut [1.0], 1.0, &mut [], &mut NoObserver);
            assert!(matches!(r, Err(IntegrationError::InvalidArgument(_))), "{integstp}: {r:?}");
            assert_eq!(km.stats().rhs_evals, 0);
        }
    }

    #[test]
    fn final_partial_interval_lands_on_t_end() {
        let mut km = KuttaMerson::new(2, 0.1, 1e-9, 1e-9);
        let mut y = [1.0, 0.0];
        let mut last = 0.0;
        let mut obs = |t: f64, _: &[f64]| {
            assert!(t >= last);
            last = t;
        };
        km.solve(&mut Oscillator, 0.0, &mut y, 1.234, &mut [], &mut obs)
            .unwrap();
        assert_eq!(km.t(), 1.234);
        assert!((y[0] - 1.234f64.cos()).abs() < 1e-8);
        // Backwards.
        let mut y = [1.0, 0.0];
        km.solve(
            &mut Oscillator,
            0.0,
            &mut y,
            -0.77,
            &mut [],
            &mut NoObserver,
        )
        .unwrap();
        assert_eq!(km.t(), -0.77);
        assert!((y[1] - 0.77f64.sin()).abs() < 1e-8);
    }
}
