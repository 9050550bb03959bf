//! Integrators for the equations of motion `dy/dt = f(t, y)` of a model
//! (state = coordinates then speeds), with dense output and event location.
//!
//! Three methods are provided, all usable through the common [`Integrator`]
//! interface and the event-locating driver [`solve`]:
//!
//! * [`KuttaMerson`] — a bit-for-bit reproduction of Autolev's `KUTTA`
//!   subroutine used by the thesis (print-interval calls, persistent step,
//!   halving/doubling), to reproduce published results;
//! * [`DormandPrince54`] — the Dormand–Prince 5(4) pair with FSAL, Hairer's
//!   4th-order dense output and DOPRI5's PI step control, for non-stiff
//!   phases;
//! * [`Ros34Pw2`] — the L-stable Rosenbrock-W method ROS34PW2 (order 3(2))
//!   with a reused analytic or finite-difference Jacobian, for the stiff
//!   shaft-damper models, whose step is limited by accuracy rather than by
//!   the ~1e5 1/s damper eigenvalues.
//!
//! Events ([`Event`]) are functions `g(t, y)` whose sign change marks
//! club–ball impact, muscle switching or a lock release; [`solve`] locates
//! them on the dense output (Illinois bracketing, 1e-12 s by default), stops
//! at the earliest terminal one, and the caller restarts from the returned
//! state. The step loops never allocate: each integrator preallocates its
//! workspace for a fixed dimension.
//!
//! ```
//! use sim_runtime::integrate::{
//!     Direction, DormandPrince54, DormandPrinceOptions, Event, FnSystem, Integrator,
//!     NoObserver, StopReason,
//! };
//! // A falling ball y'' = -g released from 10 m; stop when it reaches the ground.
//! let mut ball = FnSystem::new(2, |_t, y: &[f64], d: &mut [f64]| {
//!     d[0] = y[1];
//!     d[1] = -9.81;
//! });
//! let mut integ = DormandPrince54::new(2, DormandPrinceOptions::default());
//! let mut events = [Event::new(|_: &mut _, _t, y: &[f64]| y[0]).with_direction(Direction::Falling)];
//! let mut y = [10.0, 0.0];
//! let stop = integ.solve(&mut ball, 0.0, &mut y, 5.0, &mut events, &mut NoObserver).unwrap();
//! let StopReason::Event { t, .. } = stop else { unreachable!() };
//! assert!((t - (2.0 * 10.0 / 9.81f64).sqrt()).abs() < 1e-10);
//! ```

mod control;
mod dopri5;
mod events;
mod hermite;
mod integrator;
mod iteration;
mod kutta_merson;
mod lu;
mod ros34pw2;
mod system;
#[cfg(test)]
mod test_problems;

pub use dopri5::{DormandPrince54, DormandPrinceOptions};
pub use events::{
    DEFAULT_EVENT_TOLERANCE, Direction, Event, NoObserver, Observer, StopReason, solve,
};
pub use integrator::Integrator;
pub use kutta_merson::{KuttaMerson, KuttaMode};
pub use ros34pw2::{Ros34Pw2, Ros34Pw2Options};
pub use system::{FnSystem, IntegrationError, OdeSystem, Quantity, RhsError, Stats};
