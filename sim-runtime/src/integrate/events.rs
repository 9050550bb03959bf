//! Event detection and location, and the common driver [`solve`] that runs
//! any [`Integrator`] with events and an observer.
//!
//! Events are what make a golf-swing simulation piecewise: club–ball
//! impact, muscle switching times, the release of a wrist or shoulder lock.
//! Each is described by a scalar function `g(t, y)` whose sign change marks
//! the event. After every accepted step the driver compares the sign of
//! every `g` at the step's start and end (the end value is taken from the
//! accepted state, i.e. the dense output at the step end), locates each
//! crossing on the method's dense output with an Illinois (modified regula
//! falsi) bracketing iteration safeguarded by bisection, and stops at the
//! earliest terminal event so that the caller can change the model and
//! restart cleanly from the returned state.

use super::integrator::Integrator;
use super::system::{IntegrationError, OdeSystem, check_times};

/// Default time tolerance of event location, in the units of `t` (seconds).
pub const DEFAULT_EVENT_TOLERANCE: f64 = 1e-12;

/// Which sign changes of an event function trigger the event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// `g` goes from negative to non-negative.
    Rising,
    /// `g` goes from positive to non-positive.
    Falling,
    /// Either of the above.
    Either,
}

impl Direction {
    /// Whether the change from `g0` (start of step) to `g1` (end of step)
    /// is a crossing in this direction. A start value of exactly zero never
    /// triggers: an event that sits on its zero (for instance right after a
    /// restart at that event) is masked until it leaves zero.
    pub fn crossed(self, g0: f64, g1: f64) -> bool {
        let rising = g0 < 0.0 && g1 >= 0.0;
        let falling = g0 > 0.0 && g1 <= 0.0;
        match self {
            Direction::Rising => rising,
            Direction::Falling => falling,
            Direction::Either => rising || falling,
        }
    }
}

/// The boxed event function `g(sys, t, y)`.
type EventFn<'a, S> = Box<dyn FnMut(&mut S, f64, &[f64]) -> f64 + 'a>;

/// An event: a function `g(sys, t, y)`, a [`Direction`], whether it
/// terminates the integration, and the time tolerance of its location.
///
/// The function receives the system so that it can use model kinematics
/// (club-head position, joint angles); it must not change the dynamics.
/// It should be continuous in `t` along the solution. A non-finite value is
/// an error ([`IntegrationError::NonFiniteEvent`]).
pub struct Event<'a, S: ?Sized> {
    g: EventFn<'a, S>,
    /// Which sign changes trigger the event (default [`Direction::Either`]).
    pub direction: Direction,
    /// Whether the integration stops at the event (default `true`).
    /// Non-terminal events are reported to [`Observer::on_event`] and the
    /// integration continues without restart.
    pub terminal: bool,
    /// Time tolerance of the location (default
    /// [`DEFAULT_EVENT_TOLERANCE`] = 1e-12): the reported time is within this
    /// distance of a zero of `g` along the dense output, on the side where
    /// `g` already has its new sign.
    pub tolerance: f64,
}

impl<'a, S: ?Sized> Event<'a, S> {
    /// A terminal event in either direction with the default tolerance.
    pub fn new(g: impl FnMut(&mut S, f64, &[f64]) -> f64 + 'a) -> Self {
        Self {
            g: Box::new(g),
            direction: Direction::Either,
            terminal: true,
            tolerance: DEFAULT_EVENT_TOLERANCE,
        }
    }

    /// Sets the direction.
    pub fn with_direction(mut self, direction: Direction) -> Self {
        self.direction = direction;
        self
    }

    /// Sets whether the event terminates the integration.
    pub fn with_terminal(mut self, terminal: bool) -> Self {
        self.terminal = terminal;
        self
    }

    /// Sets the time tolerance of the location.
    pub fn with_tolerance(mut self, tolerance: f64) -> Self {
        self.tolerance = tolerance;
        self
    }

    /// Evaluates the event function.
    pub fn eval(&mut self, sys: &mut S, t: f64, y: &[f64]) -> f64 {
        (self.g)(sys, t, y)
    }
}

/// Receives the solution as it is computed.
pub trait Observer {
    /// Called with the initial state, after every accepted step, and with
    /// the state at a terminal event (instead of the end of the step that
    /// contained it).
    fn on_step(&mut self, t: f64, y: &[f64]);

    /// Called for every event located (terminal or not), in time order,
    /// with the interpolated state at the event time. The default does
    /// nothing.
    fn on_event(&mut self, _index: usize, _t: f64, _y: &[f64]) {}
}

impl<F: FnMut(f64, &[f64])> Observer for F {
    fn on_step(&mut self, t: f64, y: &[f64]) {
        self(t, y)
    }
}

/// An observer that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;

impl Observer for NoObserver {
    fn on_step(&mut self, _t: f64, _y: &[f64]) {}
}

/// Why [`solve`] returned successfully.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopReason {
    /// The end time was reached; the state is at `t_end` exactly.
    Reached,
    /// The terminal event `index` fired at time `t`; the state is the dense
    /// output at `t`.
    Event {
        /// Index of the event in the slice passed to [`solve`].
        index: usize,
        /// Located event time.
        t: f64,
    },
}

/// Maximum number of root-finding iterations per event and step.
const MAX_ROOT_ITERS: usize = 200;

/// Integrates `sys` from `(t0, y)` towards `t_end` with `integrator`,
/// locating `events` on the dense output.
///
/// * `y` holds the initial state on entry and the final state on return: at
///   `t_end` for [`StopReason::Reached`], at the event time for
///   [`StopReason::Event`]. On error it holds the last accepted state.
/// * The integrator is (re)started with [`Integrator::start`], so each call
///   is a clean restart; to continue after a terminal event, change the
///   model or the state as needed and call `solve` again from the returned
///   time and state. The event that fired sits near its zero there; it
///   cannot fire again immediately because the returned state lies on the
///   side of the zero where `g` already has its new sign (or exactly on the
///   zero, which masks the event until `g` leaves zero).
///   For impact-like events whose handler reverses a velocity, either use a
///   directional event or project the state onto the surface (`g = 0`
///   exactly); otherwise a state returned a hair past the surface followed
///   by a reversed velocity crosses it again, legitimately, at once.
/// * `observer` sees the initial state, each accepted step, and the events.
///
/// Detection compares signs at step ends only, so two crossings of the same
/// function inside one step cancel and go unnoticed; limit the maximum step
/// if events can be that close. Buffers for the event values are allocated
/// once per call, before the step loop.
pub fn solve<I, S, O>(
    integrator: &mut I,
    sys: &mut S,
    t0: f64,
    y: &mut [f64],
    t_end: f64,
    events: &mut [Event<'_, S>],
    observer: &mut O,
) -> Result<StopReason, IntegrationError>
where
    I: Integrator,
    S: OdeSystem + ?Sized,
    O: Observer + ?Sized,
{
    let n = integrator.dim();
    if y.len() != n {
        return Err(IntegrationError::DimensionMismatch {
            expected: n,
            got: y.len(),
        });
    }
    check_times(t0, t_end)?;
    for ev in events.iter() {
        if ev.tolerance.is_nan() || ev.tolerance <= 0.0 {
            return Err(IntegrationError::InvalidArgument(
                "event tolerance must be positive",
            ));
        }
    }
    integrator.start(sys, t0, y, t_end)?;

    let m = events.len();
    let mut g_prev = vec![0.0; m];
    let mut g_new = vec![0.0; m];
    let mut ybuf = vec![0.0; n];
    let projects = sys.projects();
    let mut yproj = if projects { vec![0.0; n] } else { Vec::new() };
    let mut found: Vec<(f64, usize)> = Vec::with_capacity(m);
    for (i, ev) in events.iter_mut().enumerate() {
        g_prev[i] = eval_event(ev, i, sys, t0, y)?;
    }
    observer.on_step(t0, y);
    let forward = t_end >= t0;

    while integrator.t() != t_end {
        if let Err(e) = integrator.step(sys) {
            y.copy_from_slice(integrator.y());
            return Err(e);
        }
        if projects {
            yproj.copy_from_slice(integrator.y());
            let t = integrator.t();
            let moved = sys.project(t, &mut yproj).map_err(|source| IntegrationError::Rhs { t, source });
            match moved {
                Ok(true) => integrator.replace_state(sys, &yproj)?,
                Ok(false) => {}
                Err(e) => {
                    y.copy_from_slice(integrator.y());
                    return Err(e);
                }
            }
        }
        let ta = integrator.t_prev();
        let tb = integrator.t();
        found.clear();
        for (i, ev) in events.iter_mut().enumerate() {
            let gb = eval_event(ev, i, sys, tb, integrator.y())?;
            g_new[i] = gb;
            if ev.direction.crossed(g_prev[i], gb) {
                let tr = locate_root(ta, g_prev[i], tb, gb, ev.tolerance, |t| {
                    integrator.dense_output(t, &mut ybuf);
                    eval_event(ev, i, sys, t, &ybuf)
                });
                match tr {
                    Ok(tr) => found.push((tr, i)),
                    Err(e) => {
                        y.copy_from_slice(integrator.y());
                        return Err(e);
                    }
                }
            }
        }
        if !found.is_empty() {
            found.sort_unstable_by(|a, b| {
                let ord = a.0.total_cmp(&b.0);
                let ord = if forward { ord } else { ord.reverse() };
                ord.then(a.1.cmp(&b.1))
            });
            for &(te, i) in found.iter() {
                if te == tb {
                    ybuf.copy_from_slice(integrator.y());
                } else {
                    integrator.dense_output(te, &mut ybuf);
                }
                observer.on_event(i, te, &ybuf);
                if events[i].terminal {
                    y.copy_from_slice(&ybuf);
                    observer.on_step(te, y);
                    return Ok(StopReason::Event { index: i, t: te });
                }
            }
        }
        observer.on_step(tb, integrator.y());
        std::mem::swap(&mut g_prev, &mut g_new);
    }
    y.copy_from_slice(integrator.y());
    Ok(StopReason::Reached)
}

fn eval_event<S: OdeSystem + ?Sized>(
    ev: &mut Event<'_, S>,
    index: usize,
    sys: &mut S,
    t: f64,
    y: &[f64],
) -> Result<f64, IntegrationError> {
    let g = ev.eval(sys, t, y);
    if g.is_finite() {
        Ok(g)
    } else {
        Err(IntegrationError::NonFiniteEvent { index, t })
    }
}

/// Locates a zero of `g` in the bracket `[ta, tb]` (either order), where
/// `g(ta) = ga` is non-zero and `g(tb) = gb` has the opposite sign or is
/// zero; `solve` passes `g` along the dense output. Illinois iteration:
/// regula falsi, halving the retained end's value when the same end is kept
/// twice in a row; a trial point closer than `tol/2` to an end is moved to
/// `tol/2` inside, so that the last iterate steps over the root; a bisection
/// is forced when the bracket has not halved in three iterations (at worst
/// about four evaluations per halving, at a multiple zero or a kink), or
/// when the trial point rounds onto an end (a `tol` below the spacing of
/// doubles, where the search ends at adjacent doubles). Returns the end of
/// the final bracket on the `gb` side, which is within `tol` of the zero.
fn locate_root<E>(
    ta: f64,
    ga: f64,
    tb: f64,
    gb: f64,
    tol: f64,
    mut g: impl FnMut(f64) -> Result<f64, E>,
) -> Result<f64, E> {
    if gb == 0.0 {
        return Ok(tb);
    }
    let (mut a, mut fa, mut b, mut fb) = (ta, ga, tb, gb);
    let mut side = 0i8;
    let mut ref_width = (b - a).abs();
    let mut since_halving = 0usize;
    for _ in 0..MAX_ROOT_ITERS {
        let width = (b - a).abs();
        if width <= tol {
            break;
        }
        if width <= 0.5 * ref_width {
            ref_width = width;
            since_halving = 0;
        } else {
            since_halving += 1;
        }
        let mut t = if since_halving >= 3 {
            since_halving = 0;
            ref_width = width;
            0.5 * (a + b)
        } else {
            b - fb * (b - a) / (fb - fa)
        };
        let (lo, hi) = (a.min(b), a.max(b));
        let margin = 0.5 * tol;
        if !t.is_finite() {
            t = 0.5 * (a + b);
        }
        t = t.clamp(lo + margin, hi - margin);
        if t == a || t == b {
            // The trial point rounds onto an end (a tolerance below the
            // spacing of doubles): bisect instead, until the ends are
            // adjacent doubles.
            t = 0.5 * (a + b);
            if t == a || t == b {
                break;
            }
        }
        let gt = g(t)?;
        if gt == 0.0 {
            return Ok(t);
        }
        if (gt > 0.0) == (fb > 0.0) {
            b = t;
            fb = gt;
            if side == 1 {
                fa *= 0.5;
            }
            side = 1;
        } else {
            a = t;
            fa = gt;
            if side == -1 {
                fb *= 0.5;
            }
            side = -1;
        }
    }
    Ok(b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::system::RhsError;
    use crate::integrate::{
        DormandPrince54, DormandPrinceOptions, KuttaMerson, Ros34Pw2, Ros34Pw2Options,
    };

    /// Free fall y'' = -g: state (height, velocity).
    struct Ball {
        g: f64,
    }
    impl OdeSystem for Ball {
        fn dim(&self) -> usize {
            2
        }
        fn rhs(&mut self, _t: f64, y: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
            d[0] = y[1];
            d[1] = -self.g;
            Ok(())
        }
    }

    /// Harmonic oscillator x'' = -x.
    struct Osc;
    impl OdeSystem for Osc {
        fn dim(&self) -> usize {
            2
        }
        fn rhs(&mut self, _t: f64, y: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
            d[0] = y[1];
            d[1] = -y[0];
            Ok(())
        }
    }

    fn ball_drop<I: Integrator>(integ: &mut I, name: &str) {
        let (g, h) = (9.81, 10.0);
        let mut sys = Ball { g };
        let mut y = [h, 0.0];
        let mut events =
            [Event::new(|_: &mut Ball, _t, y: &[f64]| y[0]).with_direction(Direction::Falling)];
        let r = solve(
            integ,
            &mut sys,
            0.0,
            &mut y,
            5.0,
            &mut events,
            &mut NoObserver,
        )
        .unwrap();
        let exact = (2.0 * h / g).sqrt();
        match r {
            StopReason::Event { index, t } => {
                assert_eq!(index, 0);
                assert!(
                    (t - exact).abs() < 1e-10,
                    "{name}: t = {t}, exact = {exact}"
                );
                assert!(y[0] <= 1e-9 && y[0] > -1e-9, "{name}: height {}", y[0]);
                assert!((y[1] + g * exact).abs() < 1e-8, "{name}: velocity {}", y[1]);
            }
            other => panic!("{name}: {other:?}"),
        }
    }

    #[test]
    fn falling_ball_all_methods() {
        ball_drop(
            &mut DormandPrince54::new(2, DormandPrinceOptions::default()),
            "dopri5",
        );
        ball_drop(
            &mut Ros34Pw2::new(2, Ros34Pw2Options::default()),
            "ros34pw2",
        );
        ball_drop(&mut KuttaMerson::new(2, 0.1, 1e-8, 1e-8), "kutta-merson");
    }

    /// Bouncing ball with restitution: restart after every impact.
    fn bounces<I: Integrator>(integ: &mut I) -> Vec<f64> {
        let (g, e) = (9.81, 0.8);
        let mut sys = Ball { g };
        let mut y = [1.0, 0.0];
        let mut t = 0.0;
        let mut times = Vec::new();
        let mut events =
            [Event::new(|_: &mut Ball, _t, y: &[f64]| y[0]).with_direction(Direction::Falling)];
        for _ in 0..5 {
            match solve(
                integ,
                &mut sys,
                t,
                &mut y,
                10.0,
                &mut events,
                &mut NoObserver,
            )
            .unwrap()
            {
                StopReason::Event { t: te, .. } => {
                    times.push(te);
                    t = te;
                    y[0] = 0.0;
                    y[1] *= -e;
                }
                StopReason::Reached => break,
            }
        }
        times
    }

    #[test]
    fn bouncing_ball_restarts_cleanly() {
        let (g, e) = (9.81f64, 0.8f64);
        let mut exact = vec![(2.0 / g).sqrt()];
        let mut v = (2.0 * g).sqrt();
        for _ in 1..5 {
            v *= e;
            let last = *exact.last().unwrap();
            exact.push(last + 2.0 * v / g);
        }
        let dp = bounces(&mut DormandPrince54::new(
            2,
            DormandPrinceOptions::default(),
        ));
        let ros = bounces(&mut Ros34Pw2::new(2, Ros34Pw2Options::default()));
        let km = bounces(&mut KuttaMerson::new(2, 0.05, 1e-9, 1e-9));
        for times in [dp, ros, km] {
            assert_eq!(times.len(), 5);
            for (a, b) in times.iter().zip(&exact) {
                assert!((a - b).abs() < 1e-9, "{a} vs {b}");
            }
        }
    }

    /// Where `integ` puts the rising zero of x = cos t (at 3π/2).
    fn rising_zero_of_cosine<I: Integrator>(integ: &mut I) -> f64 {
        let mut y = [1.0, 0.0];
        let mut events = [Event::new(|_: &mut Osc, _t, y: &[f64]| y[0]).with_direction(Direction::Rising)];
        let r = solve(integ, &mut Osc, 0.0, &mut y, 10.0, &mut events, &mut NoObserver).unwrap();
        let StopReason::Event { t, .. } = r else { panic!("{r:?}") };
        t
    }

    #[test]
    fn event_times_converge_with_tolerance() {
        // Error bound per method, as a multiple of the tolerance; the
        // falling zero at pi/2 is passed over.
        let methods: [(&str, f64, fn(f64) -> f64); 3] = [
            ("dopri5", 10.0, |tol| {
                rising_zero_of_cosine(&mut DormandPrince54::new(2, DormandPrinceOptions { rtol: tol, atol: tol, ..Default::default() }))
            }),
            ("ros34pw2", 100.0, |tol| rising_zero_of_cosine(&mut Ros34Pw2::new(2, Ros34Pw2Options { rtol: tol, atol: tol, ..Default::default() }))),
            ("kutta-merson", 100.0, |tol| rising_zero_of_cosine(&mut KuttaMerson::new(2, 1.0, tol, tol))),
        ];
        for (name, bound, zero) in methods {
            let mut prev_err = f64::INFINITY;
            for tol in [1e-4, 1e-6, 1e-8, 1e-10] {
                let err = (zero(tol) - 1.5 * std::f64::consts::PI).abs();
                assert!(err < bound * tol, "{name}, tol {tol}: err {err}");
                // DOPRI5 reaches the event tolerance before the last step.
                assert!(err < prev_err || (name == "dopri5" && err < 1e-11), "{name}, tol {tol}: err {err} prev {prev_err}");
                prev_err = err;
            }
        }
    }

    #[test]
    fn non_terminal_events_are_reported_in_order() {
        struct Rec {
            steps: usize,
            events: Vec<(usize, f64)>,
            last_t: f64,
        }
        impl Observer for Rec {
            fn on_step(&mut self, t: f64, _y: &[f64]) {
                assert!(t >= self.last_t);
                self.last_t = t;
                self.steps += 1;
            }
            fn on_event(&mut self, index: usize, t: f64, y: &[f64]) {
                assert!(y[0].abs() < 1e-6 || (y[1] - 0.5).abs() < 1e-6);
                self.events.push((index, t));
            }
        }
        let mut integ = DormandPrince54::new(
            2,
            DormandPrinceOptions {
                rtol: 1e-10,
                atol: 1e-10,
                ..Default::default()
            },
        );
        let mut y = [1.0, 0.0];
        let mut rec = Rec {
            steps: 0,
            events: vec![],
            last_t: f64::NEG_INFINITY,
        };
        let mut events = [
            Event::new(|_: &mut Osc, _t, y: &[f64]| y[0]).with_terminal(false),
            // velocity -sin t reaches 0.5 (rising) at t = 7pi/6: terminal.
            Event::new(|_: &mut Osc, _t, y: &[f64]| y[1] - 0.5).with_direction(Direction::Rising),
        ];
        let r = solve(
            &mut integ,
            &mut Osc,
            0.0,
            &mut y,
            20.0,
            &mut events,
            &mut rec,
        )
        .unwrap();
        let pi = std::f64::consts::PI;
        let StopReason::Event { index, t } = r else {
            panic!()
        };
        assert_eq!(index, 1);
        assert!((t - 7.0 * pi / 6.0).abs() < 1e-9);
        assert_eq!(rec.events.len(), 2);
        assert_eq!(rec.events[0].0, 0);
        assert!((rec.events[0].1 - pi / 2.0).abs() < 1e-9);
        assert_eq!(rec.events[1], (1, t));
        assert!(rec.steps > 3);
    }

    #[test]
    fn backward_integration_with_event() {
        let mut integ = DormandPrince54::new(
            2,
            DormandPrinceOptions {
                rtol: 1e-10,
                atol: 1e-10,
                ..Default::default()
            },
        );
        // from t = 0 backwards, x = cos t crosses zero at -pi/2.
        let mut y = [1.0, 0.0];
        let mut events = [Event::new(|_: &mut Osc, _t, y: &[f64]| y[0])];
        let r = solve(
            &mut integ,
            &mut Osc,
            0.0,
            &mut y,
            -5.0,
            &mut events,
            &mut NoObserver,
        )
        .unwrap();
        let StopReason::Event { t, .. } = r else {
            panic!()
        };
        assert!((t + std::f64::consts::FRAC_PI_2).abs() < 1e-9, "{t}");
    }

    #[test]
    fn non_finite_event_is_an_error() {
        let mut integ = DormandPrince54::new(2, DormandPrinceOptions::default());
        let mut y = [1.0, 0.0];
        let mut events = [Event::new(
            |_: &mut Osc, t, _y: &[f64]| if t > 1.0 { f64::NAN } else { 1.0 },
        )];
        let r = solve(
            &mut integ,
            &mut Osc,
            0.0,
            &mut y,
            5.0,
            &mut events,
            &mut NoObserver,
        );
        assert!(matches!(
            r,
            Err(IntegrationError::NonFiniteEvent { index: 0, .. })
        ));
    }

    #[test]
    fn event_at_start_is_masked() {
        // g = x starts at exactly zero: must not fire at t0, fires later.
        let mut integ = Ros34Pw2::new(2, Ros34Pw2Options::default());
        let mut y = [0.0, 1.0]; // x = sin t
        let mut events = [Event::new(|_: &mut Osc, _t, y: &[f64]| y[0])];
        let r = solve(
            &mut integ,
            &mut Osc,
            0.0,
            &mut y,
            5.0,
            &mut events,
            &mut NoObserver,
        )
        .unwrap();
        let StopReason::Event { t, .. } = r else {
            panic!()
        };
        assert!((t - std::f64::consts::PI).abs() < 1e-4, "{t}");
    }

    /// The located time is within the tolerance of the zero of g along the
    /// dense output (found here by bisection to 1e-15), on the new-sign side.
    fn location_accuracy<I: Integrator>(integ: &mut I, name: &str) {
        let mut y = [1.0, 0.0];
        let g = |y: &[f64]| y[0] - 0.3 * y[1] - 0.2;
        let mut events = [Event::new(move |_: &mut Osc, _t, y: &[f64]| g(y))];
        let r = solve(
            integ,
            &mut Osc,
            0.0,
            &mut y,
            10.0,
            &mut events,
            &mut NoObserver,
        )
        .unwrap();
        let StopReason::Event { t, .. } = r else {
            panic!("{name}")
        };
        let mut out = [0.0; 2];
        let (mut a, mut b) = (integ.t_prev(), integ.t());
        let ga = {
            integ.dense_output(a, &mut out);
            g(&out)
        };
        while b - a > 1e-15 {
            let m = 0.5 * (a + b);
            integ.dense_output(m, &mut out);
            if (g(&out) > 0.0) == (ga > 0.0) {
                a = m;
            } else {
                b = m;
            }
        }
        assert!((t - b).abs() <= 1e-12, "{name}: {t} vs {b}");
        integ.dense_output(t, &mut out);
        assert!(
            g(&out) <= 0.0 && ga > 0.0,
            "{name}: not on the post-crossing side"
        );
        assert!((y[0] - out[0]).abs() < 1e-15 && (y[1] - out[1]).abs() < 1e-15);
    }

    #[test]
    fn location_to_1e12_on_dense_output() {
        location_accuracy(
            &mut DormandPrince54::new(2, DormandPrinceOptions::default()),
            "dopri5",
        );
        location_accuracy(
            &mut Ros34Pw2::new(2, Ros34Pw2Options::default()),
            "ros34pw2",
        );
        location_accuracy(&mut KuttaMerson::new(2, 0.5, 1e-7, 1e-7), "kutta-merson");
    }

    /// After a terminal event, continuing with the same integrator gives
    /// bitwise the same result as a fresh integrator started from the event
    /// state: no hidden state survives a restart.
    #[test]
    fn restart_has_no_hidden_state() {
        fn check<I: Integrator>(mut make: impl FnMut() -> I) {
            let mut a = make();
            let mut y = [1.0, 0.0];
            let mut events = [Event::new(|_: &mut Osc, _t, y: &[f64]| y[0])];
            let StopReason::Event { t, .. } = solve(
                &mut a,
                &mut Osc,
                0.0,
                &mut y,
                10.0,
                &mut events,
                &mut NoObserver,
            )
            .unwrap() else {
                panic!()
            };
            let mut y2 = y;
            let mut none: [Event<'_, Osc>; 0] = [];
            solve(
                &mut a,
                &mut Osc,
                t,
                &mut y,
                10.0,
                &mut none,
                &mut NoObserver,
            )
            .unwrap();
            let mut b = make();
            solve(
                &mut b,
                &mut Osc,
                t,
                &mut y2,
                10.0,
                &mut none,
                &mut NoObserver,
            )
            .unwrap();
            assert_eq!(y, y2);
        }
        check(|| DormandPrince54::new(2, DormandPrinceOptions::default()));
        check(|| Ros34Pw2::new(2, Ros34Pw2Options::default()));
    }

    #[test]
    fn crossing_rules() {
        assert!(Direction::Rising.crossed(-1.0, 0.0));
        assert!(!Direction::Rising.crossed(1.0, -1.0));
        assert!(Direction::Falling.crossed(1.0, -1.0));
        assert!(Direction::Either.crossed(1.0, -1.0));
        assert!(!Direction::Either.crossed(0.0, -1.0));
        assert!(!Direction::Either.crossed(1.0, 2.0));
    }

    /// The point `locate_root` returns for `f` on `[ta, tb]`, and how many
    /// times it evaluated `f` (the ends not counted).
    fn root_of(ta: f64, tb: f64, tol: f64, f: &dyn Fn(f64) -> f64) -> (f64, usize) {
        let mut calls = 0;
        let r = locate_root(ta, f(ta), tb, f(tb), tol, |t| {
            calls += 1;
            Ok::<f64, ()>(f(t))
        })
        .unwrap();
        (r, calls)
    }

    /// Test functions on [0, 1] with their zeros: linear, smooth simple
    /// zeros of different curvature, a steep one, a triple zero (where
    /// plain regula falsi keeps one end for ever) and a kink.
    fn root_cases() -> Vec<(&'static str, Box<dyn Fn(f64) -> f64>, f64)> {
        vec![
            ("linear", Box::new(|t| 3.0 * (t - 0.3)), 0.3),
            ("cubic", Box::new(|t: f64| t.powi(3) - 0.125), 0.5),
            ("exp", Box::new(|t: f64| t.exp() - 2.0), std::f64::consts::LN_2),
            ("cosine", Box::new(|t: f64| (3.0 * t).cos()), std::f64::consts::PI / 6.0),
            ("power10", Box::new(|t: f64| t.powi(10) - 0.5), 0.5f64.powf(0.1)),
            ("steep", Box::new(|t: f64| (50.0 * (t - 0.7)).tanh()), 0.7),
            ("triple", Box::new(|t: f64| (t - 0.2).powi(3)), 0.2),
            // A kink, slopes 1 and 1e10: Illinois alone halves the far
            // end's value ~33 times per step across and stops at its cap
            // 1e-9 away; the forced bisection gets it.
            ("kink", Box::new(|t: f64| if t < 0.3 { t - 0.3 } else { 1e10 * (t - 0.3) }), 0.3),
        ]
    }

    /// Evaluations plain bisection needs to shrink `width` to `tol`.
    fn bisections(width: f64, tol: f64) -> usize {
        (width / tol).log2().ceil() as usize
    }

    #[test]
    fn root_is_within_tolerance_on_the_new_sign_side() {
        for (name, f, root) in root_cases() {
            for (ta, tb) in [(0.0, 1.0), (1.0, 0.0)] {
                for sign in [1.0, -1.0] {
                    let g = |t: f64| sign * f(t);
                    for tol in [1e-3, 1e-6, 1e-12] {
                        let (r, _) = root_of(ta, tb, tol, &g);
                        let case = format!("{name} on [{ta}, {tb}], sign {sign}, tol {tol}: {r}");
                        assert!((r - root).abs() <= tol, "{case}: error {:e}", r - root);
                        assert!(r >= 0.0 && r <= 1.0, "{case}");
                        let gr = g(r);
                        assert!(gr == 0.0 || (gr > 0.0) == (g(tb) > 0.0), "{case}: g = {gr:e}");
                    }
                }
            }
        }
    }

    #[test]
    fn illinois_converges_superlinearly_and_never_stalls() {
        let tol = 1e-12;
        let bisect = bisections(1.0, tol);
        for (name, f, _) in root_cases() {
            for (ta, tb) in [(0.0, 1.0), (1.0, 0.0)] {
                let (_, calls) = root_of(ta, tb, tol, &*f);
                // A simple zero: regula falsi with the Illinois correction
                // is superlinear, a fraction of bisection's 40 evaluations.
                // The triple zero and the kink: the forced bisection halves
                // the bracket at least every fourth evaluation (126 and 164
                // evaluations here).
                let bound = if matches!(name, "triple" | "kink") { 4 * (bisect + 2) } else { 15 };
                assert!(calls <= bound, "{name} on [{ta}, {tb}]: {calls} evaluations > {bound}");
            }
        }
        // A linear g is exact at the first regula-falsi point; one more
        // evaluation, tol/2 beyond it, closes the bracket.
        let (r, calls) = root_of(0.0, 1.0, 1e-9, &|t| 2.0 * t - 0.5);
        assert!((r - 0.25).abs() <= 1e-9 && calls <= 2, "{r} after {calls}");
    }

    #[test]
    fn root_at_the_far_end_or_below_resolution() {
        // g(tb) = 0: tb itself, without evaluating.
        let (r, calls) = root_of(0.0, 1.0, 1e-9, &|t| t - 1.0);
        assert_eq!((r, calls), (1.0, 0));
        // A tolerance below the spacing of doubles near the zero: the
        // iteration stops at adjacent doubles, long before its cap.
        let root = 1.5f64.sqrt();
        let (r, calls) = root_of(1.0, 2.0, 1e-300, &|t| t * t - 1.5);
        assert!((r - root).abs() <= 4.0 * f64::EPSILON, "{r}");
        assert!(calls < 60, "{calls} evaluations");
        let (r, calls) = root_of(2.0, 1.0, 1e-300, &|t| (t - root).powi(3));
        assert!((r - root).abs() <= 1e-5, "{r}");
        assert!(calls <= 4 * 60, "{calls} evaluations");
    }

    #[test]
    fn an_error_of_g_ends_the_search() {
        let mut calls = 0;
        let r = locate_root(0.0, -1.0, 1.0, 1.0, 1e-9, |t| {
            calls += 1;
            if calls == 3 { Err(t) } else { Ok(t - 0.3) }
        });
        assert!(matches!(r, Err(t) if t > 0.0 && t < 1.0), "{r:?}");
        assert_eq!(calls, 3);
    }

    #[test]
    fn event_tolerance_must_be_positive() {
        for tol in [0.0, -1e-9, f64::NAN] {
            let mut integ = DormandPrince54::new(2, DormandPrinceOptions::default());
            let mut y = [1.0, 0.0];
            let mut events = [Event::new(|_: &mut Osc, _t, y: &[f64]| y[0]).with_tolerance(tol)];
            let r = solve(&mut integ, &mut Osc, 0.0, &mut y, 5.0, &mut events, &mut NoObserver);
            assert!(matches!(r, Err(IntegrationError::InvalidArgument(_))), "{tol}: {r:?}");
            assert_eq!(y, [1.0, 0.0], "nothing integrated");
        }
    }

    #[test]
    fn events_in_one_step_are_taken_in_the_direction_of_time() {
        // Two zeros 1e-9 apart, inside one step whichever way time runs:
        // the first one reached is reported first and, terminal, stops.
        struct Rec(Vec<(usize, f64)>);
        impl Observer for Rec {
            fn on_step(&mut self, _t: f64, _y: &[f64]) {}
            fn on_event(&mut self, index: usize, t: f64, _y: &[f64]) {
                self.0.push((index, t));
            }
        }
        for (t_end, near, far) in [(5.0, 1.0, 1.0 + 1e-9), (-5.0, -1.0, -1.0 - 1e-9)] {
            for terminal in [false, true] {
                let mut integ = DormandPrince54::new(2, DormandPrinceOptions::default());
                let mut y = [1.0, 0.0];
                let mut events = [
                    Event::new(move |_: &mut Osc, t, _y: &[f64]| t - far).with_terminal(terminal),
                    Event::new(move |_: &mut Osc, t, _y: &[f64]| t - near).with_terminal(terminal),
                ];
                let mut rec = Rec(vec![]);
                let r = solve(&mut integ, &mut Osc, 0.0, &mut y, t_end, &mut events, &mut rec)
                    .unwrap();
                let case = format!("to {t_end}, terminal {terminal}: {:?}", rec.0);
                assert_eq!(rec.0[0].0, 1, "{case}");
                assert!((rec.0[0].1 - near).abs() < 1e-12, "{case}");
                if terminal {
                    assert_eq!(rec.0.len(), 1, "{case}");
                    assert!(matches!(r, StopReason::Event { index: 1, .. }), "{case}");
                } else {
                    assert_eq!(rec.0.len(), 2, "{case}");
                    assert_eq!(rec.0[1].0, 0, "{case}");
                    assert_eq!(r, StopReason::Reached, "{case}");
                }
            }
        }
    }

    #[test]
    fn each_integrator_continues_from_the_projected_state() {
        // The oscillator kept on its invariant circle x² + v² = 1 after
        // every step; at loose tolerances the integrators alone drift off
        // it (ROS34PW2 damps, Dormand–Prince and Kutta–Merson too).
        struct Circle {
            projections: usize,
        }
        impl OdeSystem for Circle {
            fn dim(&self) -> usize {
                2
            }
            fn rhs(&mut self, t: f64, y: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
                Osc.rhs(t, y, d)
            }
            fn projects(&self) -> bool {
                true
            }
            fn project(&mut self, _t: f64, y: &mut [f64]) -> Result<bool, RhsError> {
                let r = y[0].hypot(y[1]);
                y[0] /= r;
                y[1] /= r;
                self.projections += 1;
                Ok(r != 1.0)
            }
        }
        fn check<I: Integrator>(integ: &mut I, name: &str) {
            for projected in [false, true] {
                let mut sys = Circle { projections: 0 };
                let mut y = [1.0, 0.0];
                let mut worst: f64 = 0.0;
                let mut obs = |_t: f64, y: &[f64]| worst = worst.max((y[0].hypot(y[1]) - 1.0).abs());
                if projected {
                    solve(integ, &mut sys, 0.0, &mut y, 50.0, &mut [], &mut obs).unwrap();
                    assert!(worst < 1e-15, "{name}: off the circle by {worst:e}");
                    assert!(sys.projections > 10, "{name}");
                    let r = y[0].hypot(y[1]);
                    assert!((r - 1.0).abs() < 1e-15, "{name}: {r}");
                    // Projection fixes the radius, not the phase.
                    assert!((y[0] - 50f64.cos()).abs() < 0.1, "{name}: {y:?}");
                } else {
                    // The same equations without projecting.
                    solve(integ, &mut Osc, 0.0, &mut y, 50.0, &mut [], &mut obs).unwrap();
                    assert!(worst > 1e-6, "{name}: drift {worst:e} too small to tell");
                }
            }
        }
        let loose = DormandPrinceOptions { rtol: 1e-4, atol: 1e-4, ..Default::default() };
        check(&mut DormandPrince54::new(2, loose), "dopri5");
        check(&mut Ros34Pw2::new(2, Ros34Pw2Options { rtol: 1e-4, atol: 1e-4, ..Default::default() }), "ros34pw2");
        check(&mut KuttaMerson::new(2, 0.5, 1e-2, 1e-2), "kutta-merson");
    }
}
