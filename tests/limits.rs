//! Joint limits: a one-sided spring (and damper) beyond a bound, checked
//! against the closed form of a pendulum falling onto a stop — its
//! generalized force, its energy in `pe()` and its damping in `power()`, the
//! bounds in the auxiliary values, energy through an undamped contact, loss
//! only while a damped stop is engaged, the integration restarting at the
//! bound — and the checker's located errors for bad limits.

use codegen::Interpreter;
use gsim_system::{Scratch, System};
use gsim_tests::*;
use sim_runtime::drive::{EVENT_TOLERANCE, Method};
use sim_runtime::simulate::{SimulateOptions, Simulation, simulate};
use std::path::Path;

/// A rod pivoted at O, horizontal at Q = 0, falling under gravity toward a
/// stop at LO (and one at HI above).
const PEND: &str = "newtonian N
bodies A
points O
constants M = 1.2 kg, L = 0.5 m, G = 9.81 m/s^2
constants K = 400 N*m/rad, C = 0 N*m*s/rad, LO = -60 deg, HI = 30 deg
coordinates Q = 0 deg
speeds U
mass A = M
inertia A, 0 kg*m^2, M*L^2/12, M*L^2/12
simprot(N, A, 3, Q)
Q' = U
P_O_AO> = L/2*A1>
gravity(-G*N2>)
output KE = ke(), PE = pe(), POWER = power()
";

const STOP: &str = "limit STOP(coordinate = Q, lower = LO, upper = HI, stiffness = K, damping = C)\n";

/// The pendulum's constants.
#[derive(Clone, Copy)]
struct Pend {
    m: f64,
    l: f64,
    g: f64,
    k: f64,
    c: f64,
    lo: f64,
    hi: f64,
}

const P: Pend = Pend { m: 1.2, l: 0.5, g: 9.81, k: 400.0, c: 0.0, lo: -60.0 * std::f64::consts::PI / 180.0, hi: 30.0 * std::f64::consts::PI / 180.0 };

impl Pend {
    /// Moment of inertia about the pivot.
    fn inertia(&self) -> f64 {
        self.m * self.l * self.l / 3.0
    }

    /// The stop's generalized force at `(q, u)`.
    fn stop_force(&self, q: f64, u: f64) -> f64 {
        if q > self.hi {
            -self.k * (q - self.hi) - self.c * u
        } else if q < self.lo {
            self.k * (self.lo - q) - self.c * u
        } else {
            0.0
        }
    }

    fn udot(&self, q: f64, u: f64) -> f64 {
        (-self.m * self.g * self.l / 2.0 * q.cos() + self.stop_force(q, u)) / self.inertia()
    }

    /// Gravity relative to the pivot plus the stop's spring.
    fn pe(&self, q: f64) -> f64 {
        let d = (q - self.hi).max(0.0) + (self.lo - q).max(0.0);
        self.m * self.g * self.l / 2.0 * q.sin() + 0.5 * self.k * d * d
    }

    fn ke(&self, u: f64) -> f64 {
        0.5 * self.inertia() * u * u
    }

    /// `power()`: the stop's damping while engaged.
    fn power(&self, q: f64, u: f64) -> f64 {
        if q > self.hi || q < self.lo { -self.c * u * u } else { 0.0 }
    }
}

fn interp(name: &str, text: &str) -> Interpreter {
    let m = compile_text(Path::new(&format!("{name}.gmodel")), Some(text));
    Interpreter::new(&m).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn pend() -> Interpreter {
    interp("pend-stop", &format!("{PEND}{STOP}"))
}

/// `[t, q, u, constants]` with `C` set to `c`.
fn state(it: &Interpreter, q: f64, u: f64, c: f64) -> Vec<f64> {
    let info = it.info();
    let mut x = vec![0.0, q, u];
    x.extend(&info.constant_defaults);
    x[info.constants_offset() + info.constant("C").unwrap()] = c;
    x
}

#[track_caller]
fn close(what: &str, got: f64, want: f64, tol: f64) {
    let scale = 1.0f64.max(got.abs()).max(want.abs());
    assert!((got - want).abs() <= tol * scale, "{what}: got {got:.15e}, want {want:.15e} (diff {:.3e})", got - want);
}

fn output(it: &Interpreter, e: &Eval, name: &str) -> f64 {
    e.outputs[it.info().output(name).unwrap()]
}

/// Beyond either bound the stop pushes back with `-k (q - upper) - c q'`
/// (`k (lower - q) - c q'` below), inside the range not at all; its spring
/// counts in `pe()`, its damping in `power()`.
#[test]
fn stop_force_energy_and_power_are_the_closed_form() {
    let it = pend();
    let mut scratch = Scratch::for_system(&it);
    for c in [0.0, 0.8] {
        let p = Pend { c, ..P };
        for &q in &[P.hi + 0.05, P.hi + 0.3, P.hi + 1e-3, P.lo - 0.07, P.lo - 0.4, P.lo - 1e-3, 0.0, P.hi - 1e-3, P.lo + 1e-3, -0.3] {
            for &u in &[0.0, 2.0, -3.0] {
                let x = state(&it, q, u, c);
                let e = eval(&it, 0, &x);
                close(&format!("u̇ at q={q}, u={u}, c={c}"), e.udot[0], p.udot(q, u), 1e-13);
                close(&format!("PE at q={q}"), output(&it, &e, "PE"), p.pe(q), 1e-13);
                close(&format!("KE at u={u}"), output(&it, &e, "KE"), p.ke(u), 1e-13);
                close(&format!("POWER at q={q}, u={u}, c={c}"), output(&it, &e, "POWER"), p.power(q, u), 1e-13);
                let mut energy = [0.0; 2];
                it.energy(&x, &mut scratch, &mut energy);
                close("System::energy ke", energy[0], p.ke(u), 1e-13);
                close("System::energy pe", energy[1], p.pe(q), 1e-13);
            }
        }
        // Symmetric: the same penetration above and below gives opposite
        // spring forces (gravity off).
        let x_hi = state(&it, P.hi + 0.1, 0.0, c);
        let x_lo = state(&it, P.lo - 0.1, 0.0, c);
        let no_g = |mut x: Vec<f64>| {
            x[it.info().constants_offset() + it.info().constant("G").unwrap()] = 0.0;
            eval(&it, 0, &x).udot[0]
        };
        let (up, down) = (no_g(x_hi), no_g(x_lo));
        close("upper stop", up * P.inertia(), -P.k * 0.1, 1e-12);
        close("lower stop mirrors it", down, -up, 1e-12);
    }
}

/// Two limits, one bound each, declared in the other order of their
/// coordinates: their bounds are in the auxiliary values in declaration
/// order, `[lower, upper]` each, an absent bound infinite; and an absent
/// bound pushes nothing.
#[test]
fn bounds_are_in_the_auxiliary_values() {
    let text = "newtonian N
bodies A, B
points O, J
constants L = 0.5 m, M = 1 kg, G = 9.81 m/s^2
coordinates Q1, Q2
speeds U1, U2
mass A = M, B = M
inertia A, 0 kg*m^2, M*L^2/12, M*L^2/12
inertia B, 0 kg*m^2, M*L^2/12, M*L^2/12
simprot(N, A, 3, Q1)
simprot(A, B, 3, Q2)
Q1' = U1
Q2' = U2
P_O_AO> = L/2*A1>
P_O_J> = L*A1>
P_J_BO> = L/2*B1>
gravity(-G*N2>)
limit ELBOW(coordinate = Q2, upper = 150 deg, stiffness = 100 N*m/rad)
limit SHOULDER(coordinate = Q1, lower = -1.5 rad, stiffness = 100 N*m/rad, damping = 1 N*m*s/rad)
";
    let it = interp("two-limits", text);
    let info = it.info();
    assert_eq!(info.limits.iter().map(|l| (l.name.as_str(), l.coordinate)).collect::<Vec<_>>(), [("ELBOW", 1), ("SHOULDER", 0)]);
    let layout = info.aux_layout();
    assert_eq!(layout.len, layout.limit_bounds + 4);
    let mut aux = vec![0.0; layout.len];
    let mut x = vec![0.0; info.n_inputs()];
    x[info.constants_offset()..].copy_from_slice(&info.constant_defaults);
    it.aux(&x, &mut Scratch::for_system(&it), &mut aux);
    let bounds = &aux[layout.limit_bounds..];
    assert_eq!(bounds[0], f64::NEG_INFINITY);
    close("ELBOW upper", bounds[1], 150f64.to_radians(), 1e-15);
    assert_eq!(bounds[2], -1.5);
    assert_eq!(bounds[3], f64::INFINITY);
    // Far beyond the absent bounds nothing pushes: with gravity off, the
    // accelerations are zero at rest.
    let g = info.constants_offset() + info.constant("G").unwrap();
    x[g] = 0.0;
    x[1] = 3.0; // Q1 far above, no upper bound on it
    x[2] = -3.0; // Q2 far below, no lower bound on it
    let e = eval(&it, 0, &x);
    // (Not exactly zero: the penetration max(δ, 0) is evaluated as
    // (δ + |δ|)/2, which leaves ~1e-16 of |q| inside the range.)
    assert!(e.udot.iter().all(|v| v.abs() < 1e-11), "no stop is engaged: u̇ = {:?}", e.udot);
    // Q2 beyond its upper bound, at rest: M u̇ = [0, -k δ] (the stop acts on
    // Q2 only), M the double pendulum's mass matrix.
    let (l, m, k, d) = (0.5, 1.0, 100.0, 0.1);
    let q2 = 150f64.to_radians() + d;
    x[1] = 0.4;
    x[2] = q2;
    let e = eval(&it, 0, &x);
    let i = m * l * l / 12.0;
    let m11 = 2.0 * i + m * (l * l / 4.0 + l * l + l * l / 4.0 + l * l * q2.cos());
    let m12 = i + m * (l * l / 4.0 + l * l / 2.0 * q2.cos());
    let m22 = i + m * l * l / 4.0;
    close("generalized force on Q1", m11 * e.udot[0] + m12 * e.udot[1], 0.0, 1e-12);
    close("generalized force on Q2", m12 * e.udot[0] + m22 * e.udot[1], -k * d, 1e-12);
}

fn energy(it: &Interpreter, t: f64, y: &[f64], x0: &[f64]) -> f64 {
    let mut x = x0.to_vec();
    x[0] = t;
    x[1..3].copy_from_slice(y);
    let mut e = [0.0; 2];
    it.energy(&x, &mut Scratch::for_system(it), &mut e);
    e[0] + e[1]
}

fn fall(it: &Interpreter, c: f64, t_end: f64) -> (Simulation, Vec<f64>) {
    let x0 = state(it, 0.0, 0.0, c);
    let method = Method::DormandPrince { rtol: 1e-11, atol: 1e-13 };
    let sim = simulate(it, &x0, &SimulateOptions { variant: 0, t_end, method, record: true }).expect("simulates");
    (sim, x0)
}

/// The crossings of `bound`: for each, the pair of consecutive samples
/// `(i, i + 1)` whose coordinates lie on either side of it (or on it).
fn crossings(sim: &Simulation, bound: f64) -> Vec<usize> {
    let side = |i: usize| sim.trajectory[i].y[0] >= bound;
    (0..sim.trajectory.len() - 1).filter(|&i| side(i) != side(i + 1)).collect()
}

/// Whether the step at crossing `i` ends on the bound (the run restarted
/// there): one of the pair is within what the event tolerance allows,
/// `|q̇| · EVENT_TOLERANCE` (with margin).
fn ends_on_bound(sim: &Simulation, i: usize, bound: f64) -> bool {
    [i, i + 1].iter().any(|&k| {
        let y = &sim.trajectory[k].y;
        (y[0] - bound).abs() <= 10.0 * EVENT_TOLERANCE * y[1].abs().max(1.0)
    })
}

/// Without damping, `ke + pe` (the stop's spring included) is conserved
/// through the contact, while the rod does go beyond the bound and comes
/// back; the run restarts exactly at the bound going in and coming out.
#[test]
fn undamped_stop_conserves_energy_through_the_contact() {
    let it = pend();
    let (sim, x0) = fall(&it, 0.0, 0.6);
    let qs: Vec<f64> = sim.trajectory.iter().map(|s| s.y[0]).collect();
    let deepest = qs.iter().copied().fold(f64::INFINITY, f64::min);
    // Closed form of the deepest point: ½ k δ² = work of gravity from 0 to lo - δ.
    assert!(deepest < P.lo - 0.05, "the stop engaged: deepest {deepest} against {}", P.lo);
    let i_min = qs.iter().position(|&q| q == deepest).unwrap();
    assert!(qs[i_min..].iter().any(|&q| q > P.lo + 0.5), "the rod came back off the stop");
    let ke_max = sim.trajectory.iter().map(|s| P.ke(s.y[1])).fold(0.0, f64::max);
    let e0 = energy(&it, 0.0, &sim.trajectory[0].y, &x0);
    let drift = sim.trajectory.iter().map(|s| (energy(&it, s.t, &s.y, &x0) - e0).abs()).fold(0.0, f64::max) / ke_max;
    eprintln!("undamped stop: deepest {deepest:.6} rad (bound {:.6}), energy drift {drift:e} of the largest KE, {} steps", P.lo, sim.steps);
    // Between crossings the drift is ~1e-11 of the largest KE; each crossing
    // of the bound adds ~1e-9 (the step that locates it straddles the stop's
    // kink, and the restart state comes from its dense output).
    assert!(drift < 3e-9, "energy drift {drift:e} of the largest KE");
    let cross = crossings(&sim, P.lo);
    assert_eq!(cross.len(), 2, "one contact: in and out ({cross:?})");
    let e: Vec<f64> = sim.trajectory.iter().map(|s| energy(&it, s.t, &s.y, &x0)).collect();
    let spread = |v: &[f64]| v.iter().fold(f64::NEG_INFINITY, |m, &x| m.max(x)) - v.iter().fold(f64::INFINITY, |m, &x| m.min(x));
    for (what, part) in [("falling", &e[..=cross[0]]), ("on the stop", &e[cross[0] + 1..=cross[1]]), ("rising", &e[cross[1] + 1..])] {
        assert!(spread(part) < 1e-10 * ke_max, "energy changed {} of the largest KE while {what}", spread(part) / ke_max);
    }
    assert!((sim.energy_final - sim.energy_initial).abs() < 3e-9 * ke_max);
    // The deepest point from energy: M G L/2 sin(q) + ½ k (lo - q)² = 0 at
    // q = deepest (it started at rest at q = 0, energy 0); the recorded
    // minimum lies within a step of it, where q̇ = 0 makes it flat.
    let f = |q: f64| P.m * P.g * P.l / 2.0 * q.sin() + 0.5 * P.k * (P.lo - q).powi(2);
    let (mut a, mut b) = (P.lo - 1.0, P.lo);
    for _ in 0..200 {
        let mid = 0.5 * (a + b);
        if f(mid) > 0.0 { a = mid } else { b = mid }
    }
    assert!((deepest - a).abs() < 1e-4 && deepest >= a - 1e-9, "deepest {deepest} vs {a}");
    // Restarted at the bound going in and coming out.
    for &i in &cross {
        assert!(ends_on_bound(&sim, i, P.lo), "no step ends on the bound at crossing {i}: q = {}, {}", sim.trajectory[i].y[0], sim.trajectory[i + 1].y[0]);
    }
    assert!(cross[0] < i_min && i_min <= cross[1], "in, deepest, out: {cross:?}, {i_min}");
}

/// With damping, energy falls only while the stop is engaged: constant
/// before the contact and after it, and the loss is `∫ c q'² dt` over the
/// contact.
#[test]
fn damped_stop_loses_energy_only_while_engaged() {
    let it = pend();
    let c = 0.8;
    let (sim, x0) = fall(&it, c, 0.6);
    let tr = &sim.trajectory;
    let e: Vec<f64> = tr.iter().map(|s| energy(&it, s.t, &s.y, &x0)).collect();
    let ke_max = tr.iter().map(|s| P.ke(s.y[1])).fold(0.0, f64::max);
    let cross = crossings(&sim, P.lo);
    assert!(cross.len() >= 2, "crossings of the bound: {cross:?}");
    for &i in &cross {
        assert!(ends_on_bound(&sim, i, P.lo), "no step ends on the bound at crossing {i}");
    }
    // Free up to `enter`, engaged from `enter + 1` to `leave - 1`, free after.
    let (enter, leave) = (cross[0], cross[1] + 1);
    let free_before = &e[..=enter];
    let next = cross.get(2).copied().unwrap_or(e.len() - 1);
    let free_after = &e[leave..=next];
    let spread = |v: &[f64]| v.iter().fold(f64::NEG_INFINITY, |m, &x| m.max(x)) - v.iter().fold(f64::INFINITY, |m, &x| m.min(x));
    assert!(spread(free_before) < 1e-9 * ke_max, "energy changed before the contact by {:e}", spread(free_before));
    assert!(spread(free_after) < 1e-9 * ke_max, "energy changed after the contact by {:e}", spread(free_after));
    let loss = e[enter] - e[leave];
    assert!(loss > 1e-3 * ke_max, "a damped stop dissipates: loss {loss:e} J");
    for w in e[enter..=leave].windows(2) {
        assert!(w[1] <= w[0] + 1e-10 * ke_max, "energy rose while engaged: {} → {}", w[0], w[1]);
    }
    // ∫ c q'² dt over the contact, trapezoidal on the recorded steps.
    let dissipated: f64 = tr[enter..=leave].windows(2).map(|w| 0.5 * (w[1].t - w[0].t) * c * (w[0].y[1].powi(2) + w[1].y[1].powi(2))).sum();
    eprintln!("damped stop: loss {loss:e} J, ∫ c q'² dt = {dissipated:e} J over {} steps", leave - enter);
    assert!((loss - dissipated).abs() < 1e-3 * loss, "loss {loss:e} vs dissipated {dissipated:e}");
}

/// A limit on something that is not a coordinate, an empty range and a
/// negative stiffness are errors located `PATH:LINE:COL`.
#[test]
fn bad_limits_are_located() {
    let line = PEND.lines().count() + 1;
    for (stmt, needle, message) in [
        ("limit STOP(coordinate = U, lower = LO, stiffness = K)", Some("U, lower"), "a limit stops a coordinate; `U` is not one"),
        ("limit STOP(coordinate = G, upper = HI, stiffness = K)", Some("G, upper"), "a limit stops a coordinate; `G` is not one"),
        ("limit STOP(coordinate = Q, lower = HI, upper = LO, stiffness = K)", None, "`lower` (0.5235987755982988) must be below `upper` (-1.0471975511965976)"),
        ("limit STOP(coordinate = Q, lower = LO, upper = LO, stiffness = K)", None, "must be below `upper`"),
        ("limit STOP(coordinate = Q, upper = HI, stiffness = -400 N*m/rad)", Some("-400"), "a limit's stiffness must be positive, not -400"),
        ("limit STOP(coordinate = Q, upper = HI, stiffness = K, damping = -2 N*m*s/rad)", Some("-2 N"), "a limit's damping must not be negative, not -2"),
        ("limit STOP(coordinate = Q, upper = HI, stiffnes = K)", Some("stiffnes"), "unknown limit setting `stiffnes`; did you mean `stiffness`?"),
    ] {
        let text = format!("{PEND}{stmt}\n");
        let err = match model_dsl::compile_str(Path::new("bad-limit.gmodel"), &text) {
            Ok(_) => panic!("`{stmt}` was accepted"),
            Err(e) => e.render(),
        };
        let col = needle.map_or(1, |n| stmt.find(n).unwrap() + 1);
        let at = format!("bad-limit.gmodel:{line}:{col}: error: ");
        assert!(err.contains(&at), "`{stmt}`: expected `{at}` in\n{err}");
        assert!(err.contains(message), "`{stmt}`: expected `{message}` in\n{err}");
    }
}

