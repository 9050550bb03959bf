//! Test problems with known solutions shared by the unit tests of the
//! integrators (compiled only for tests).
//!
//! They exist so that each method's order, tolerance proportionality and
//! error handling are checked on the same set of problems: exponential decay,
//! a harmonic oscillator, the Riccati equation `y' = y²` (finite-time blow-up
//! at `t = 1`), a stiff linear system, Van der Pol, and a system whose
//! derivative becomes NaN.

use super::events::{NoObserver, StopReason};
use super::integrator::Integrator;
use super::system::{IntegrationError, OdeSystem, Quantity, RhsError};

/// y' = -y.
#[derive(Clone, Copy)]
pub(crate) struct Decay;
impl OdeSystem for Decay {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, _t: f64, y: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
        d[0] = -y[0];
        Ok(())
    }
}

/// x'' = -x as (x, v).
pub(crate) struct Oscillator;
impl OdeSystem for Oscillator {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
        d[0] = y[1];
        d[1] = -y[0];
        Ok(())
    }
}

/// y' = y², y(0) = 1: y = 1/(1 - t).
pub(crate) struct Riccati;
impl OdeSystem for Riccati {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, _t: f64, y: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
        d[0] = y[0] * y[0];
        Ok(())
    }
}

/// Van der Pol y1' = y2, y2' = mu (1 - y1²) y2 - y1 (the classic `vdp1000`
/// form for mu = 1000), with analytic Jacobian.
pub(crate) struct VanDerPol {
    pub(crate) mu: f64,
}
impl OdeSystem for VanDerPol {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
        d[0] = y[1];
        d[1] = self.mu * (1.0 - y[0] * y[0]) * y[1] - y[0];
        Ok(())
    }
    fn jacobian(&mut self, _t: f64, y: &[f64], j: &mut [f64]) -> Result<bool, RhsError> {
        j[0] = 0.0;
        j[1] = 1.0;
        j[2] = -2.0 * self.mu * y[0] * y[1] - 1.0;
        j[3] = self.mu * (1.0 - y[0] * y[0]);
        Ok(true)
    }
}

/// Component 1 of the derivative is NaN for t > t_nan.
pub(crate) struct NanAfter {
    pub(crate) t_nan: f64,
}
impl OdeSystem for NanAfter {
    fn dim(&self) -> usize {
        3
    }
    fn rhs(&mut self, t: f64, y: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
        d[0] = -y[0];
        d[1] = if t > self.t_nan { f64::NAN } else { -y[1] };
        d[2] = -y[2];
        Ok(())
    }
}

/// Which known-solution problem.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Kind {
    Decay,
    Oscillator,
    Riccati,
}

/// A problem with a known solution, for order tests.
pub(crate) struct Problem {
    pub(crate) name: &'static str,
    pub(crate) kind: Kind,
    pub(crate) y0: Vec<f64>,
    pub(crate) t1: f64,
}

/// A system for [`Problem`], optionally exposing its analytic Jacobian
/// (possibly perturbed, to test the W-method property).
pub(crate) struct ProblemSys {
    pub(crate) kind: Kind,
    pub(crate) jacobian: JacMode,
}

/// How [`ProblemSys`] answers Jacobian requests.
#[derive(Clone, Copy, Debug)]
pub(crate) enum JacMode {
    /// Not provided (finite differences).
    None,
    /// Exact.
    Exact,
    /// Exact plus a constant perturbation (a wrong Jacobian).
    Perturbed(f64),
}

impl OdeSystem for ProblemSys {
    fn dim(&self) -> usize {
        match self.kind {
            Kind::Oscillator => 2,
            _ => 1,
        }
    }
    fn rhs(&mut self, t: f64, y: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
        match self.kind {
            Kind::Decay => Decay.rhs(t, y, d),
            Kind::Oscillator => Oscillator.rhs(t, y, d),
            Kind::Riccati => Riccati.rhs(t, y, d),
        }
    }
    fn jacobian(&mut self, _t: f64, y: &[f64], j: &mut [f64]) -> Result<bool, RhsError> {
        let delta = match self.jacobian {
            JacMode::None => return Ok(false),
            JacMode::Exact => 0.0,
            JacMode::Perturbed(d) => d,
        };
        match self.kind {
            Kind::Decay => j[0] = -1.0,
            Kind::Oscillator => j.copy_from_slice(&[0.0, 1.0, -1.0, 0.0]),
            Kind::Riccati => j[0] = 2.0 * y[0],
        }
        for v in j.iter_mut() {
            *v += delta;
        }
        Ok(true)
    }
}

impl Problem {
    pub(crate) fn sys(&self) -> ProblemSys {
        ProblemSys {
            kind: self.kind,
            jacobian: JacMode::None,
        }
    }
    pub(crate) fn sys_with(&self, jacobian: JacMode) -> ProblemSys {
        ProblemSys {
            kind: self.kind,
            jacobian,
        }
    }
    pub(crate) fn exact(&self, t: f64) -> Vec<f64> {
        match self.kind {
            Kind::Decay => vec![(-t).exp()],
            Kind::Oscillator => vec![t.cos(), -t.sin()],
            Kind::Riccati => vec![1.0 / (1.0 - t)],
        }
    }
}

/// The three known-solution problems of the order tests.
pub(crate) fn problems() -> Vec<Problem> {
    vec![
        Problem {
            name: "decay",
            kind: Kind::Decay,
            y0: vec![1.0],
            t1: 2.0,
        },
        Problem {
            name: "oscillator",
            kind: Kind::Oscillator,
            y0: vec![1.0, 0.0],
            t1: 4.0,
        },
        Problem {
            name: "riccati",
            kind: Kind::Riccati,
            y0: vec![1.0],
            t1: 0.5,
        },
    ]
}

/// Max-norm of the difference.
pub(crate) fn max_err(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// On every problem, integrating with tolerances `tols` (decreasing) to the
/// end ends exactly there, with an error below `bound * tol` that falls as
/// the tolerance does. `make(n, tol)` builds the integrator.
pub(crate) fn assert_error_falls_with_tolerance<I: Integrator>(make: impl Fn(usize, f64) -> I, tols: &[f64], bound: f64) {
    for p in problems() {
        let mut prev = f64::INFINITY;
        for &tol in tols {
            let mut integ = make(p.y0.len(), tol);
            let mut sys = p.sys();
            let mut y = p.y0.clone();
            let r = integ.solve(&mut sys, 0.0, &mut y, p.t1, &mut [], &mut NoObserver).unwrap();
            assert_eq!(r, StopReason::Reached);
            assert_eq!(integ.t(), p.t1);
            let e = max_err(&y, &p.exact(p.t1));
            assert!(e < bound * tol, "{}: tol {tol} err {e}", p.name);
            assert!(e < prev, "{}: tol {tol} err {e} prev {prev}", p.name);
            prev = e;
        }
    }
}

/// A derivative whose second component turns NaN at `t_nan` is reported as
/// non-finite, with its component and a time not before `t_nan`.
pub(crate) fn assert_reports_nan_derivative<I: Integrator>(integ: &mut I, t_nan: f64) -> f64 {
    let mut y = [1.0, 1.0, 1.0];
    match integ.solve(&mut NanAfter { t_nan }, 0.0, &mut y, 1.0, &mut [], &mut NoObserver) {
        Err(IntegrationError::NonFinite { index, quantity, t }) => {
            assert_eq!(index, 1);
            assert_eq!(quantity, Quantity::Derivative);
            assert!(t >= t_nan, "t = {t}");
            t
        }
        other => panic!("{other:?}"),
    }
}

/// Integrating `y' = y²`, `y(0) = 1` past its pole at t = 1 fails near the
/// pole with a step-size underflow, not a hang.
pub(crate) fn assert_underflows_at_the_pole<I: Integrator>(integ: &mut I) {
    let mut y = [1.0];
    match integ.solve(&mut Riccati, 0.0, &mut y, 2.0, &mut [], &mut NoObserver) {
        Err(IntegrationError::StepSizeUnderflow { t, .. }) => assert!((t - 1.0).abs() < 1e-3, "t = {t}"),
        other => panic!("{other:?}"),
    }
}
