//! The step-level interface ([`Integrator`]) that the three methods of this
//! module implement and that the common event-locating driver
//! ([`crate::integrate::solve`]) runs.
//!
//! It exists to separate *how a step is taken* (Kutta–Merson, Dormand–Prince,
//! ROS34PW2) from *what happens between steps* (observers, event detection
//! and location on the dense output, restarts), so that every method gets the
//! same event semantics.

use super::events::{Event, Observer, StopReason, solve};
use super::system::{IntegrationError, OdeSystem, Stats};

/// A one-step integrator with dense output, driven step by step.
///
/// Protocol: [`Integrator::start`] initialises the integration at `(t0, y0)`
/// towards `t_end` and discards every piece of method state that depends on
/// the previous trajectory in a way documented by each method (FSAL
/// derivative, Jacobian, controller memory, ...). Each
/// [`Integrator::step`] then takes one *accepted* step (retrying rejected
/// attempts internally) and never steps past `t_end`; the last step lands on
/// `t_end` exactly. After a step, [`Integrator::dense_output`] interpolates
/// the solution anywhere in `[t_prev(), t()]`.
///
/// The step loop does not allocate: all workspace is created by the
/// method's constructor for a fixed dimension.
pub trait Integrator {
    /// Number of state variables this integrator was built for.
    fn dim(&self) -> usize;

    /// Starts (or restarts) an integration at `(t0, y0)` towards `t_end`.
    /// May evaluate the right-hand side (for example the FSAL derivative or
    /// an initial step estimate). `t_end == t0` is allowed (nothing to do).
    fn start<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        t0: f64,
        y0: &[f64],
        t_end: f64,
    ) -> Result<(), IntegrationError>;

    /// Takes one accepted step. Does nothing when `t() == t_end` already.
    fn step<S: OdeSystem + ?Sized>(&mut self, sys: &mut S) -> Result<(), IntegrationError>;

    /// Current time (end of the last accepted step).
    fn t(&self) -> f64;

    /// Current state (at [`Integrator::t`]).
    fn y(&self) -> &[f64];

    /// Start time of the last accepted step (equals `t()` right after
    /// [`Integrator::start`]).
    fn t_prev(&self) -> f64;

    /// Evaluates the dense output of the last accepted step at `t` (meant
    /// for `t` in `[t_prev(), t()]`; outside it the interpolant is
    /// extrapolated) into `out`, which should have length [`Integrator::dim`]
    /// (only the common prefix is written otherwise).
    fn dense_output(&self, t: f64, out: &mut [f64]);

    /// Accumulated statistics.
    fn stats(&self) -> Stats;

    /// Replaces the current state (the end of the last accepted step) by
    /// `y` — its projection onto a constraint manifold — and re-evaluates
    /// what the method keeps of `f(t, y)` there, so the next step starts from
    /// it. Methods whose dense output ends in `(y, f)` (ROS34PW2, Kutta–Merson)
    /// then interpolate to the projected state; Dormand–Prince keeps the
    /// interpolant of the step as taken.
    fn replace_state<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, y: &[f64]) -> Result<(), IntegrationError>;

    /// Integrates from `(t0, y)` to `t_end` with event location; see
    /// [`crate::integrate::solve`]. On return `y` holds the state at the
    /// stopping time.
    fn solve<S, O>(
        &mut self,
        sys: &mut S,
        t0: f64,
        y: &mut [f64],
        t_end: f64,
        events: &mut [Event<'_, S>],
        observer: &mut O,
    ) -> Result<StopReason, IntegrationError>
    where
        Self: Sized,
        S: OdeSystem + ?Sized,
        O: Observer + ?Sized,
    {
        solve(self, sys, t0, y, t_end, events, observer)
    }
}
