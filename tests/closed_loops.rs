//! Closed loops, checked against closed forms and independent computations:
//! the constraints' reactions (sign, size, frame), locked variants with
//! constraints against the free variant, reactions exposed by auxiliary
//! speeds on bodies a constraint also holds, and the runtime's projection,
//! assembly, energy and `simulate`.
//!
//! Models are written inline and interpreted; the bundled four-bar runs
//! compiled. Every expected value is computed here from the mechanics
//! (pendulum tension, Newton–Euler balances, the four-bar's loop geometry),
//! not read back from the library.

use codegen::Interpreter;
use gsim_system::System;
use gsim_tests::*;
use rand::RngExt;
use sim_runtime::constraints::{ConstraintError, ConstraintSet, assemble, AssembleError};
use sim_runtime::drive::{DriveError, Method};
use sim_runtime::integrate::{Integrator, Ros34Pw2, Ros34Pw2Options, StopReason};
use sim_runtime::simulate::{SimulateOptions, simulate};
use std::f64::consts::PI;
use std::path::Path;

/// An inline model, interpreted, with named access.
struct Inline {
    it: Interpreter,
}

impl Inline {
    fn new(name: &str, text: &str) -> Inline {
        let m = compile_text(Path::new(&format!("{name}.gmodel")), Some(text));
        Inline { it: Interpreter::new(&m).unwrap_or_else(|e| panic!("{name}: {e}")) }
    }

    /// `[t, q, u, constants (defaults), inputs (zero)]`.
    fn x(&self, q: &[f64], u: &[f64]) -> Vec<f64> {
        let l = &self.it.layout;
        assert_eq!((q.len(), u.len()), (l.coordinates.len(), l.speeds.len()));
        let mut x = vec![0.0];
        x.extend(q);
        x.extend(u);
        x.extend(l.constants.iter().map(|(_, v)| *v));
        x.extend(l.inputs.iter().map(|_| 0.0));
        x
    }

    fn constant(&self, name: &str) -> f64 {
        self.it.layout.constants.iter().find(|(n, _)| n == name).unwrap_or_else(|| panic!("no constant {name}")).1
    }

    fn variant(&self, name: &str) -> usize {
        self.it.info().variant(name).unwrap_or_else(|| panic!("no variant {name}"))
    }

    fn eval(&self, variant: usize, x: &[f64]) -> Eval {
        eval(&self.it, variant, x)
    }

    fn out(&self, e: &Eval, name: &str) -> f64 {
        e.outputs[self.it.info().output(name).unwrap_or_else(|| panic!("no output {name}"))]
    }

    fn reaction(&self, e: &Eval, name: &str) -> f64 {
        e.reactions[self.it.layout.reactions.iter().position(|r| r == name).unwrap_or_else(|| panic!("no reaction {name}"))]
    }
}

/// `|a - b| ≤ tol · max(1, |a|, |b|)`.
#[track_caller]
fn close(what: &str, got: f64, want: f64, tol: f64) {
    let scale = 1.0f64.max(got.abs()).max(want.abs());
    assert!((got - want).abs() <= tol * scale, "{what}: got {got:.15e}, want {want:.15e} (diff {:.3e})", got - want);
}

// ------------------------------------------------------------------ reactions

/// A particle on a massless rod of length L from a fixed pivot, written as a
/// free particle (x, y) held by a scalar constraint.
const ROD: &str = "
newtonian N
points O
particles P
constants M = 2 kg, L = 0.7 m, G = 9.81 m/s^2
coordinates X = 0.7 m, Y = 0 m
speeds UX : m/s, UY : m/s
mass P = M
P_O_P> = X*N1> + Y*N2>
X' = UX
Y' = UY
gravity(-G*N2>)
constrain ROD: mag(P_O_P>) = L
output KE = ke(), PE = pe()
";

/// The rod's reaction is the force on the particle along the residual's
/// gradient (outward): minus the tension `m (g cos θ + L ω²)`; the
/// accelerations are the pendulum's.
#[test]
fn rod_reaction_is_the_pendulum_tension() {
    let m = Inline::new("rod", ROD);
    let (mass, l, g) = (m.constant("M"), m.constant("L"), m.constant("G"));
    for &(theta, omega) in &[(0.0, 0.0), (0.0, 3.0), (0.4, -2.0), (1.2, 5.0), (2.5, 1.5), (-2.0, -4.0), (PI, 6.0)] {
        let (s, c) = f64::sin_cos(theta);
        // θ from the downward vertical; outward unit p̂ = (s, -c), tangent t̂ = (c, s).
        let x = m.x(&[l * s, -l * c], &[l * omega * c, l * omega * s]);
        let e = m.eval(0, &x);
        let tension = mass * (g * c + l * omega * omega);
        close(&format!("ROD_F at θ={theta}, ω={omega}"), m.out(&e, "ROD_F"), -tension, 1e-12);
        // a = -g sin θ t̂ - L ω² p̂.
        let (at, ar) = (-g * s, -l * omega * omega);
        close("ẍ", e.udot[0], at * c + ar * s, 1e-12);
        close("ÿ", e.udot[1], at * s - ar * c, 1e-12);
        // Newton on the particle: m a = m g + λ p̂.
        let lambda = m.out(&e, "ROD_F");
        close("Newton x", mass * e.udot[0], lambda * s, 1e-12);
        close("Newton y", mass * e.udot[1], -mass * g - lambda * c, 1e-12);
    }
}

/// A rod A turning about N3 at a pivot, its end E joined to a free particle P
/// (three coordinates) by a vector constraint resolved in `{IN}`; the
/// pivot's force R exposed by three auxiliary speeds.
const PIN: &str = "
newtonian N
bodies A
points O, OB, E
particles P
constants LA = 0.8 m, MA = 3 kg, MP = 0.5 kg, G = 9.81 m/s^2
coordinates Q = 30 deg, X = 0.6928203230275509 m, Y = 0.4 m, Z = 0 m
speeds U, UX : m/s, UY : m/s, UZ : m/s
auxiliary U5 : m/s, U6 : m/s, U7 : m/s
reactions R1 : N, R2 : N, R3 : N
mass A = MA, P = MP
inertia A, 0 kg*m^2, MA*LA^2/12, MA*LA^2/12
simprot(N, A, 3, Q)
Q' = U
X' = UX
Y' = UY
Z' = UZ
P_O_OB> = 0>
V_OB_N> = U5*N1> + U6*N2> + U7*N3>
P_OB_AO> = LA/2*A1>
P_OB_E> = LA*A1>
P_O_P> = X*N1> + Y*N2> + Z*N3>
gravity(-G*N2>)
force(O/OB, R1*N1> + R2*N2> + R3*N3>)
constrain PIN: P_E_P> = 0>{IN}
";

/// The pin model's closed form at `(Q, U)` on the loop: `[Q̈, a_P]`, the
/// force on P (in N) and the pivot's force on the rod (in N).
struct PinSolution {
    qdd: f64,
    a_p: [f64; 3],
    f_p: [f64; 3],
    r: [f64; 3],
}

fn pin_solution(m: &Inline, q: f64, u: f64) -> PinSolution {
    let (la, ma, mp, g) = (m.constant("LA"), m.constant("MA"), m.constant("MP"), m.constant("G"));
    let (s, c) = q.sin_cos();
    // About the pivot: (MA/3 + MP) LA² Q̈ = -(MA/2 + MP) LA G cos Q.
    let qdd = -(ma / 2.0 + mp) * g * c / ((ma / 3.0 + mp) * la);
    let (a1, a2) = ([c, s, 0.0], [-s, c, 0.0]);
    let a_p: [f64; 3] = std::array::from_fn(|k| la * (qdd * a2[k] - u * u * a1[k]));
    let grav = [0.0, -g, 0.0];
    let f_p: [f64; 3] = std::array::from_fn(|k| mp * (a_p[k] - grav[k]));
    // Newton on the rod, MA a_AO = MA g + R - F_P, with a_AO = a_P / 2.
    let r: [f64; 3] = std::array::from_fn(|k| ma * (a_p[k] / 2.0 - grav[k]) + f_p[k]);
    PinSolution { qdd, a_p, f_p, r }
}

fn pin_state(m: &Inline, q: f64, u: f64) -> Vec<f64> {
    let la = m.constant("LA");
    let (s, c) = q.sin_cos();
    m.x(&[q, la * c, la * s, 0.0], &[u, -la * u * s, la * u * c, 0.0])
}

/// `P_E_P> = 0>` reports the force on P, in N's components with `in N` (or
/// none) and in A's with `in A`: the same vector in two bases, the same
/// motion.
#[test]
fn vector_constraint_reaction_in_a_rotating_frame_is_the_same_force() {
    let in_n = Inline::new("pin", &PIN.replace("{IN}", " in N"));
    let plain = Inline::new("pin", &PIN.replace("{IN}", ""));
    let in_a = Inline::new("pin", &PIN.replace("{IN}", " in A"));
    for &(q, u) in &[(0.5236, 0.0), (0.3, 2.0), (1.9, -3.5), (-2.6, 4.0), (3.0, 0.7)] {
        let want = pin_solution(&in_n, q, u);
        let x = pin_state(&in_n, q, u);
        let (en, ep, ea) = (in_n.eval(0, &x), plain.eval(0, &x), in_a.eval(0, &x));
        close("Q̈", en.udot[0], want.qdd, 1e-12);
        for k in 0..3 {
            close(&format!("a_P{}", k + 1), en.udot[1 + k], want.a_p[k], 1e-12);
            close(&format!("PIN_F{} in N", k + 1), in_n.out(&en, &format!("PIN_F{}", k + 1)), want.f_p[k], 1e-12);
            close(&format!("PIN_F{} (default N)", k + 1), plain.out(&ep, &format!("PIN_F{}", k + 1)), want.f_p[k], 1e-12);
        }
        // In A: F·A1, F·A2, F·A3.
        let (s, c) = q.sin_cos();
        let f = want.f_p;
        let in_a_want = [f[0] * c + f[1] * s, -f[0] * s + f[1] * c, f[2]];
        for k in 0..3 {
            close(&format!("PIN_F{} in A at Q={q}", k + 1), in_a.out(&ea, &format!("PIN_F{}", k + 1)), in_a_want[k], 1e-12);
        }
        assert!(rel_diff(&en.udot, &ea.udot) < 1e-13, "the frame a constraint is resolved in changes the motion: {:?} vs {:?}", en.udot, ea.udot);
    }
}

/// The pivot's force, exposed by auxiliary speeds on the rod, balances the
/// rod's momentum rate with the constraint's force on the rod's end:
/// `R = MA (a_AO - g) + F_P`, whichever frame the constraint is resolved in.
#[test]
fn auxiliary_reaction_sees_the_vector_constraint_force() {
    for frame in ["", " in A"] {
        let m = Inline::new("pin", &PIN.replace("{IN}", frame));
        for &(q, u) in &[(0.5236, 0.0), (0.3, 2.0), (1.9, -3.5), (-2.6, 4.0)] {
            let want = pin_solution(&m, q, u);
            let e = m.eval(0, &pin_state(&m, q, u));
            for k in 0..3 {
                close(&format!("R{} at Q={q}, U={u}{frame}", k + 1), m.reaction(&e, &format!("R{}", k + 1)), want.r[k], 1e-12);
            }
        }
    }
}

/// The four-bar's geometry (`models/teaching/fourbar.gmodel`), closed forms.
struct FourBar {
    l1: f64,
    l2: f64,
    l3: f64,
    l0: f64,
}

const FOURBAR_LENGTHS: FourBar = FourBar { l1: 0.3, l2: 0.6, l3: 0.3, l0: 0.6 };

impl FourBar {
    /// The gap `C - GROUNDPIN` (x, y).
    fn gap(&self, q: &[f64]) -> [f64; 2] {
        let (t1, t2, t3) = (q[0], q[0] + q[1], q[0] + q[1] + q[2]);
        [
            self.l1 * t1.cos() + self.l2 * t2.cos() - self.l3 * t3.cos() - self.l0,
            self.l1 * t1.sin() + self.l2 * t2.sin() - self.l3 * t3.sin(),
        ]
    }

    /// `∂gap/∂q`, rows x and y.
    fn jacobian(&self, q: &[f64]) -> [[f64; 3]; 2] {
        let (t1, t2, t3) = (q[0], q[0] + q[1], q[0] + q[1] + q[2]);
        // Column j: Σ over the links the angle of which contains q_j.
        let dx = [-self.l1 * t1.sin(), -self.l2 * t2.sin(), self.l3 * t3.sin()];
        let dy = [self.l1 * t1.cos(), self.l2 * t2.cos(), -self.l3 * t3.cos()];
        let col = |d: &[f64; 3], j: usize| d[j..].iter().sum::<f64>();
        [[col(&dx, 0), col(&dx, 1), col(&dx, 2)], [col(&dy, 0), col(&dy, 1), col(&dy, 2)]]
    }

    /// The gap's rate (q̇ = u).
    fn gap_rate(&self, q: &[f64], u: &[f64]) -> [f64; 2] {
        let j = self.jacobian(q);
        [dot3(&j[0], u), dot3(&j[1], u)]
    }

    /// A consistent state of the parallelogram (`fourbar.gmodel`'s
    /// lengths): crank at `a`, turning at `w`. At `a = 0` and `π` its links
    /// are collinear and the loop's Jacobian loses rank (a change point where
    /// it may switch to the crossed branch), so the tests keep away.
    fn parallelogram(a: f64, w: f64) -> ([f64; 3], [f64; 3]) {
        ([a, -a, a], [w, -w, w])
    }

    /// A consistent state, crank at `a` turning at `w`, with the coupler–
    /// rocker pin B on the left of A→GROUNDPIN.
    fn closed(&self, a: f64, w: f64) -> ([f64; 3], [f64; 3]) {
        let pa = [self.l1 * a.cos(), self.l1 * a.sin()];
        let d = [self.l0 - pa[0], -pa[1]];
        let dist = norm(&d);
        let x = (self.l2 * self.l2 - self.l3 * self.l3 + dist * dist) / (2.0 * dist);
        let h = (self.l2 * self.l2 - x * x).sqrt();
        let (ex, ey) = ([d[0] / dist, d[1] / dist], [-d[1] / dist, d[0] / dist]);
        let b = [pa[0] + x * ex[0] + h * ey[0], pa[1] + x * ex[1] + h * ey[1]];
        let t2 = (b[1] - pa[1]).atan2(b[0] - pa[0]);
        let t3 = b[1].atan2(b[0] - self.l0);
        // ω1 L1 e1⊥ + ω2 L2 e2⊥ - ω3 L3 e3⊥ = 0, for ω2 and ω3.
        let perp = |t: f64| [-t.sin(), t.cos()];
        let (p1, p2, p3) = (perp(a), perp(t2), perp(t3));
        let (m00, m01, m10, m11) = (self.l2 * p2[0], -self.l3 * p3[0], self.l2 * p2[1], -self.l3 * p3[1]);
        let (r0, r1) = (-w * self.l1 * p1[0], -w * self.l1 * p1[1]);
        let det = m00 * m11 - m01 * m10;
        let (w2, w3) = ((r0 * m11 - m01 * r1) / det, (m00 * r1 - m10 * r0) / det);
        ([a, t2 - a, t3 - t2], [w, w2 - w, w3 - w2])
    }

    /// `ke + pe` of the four-bar with masses 1, 2, 1 kg and g = 9.81 m/s²
    /// (slender links), from `y = [q, u]`.
    fn energy(&self, y: &[f64]) -> f64 {
        let (ms, g) = ([1.0, 2.0, 1.0], 9.81);
        let th = [y[0], y[0] + y[1], y[0] + y[1] + y[2]];
        let om = [y[3], y[3] + y[4], y[3] + y[4] + y[5]];
        // Mass centres: sums of (length along link i) e(θ_i).
        let arms = [[self.l1 / 2.0, 0.0, 0.0], [self.l1, self.l2 / 2.0, 0.0], [self.l1, self.l2, -self.l3 / 2.0]];
        let lengths = [self.l1, self.l2, self.l3];
        let mut e = 0.0;
        for b in 0..3 {
            let (mut y_c, mut v) = (0.0, [0.0, 0.0]);
            for i in 0..3 {
                y_c += arms[b][i] * th[i].sin();
                v[0] -= arms[b][i] * om[i] * th[i].sin();
                v[1] += arms[b][i] * om[i] * th[i].cos();
            }
            e += 0.5 * ms[b] * (v[0] * v[0] + v[1] * v[1]) + 0.5 * ms[b] * lengths[b] * lengths[b] / 12.0 * om[b] * om[b] + ms[b] * g * y_c;
        }
        e
    }
}

/// A crank-rocker (Grashof: 0.2 + 0.6 < 0.5 + 0.55): its links are never
/// collinear, so its loop is regular everywhere.
const GRASHOF_LENGTHS: FourBar = FourBar { l1: 0.2, l2: 0.6, l3: 0.5, l0: 0.55 };

fn grashof() -> Inline {
    let text = std::fs::read_to_string(models_dir().join("teaching/fourbar.gmodel"))
        .unwrap()
        .replace("constants L1 = 0.3 m, L2 = 0.6 m, L3 = 0.3 m, L0 = 0.6 m", "constants L1 = 0.2 m, L2 = 0.6 m, L3 = 0.5 m, L0 = 0.55 m");
    let m = Inline::new("crank-rocker", &text);
    assert_eq!(m.constant("L3"), 0.5, "the lengths were replaced");
    m
}

fn dot3(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn norm(a: &[f64]) -> f64 {
    dot3(a, a).sqrt()
}

/// The four-bar with its rocker joined to the coupler at a pin whose force
/// (on the rocker) is exposed by two auxiliary speeds; the loop closed at C
/// by two scalar constraints, as `fourbar.gmodel` writes them.
const FOURBAR_AUX: &str = "
newtonian N
bodies CRANK, COUPLER, ROCKER
points O, A, B, BB, C, GROUNDPIN
constants L1 = 0.3 m, L2 = 0.6 m, L3 = 0.3 m, L0 = 0.6 m
constants M1 = 1 kg, M2 = 2 kg, M3 = 1 kg, G = 9.81 m/s^2
coordinates Q1 = 60 deg, Q2 = -60 deg, Q3 = 60 deg
speeds U1 = 1 rad/s, U2 = -1 rad/s, U3 = 1 rad/s
auxiliary U4 : m/s, U5 : m/s
reactions RB1 : N, RB2 : N
mass CRANK = M1, COUPLER = M2, ROCKER = M3
inertia CRANK, 0 kg*m^2, M1*L1^2/12, M1*L1^2/12
inertia COUPLER, 0 kg*m^2, M2*L2^2/12, M2*L2^2/12
inertia ROCKER, 0 kg*m^2, M3*L3^2/12, M3*L3^2/12
simprot(N, CRANK, 3, Q1)
simprot(CRANK, COUPLER, 3, Q2)
simprot(COUPLER, ROCKER, 3, Q3)
Q1' = U1
Q2' = U2
Q3' = U3
P_O_CRANKO> = L1/2*CRANK1>
P_O_A> = L1*CRANK1>
P_A_COUPLERO> = L2/2*COUPLER1>
P_A_B> = L2*COUPLER1>
P_B_BB> = 0>
V_BB_N> = V_B_N> + U4*N1> + U5*N2>
P_BB_ROCKERO> = -L3/2*ROCKER1>
P_BB_C> = -L3*ROCKER1>
P_O_GROUNDPIN> = L0*N1>
gravity(-G*N2>)
force(B/BB, RB1*N1> + RB2*N2>)
constrain CLOSE_X: dot(P_GROUNDPIN_C>, N1>) = 0
constrain CLOSE_Y: dot(P_GROUNDPIN_C>, N2>) = 0
";

/// The rocker's pin force, exposed by auxiliary speeds, balances the
/// rocker's momentum rate with the loop constraints' force on its end C:
/// `R = M3 (a_RO - g) - λ`. The constraints here are scalar (a planar loop
/// cannot be a vector constraint: its third row would vanish).
#[test]
fn auxiliary_reaction_sees_scalar_constraint_forces() {
    let m = Inline::new("fourbar-aux", FOURBAR_AUX);
    let (l1, l2, l3, m3, g) = (m.constant("L1"), m.constant("L2"), m.constant("L3"), m.constant("M3"), m.constant("G"));
    for &(a, w) in &[(1.0472, 1.0), (0.3, -2.0), (2.2, 3.0), (-1.0, 0.0)] {
        let (q, u) = FourBar::parallelogram(a, w);
        let e = m.eval(0, &m.x(&q, &u));
        // Angles, rates and accelerations of the links in N.
        let th = [q[0], q[0] + q[1], q[0] + q[1] + q[2]];
        let om = [u[0], u[0] + u[1], u[0] + u[1] + u[2]];
        let al = [e.udot[0], e.udot[0] + e.udot[1], e.udot[0] + e.udot[1] + e.udot[2]];
        // a of a point at length l along link i: l (α e⊥ - ω² e).
        let acc = |i: usize, l: f64| [l * (-al[i] * th[i].sin() - om[i] * om[i] * th[i].cos()), l * (al[i] * th[i].cos() - om[i] * om[i] * th[i].sin())];
        let (ac, ab, ar) = (acc(0, l1), acc(1, l2), acc(2, -l3 / 2.0));
        let a_ro = [ac[0] + ab[0] + ar[0], ac[1] + ab[1] + ar[1]];
        let lambda = [m.out(&e, "CLOSE_X_F"), m.out(&e, "CLOSE_Y_F")];
        let want = [m3 * a_ro[0] - lambda[0], m3 * (a_ro[1] + g) - lambda[1]];
        close(&format!("RB1 at Q1={a}, U1={w}"), m.reaction(&e, "RB1"), want[0], 1e-12);
        close(&format!("RB2 at Q1={a}, U1={w}"), m.reaction(&e, "RB2"), want[1], 1e-12);
    }
}

// ------------------------------------------------------- locked and free

/// The four-bar with a pendulum hanging from the coupler's first pin (two
/// degrees of freedom), a torque on the crank and one between coupler and
/// pendulum, and two locks held by them.
const FOURBAR_LOCKS: &str = "
newtonian N
bodies CRANK, COUPLER, ROCKER, PEND
points O, A, B, C, GROUNDPIN
constants L1 = 0.3 m, L2 = 0.6 m, L3 = 0.3 m, L0 = 0.6 m, LP = 0.4 m
constants M1 = 1 kg, M2 = 2 kg, M3 = 1 kg, MP = 0.7 kg, G = 9.81 m/s^2
coordinates Q1 = 60 deg, Q2 = -60 deg, Q3 = 60 deg, Q4 = 20 deg
speeds U1 = 1 rad/s, U2 = -1 rad/s, U3 = 1 rad/s, U4 = 1 rad/s
specified T1 : N*m, T4 : N*m
mass CRANK = M1, COUPLER = M2, ROCKER = M3, PEND = MP
inertia CRANK, 0 kg*m^2, M1*L1^2/12, M1*L1^2/12
inertia COUPLER, 0 kg*m^2, M2*L2^2/12, M2*L2^2/12
inertia ROCKER, 0 kg*m^2, M3*L3^2/12, M3*L3^2/12
inertia PEND, 0 kg*m^2, MP*LP^2/12, MP*LP^2/12
simprot(N, CRANK, 3, Q1)
simprot(CRANK, COUPLER, 3, Q2)
simprot(COUPLER, ROCKER, 3, Q3)
simprot(COUPLER, PEND, 3, Q4)
Q1' = U1
Q2' = U2
Q3' = U3
Q4' = U4
P_O_CRANKO> = L1/2*CRANK1>
P_O_A> = L1*CRANK1>
P_A_COUPLERO> = L2/2*COUPLER1>
P_A_B> = L2*COUPLER1>
P_B_ROCKERO> = -L3/2*ROCKER1>
P_B_C> = -L3*ROCKER1>
P_A_PENDO> = LP/2*PEND1>
P_O_GROUNDPIN> = L0*N1>
gravity(-G*N2>)
torque(N/CRANK, T1*N3>)
torque(COUPLER/PEND, T4*N3>)
constrain CLOSE_X: dot(P_GROUNDPIN_C>, N1>) = 0
constrain CLOSE_Y: dot(P_GROUNDPIN_C>, N2>) = 0
lock CRANKLOCK: U1 = 0 held by T1
lock SWING: U4 = -U2 held by T4
variant FREE = {}
variant HELD = {CRANKLOCK}
variant SWUNG = {SWING}
variant BOTH = {CRANKLOCK, SWING}
initial variant FREE
";

/// Sets each held lock's dependent speed to its lock value in `x`.
fn apply_locks(m: &Inline, variant: &str, x: &mut [f64]) {
    let nq = m.it.layout.coordinates.len();
    let v = m.variant(variant);
    for &l in &m.it.info().variants[v].locks {
        match m.it.info().locks[l].name.as_str() {
            "CRANKLOCK" => x[1 + nq] = 0.0,
            "SWING" => x[1 + nq + 3] = -x[1 + nq + 1],
            other => panic!("unexpected lock {other}"),
        }
    }
}

/// A locked variant's holding torques, fed back as inputs to the free
/// variant, give the same accelerations and constraint forces, and the
/// locks' relations then hold at the acceleration level — at random states
/// off the loop and at consistent ones.
#[test]
fn locked_variants_with_constraints_match_the_free_variant() {
    let m = Inline::new("fourbar-locks", FOURBAR_LOCKS);
    let free = m.variant("FREE");
    let mut rng = rng(11);
    let (t1, t4) = (input_slot(&m.it, "T1"), input_slot(&m.it, "T4"));
    let mut states: Vec<Vec<f64>> = Vec::new();
    for _ in 0..12 {
        let q: Vec<f64> = (0..4).map(|_| rng.random_range(-3.0..3.0)).collect();
        let u: Vec<f64> = (0..4).map(|_| rng.random_range(-5.0..5.0)).collect();
        states.push(m.x(&q, &u));
    }
    for _ in 0..6 {
        let a = rng.random_range(-2.5..2.5);
        let (q, u) = FourBar::parallelogram(a, rng.random_range(-4.0..4.0));
        states.push(m.x(&[q[0], q[1], q[2], rng.random_range(-3.0..3.0)], &[u[0], u[1], u[2], rng.random_range(-4.0..4.0)]));
    }
    let reaction_names = ["CLOSE_X_F", "CLOSE_Y_F"];
    let mut worst = 0.0f64;
    for (i, x0) in states.iter().enumerate() {
        for name in ["HELD", "SWUNG", "BOTH"] {
            let v = m.variant(name);
            let mut x = x0.clone();
            // The inputs not held keep random values.
            x[t1] = rng.random_range(-10.0..10.0);
            x[t4] = rng.random_range(-10.0..10.0);
            apply_locks(&m, name, &mut x);
            let locked = m.eval(v, &x);
            let mut xf = x.clone();
            for (k, &input) in m.it.held[v].iter().enumerate() {
                xf[1 + m.it.layout.coordinates.len() + m.it.layout.speeds.len() + m.it.layout.constants.len() + input as usize] = locked.holding[k];
            }
            let fr = m.eval(free, &xf);
            let d = rel_diff(&locked.udot, &fr.udot);
            worst = worst.max(d);
            assert!(d < 1e-10, "state {i}, variant {name}: u̇ locked {:?} vs free with the holding torques {:?} (holding {:?})", locked.udot, fr.udot, locked.holding);
            let (lr, frr): (Vec<f64>, Vec<f64>) = reaction_names.iter().map(|n| (m.out(&locked, n), m.out(&fr, n))).unzip();
            assert!(rel_diff(&lr, &frr) < 1e-10, "state {i}, variant {name}: constraint forces {lr:?} vs {frr:?}");
            // The locks hold at the acceleration level in the free run.
            let scale = fr.udot.iter().fold(1.0f64, |s, v| s.max(v.abs()));
            if name != "SWUNG" {
                assert!(fr.udot[0].abs() < 1e-10 * scale, "state {i}, {name}: U1' = {} with the crank held", fr.udot[0]);
            }
            if name != "HELD" {
                assert!((fr.udot[3] + fr.udot[1]).abs() < 1e-10 * scale, "state {i}, {name}: U4' + U2' = {}", fr.udot[3] + fr.udot[1]);
            }
        }
    }
    eprintln!("locked vs free: worst relative difference {worst:e}");
}

/// At a consistent state of the parallelogram with the crank held at rest,
/// the holding torque is the static one: it balances gravity through the
/// loop (virtual work: T1 δQ1 = -δPE along the loop's one motion).
#[test]
fn crank_holding_torque_balances_gravity_through_the_loop() {
    let m = Inline::new("fourbar-locks", FOURBAR_LOCKS);
    let v = m.variant("BOTH");
    let (l1, l3, lp) = (m.constant("L1"), m.constant("L3"), m.constant("LP"));
    let (m1, m2, m3, mp, g) = (m.constant("M1"), m.constant("M2"), m.constant("M3"), m.constant("MP"), m.constant("G"));
    for &(a, q4) in &[(1.0472, 0.3), (0.4, -1.0), (2.0, 2.5)] {
        let x = m.x(&[a, -a, a, q4], &[0.0; 4]);
        let e = m.eval(v, &x);
        assert!(e.udot.iter().all(|v| v.abs() < 1e-12), "at rest with both locks: u̇ = {:?}", e.udot);
        // Virtual motion along the loop with Q4 fixed (δQ1 = δ, δQ2 = -δ,
        // δQ3 = δ): crank and rocker turn by δ, coupler and pendulum
        // translate by L1 δ e⊥(a); only T1 works: T1 = ∂PE/∂δ.
        let tau1 = g * a.cos() * (m1 * l1 / 2.0 + m2 * l1 + m3 * (l1 - l3 / 2.0) + mp * l1);
        // δQ4 alone turns the pendulum (absolute angle Q1 + Q2 + Q4 = Q4).
        let tau4 = mp * g * lp / 2.0 * q4.cos();
        close(&format!("T1 at Q1={a}, Q4={q4}"), e.holding[0], tau1, 1e-12);
        close(&format!("T4 at Q1={a}, Q4={q4}"), e.holding[1], tau4, 1e-12);
    }
}

// ------------------------------------------------------------- projection

fn fourbar() -> &'static dyn System {
    &models::fourbar::Model
}

fn fourbar_x(q: &[f64], u: &[f64], t: f64) -> Vec<f64> {
    let info = fourbar().info();
    let mut x = vec![t];
    x.extend(q);
    x.extend(u);
    x.extend(&info.constant_defaults);
    x.extend(&info.input_defaults);
    x
}

/// After `project`, the positions and speeds meet the loop to 1e-12; the
/// position correction is the smallest (normal to the loop's manifold up to
/// second order) and the speed correction exactly the least-norm one.
#[test]
fn projection_lands_on_the_loop_by_the_smallest_correction() {
    let sys = fourbar();
    let info = sys.info();
    let fb = FOURBAR_LENGTHS;
    let mut set = ConstraintSet::new(sys, &info.constant_defaults);
    let mut rng = rng(5);
    for trial in 0..10 {
        let side = if trial % 3 == 0 { -1.0 } else { 1.0 };
        let (q0, u0) = FourBar::parallelogram(side * rng.random_range(0.5..2.6), rng.random_range(-3.0..3.0));
        let size = [1e-3, 1e-2][trial % 2];
        let mut y: Vec<f64> = q0.iter().chain(&u0).copied().collect();
        for v in &mut y {
            *v += size * rng.random_range(-1.0..1.0);
        }
        let before = y.clone();
        let p = set.project(0.0, &mut y, &[]).expect("projects");
        assert!(p.moved);
        let (q, u) = y.split_at(3);
        let gap = fb.gap(q);
        let rate = fb.gap_rate(q, u);
        assert!(gap[0].abs().max(gap[1].abs()) <= 1e-12, "trial {trial}: gap {gap:?} after projection");
        assert!(rate[0].abs().max(rate[1].abs()) <= 1e-12, "trial {trial}: gap rate {rate:?} after projection");
        assert!(p.position_residual <= 1e-12);
        // The manifold's tangent at the result: the null vector of ∂gap/∂q.
        let j = fb.jacobian(q);
        let tangent = cross(&j[0], &j[1]);
        let tangent = tangent.map(|v| v / norm(&tangent));
        let dq: Vec<f64> = (0..3).map(|k| y[k] - before[k]).collect();
        let along = dot3(&dq, &tangent).abs();
        assert!(along <= 2.0 * dot3(&dq, &dq), "trial {trial}: the position correction {dq:?} moves {along:e} along the loop (|dq| = {:e})", norm(&dq));
        // Speeds: the least-norm correction is normal to the tangent exactly,
        // and it restores A u = 0 (checked above).
        let du: Vec<f64> = (3..6).map(|k| y[k] - before[k]).collect();
        let along_u = dot3(&du, &tangent).abs();
        assert!(along_u <= 1e-12 * norm(&du).max(1.0), "trial {trial}: the speed correction {du:?} has {along_u:e} along the loop");
        // And it is the least-norm solution computed here: Aᵀ (A Aᵀ)⁻¹ (-A u⁻).
        let ub: Vec<f64> = before[3..].to_vec();
        let r = [-dot3(&j[0], &ub), -dot3(&j[1], &ub)];
        let g = [[dot3(&j[0], &j[0]), dot3(&j[0], &j[1])], [dot3(&j[1], &j[0]), dot3(&j[1], &j[1])]];
        let det = g[0][0] * g[1][1] - g[0][1] * g[1][0];
        let mu = [(g[1][1] * r[0] - g[0][1] * r[1]) / det, (g[0][0] * r[1] - g[1][0] * r[0]) / det];
        for k in 0..3 {
            close(&format!("trial {trial}: du{k}"), du[k], mu[0] * j[0][k] + mu[1] * j[1][k], 1e-12);
        }
    }
}

/// Projection in a variant keeps the held locks' relations and leaves a
/// coordinate the loop does not involve alone.
#[test]
fn projection_keeps_held_locks() {
    let m = Inline::new("fourbar-locks", FOURBAR_LOCKS);
    let info = m.it.info();
    let swing = info.locks.iter().position(|l| l.name == "SWING").unwrap();
    let crank = info.locks.iter().position(|l| l.name == "CRANKLOCK").unwrap();
    let consts: Vec<f64> = m.it.layout.constants.iter().map(|(_, v)| *v).collect();
    let mut set = ConstraintSet::new(&m.it, &consts);
    let fb = FOURBAR_LENGTHS;
    for held in [vec![swing], vec![crank, swing]] {
        let (q, u) = FourBar::parallelogram(0.8, 1.5);
        let mut y = vec![q[0] + 3e-3, q[1] - 2e-3, q[2] + 1e-3, 0.7, u[0] + 0.05, u[1] - 0.02, u[2] + 0.03, 0.9];
        set.project(0.0, &mut y, &held).expect("projects");
        let (q, u) = y.split_at(4);
        let gap = fb.gap(q);
        let rate = fb.gap_rate(&q[..3], &u[..3]);
        assert!(gap[0].abs().max(gap[1].abs()) <= 1e-12, "gap {gap:?}");
        assert!(rate[0].abs().max(rate[1].abs()) <= 1e-12, "gap rate {rate:?}");
        assert_eq!(y[3], 0.7, "Q4 is in no constraint");
        assert!((u[3] + u[1]).abs() <= 1e-12, "lock SWING: U4 + U2 = {}", u[3] + u[1]);
        if held.contains(&crank) {
            assert!(u[0].abs() <= 1e-12, "lock CRANKLOCK: U1 = {}", u[0]);
            assert!(u.iter().all(|v| v.abs() <= 1e-12), "the loop with the crank held cannot move: {u:?}");
        }
        let r = set.residuals(0.0, &y);
        assert!(r.position <= 1e-12 && r.velocity <= 1e-12, "{r:?}");
    }
}

/// Largest loop gap (closed form) over a recorded trajectory.
fn max_gap<'a>(fb: &FourBar, samples: impl Iterator<Item = &'a [f64]>) -> f64 {
    samples.map(|y| fb.gap(&y[..3])).fold(0.0f64, |m, g| m.max(g[0].abs()).max(g[1].abs()))
}

/// `simulate` keeps the crank-rocker on its loop over 2 s at the default
/// tolerance; the same equations integrated by the same method without
/// projection drift off it by orders of magnitude more.
#[test]
fn simulate_projects_and_plain_integration_drifts() {
    let m = grashof();
    let fb = GRASHOF_LENGTHS;
    let (q, u) = fb.closed(1.0, 2.0);
    let x0 = m.x(&q, &u);
    let sim = simulate(&m.it, &x0, &SimulateOptions { variant: 0, t_end: 2.0, method: Method::DEFAULT, record: true }).expect("simulates");
    let projected = max_gap(&fb, sim.trajectory.iter().map(|s| s.y.as_slice()));
    assert!(sim.constraint_residual_max <= 1e-9, "reported residual {:e}", sim.constraint_residual_max);
    assert!(projected <= 1e-9, "largest gap over the recorded steps {projected:e}");
    let turned = sim.trajectory.iter().map(|s| s.y[0]).fold(f64::NEG_INFINITY, f64::max) - q[0];
    // The same method, not projecting.
    let Method::Rosenbrock { rtol, atol } = Method::DEFAULT else { panic!("the default is ROS34PW2") };
    let mut ode = Ode::new(&m.it, 0, &[]);
    let mut y: Vec<f64> = q.iter().chain(&u).copied().collect();
    let mut integ = Ros34Pw2::new(y.len(), Ros34Pw2Options { rtol, atol, warm_restart: true, ..Default::default() });
    let mut drift = 0.0f64;
    let stop = integ
        .solve(&mut ode, 0.0, &mut y, 2.0, &mut [], &mut |_t: f64, y: &[f64]| {
            let g = fb.gap(&y[..3]);
            drift = drift.max(g[0].abs()).max(g[1].abs());
        })
        .expect("integrates");
    assert!(matches!(stop, StopReason::Reached));
    eprintln!("crank-rocker over 2 s (crank turned {turned:.2} rad): gap {projected:e} m projected ({} steps), {drift:e} m without", sim.steps);
    assert!(drift > 1e3 * projected.max(1e-13) && drift > 1e-8, "projection should be doing the work: {drift:e} without vs {projected:e} with");
}

/// With no damping the crank-rocker keeps `ke + pe` (computed here from the
/// geometry) to 1e-10 over 1 s with a tight Dormand–Prince and projection.
#[test]
fn fourbar_conserves_energy_with_projection() {
    let m = grashof();
    let fb = GRASHOF_LENGTHS;
    let (q, u) = fb.closed(1.0, 2.0);
    let x0 = m.x(&q, &u);
    let method = Method::DormandPrince { rtol: 1e-11, atol: 1e-13 };
    let sim = simulate(&m.it, &x0, &SimulateOptions { variant: 0, t_end: 1.0, method, record: true }).expect("simulates");
    let e0 = fb.energy(&sim.trajectory[0].y);
    close("energy_initial", sim.energy_initial, e0, 1e-13);
    close("energy_final", sim.energy_final, fb.energy(&sim.trajectory.last().unwrap().y), 1e-13);
    let worst = sim.trajectory.iter().map(|s| (fb.energy(&s.y) - e0).abs()).fold(0.0, f64::max) / e0.abs();
    eprintln!("crank-rocker: energy drift {worst:e} over 1 s ({} steps)", sim.steps);
    assert!(worst <= 1e-10, "relative energy drift {worst:e}");
    assert!(max_gap(&fb, sim.trajectory.iter().map(|s| s.y.as_slice())) <= 1e-12);
}

// --------------------------------------------------------------- assembly

/// From a perturbed guess with the crank's angle and speed held, `assemble`
/// closes the loop to 1e-12 at both levels and leaves the held values alone.
#[test]
fn assemble_closes_the_loop_around_held_values() {
    let sys = fourbar();
    let info = sys.info();
    let fb = FOURBAR_LENGTHS;
    let mut rng = rng(21);
    for trial in 0..6 {
        let (q, u) = FourBar::parallelogram(rng.random_range(0.6..2.5), rng.random_range(-3.0..3.0));
        let guess_q = [q[0], q[1] + rng.random_range(-0.1..0.1), q[2] + rng.random_range(-0.1..0.1)];
        let guess_u = [u[0], u[1] + rng.random_range(-0.5..0.5), u[2] + rng.random_range(-0.5..0.5)];
        let x0 = fourbar_x(&guess_q, &guess_u, 0.1);
        let a = assemble(sys, &x0, &["Q1".to_string(), "U1".to_string()], 0).expect("assembles");
        assert_eq!(a.x[1], x0[1], "held Q1 moved");
        assert_eq!(a.x[4], x0[4], "held U1 moved");
        assert_eq!(a.x[0], x0[0]);
        assert_eq!(&a.x[7..], &x0[7..], "constants and inputs are the guess's");
        let (q, u) = (&a.x[1..4], &a.x[4..7]);
        let gap = fb.gap(q);
        let rate = fb.gap_rate(q, u);
        assert!(gap[0].abs().max(gap[1].abs()) <= 1e-12, "trial {trial}: gap {gap:?}");
        assert!(rate[0].abs().max(rate[1].abs()) <= 1e-12, "trial {trial}: gap rate {rate:?}");
        assert!(a.residuals.position <= 1e-12 && a.residuals.velocity <= 1e-12, "{:?}", a.residuals);
        // It finds the parallelogram branch the guess was near.
        close("Q2", q[1], -q[0], 1e-9);
        close("U2", u[1], -u[0], 1e-9);
    }
    // A held name the model lacks.
    let x0 = fourbar_x(&info.initial_q, &info.initial_u, 0.0);
    match assemble(sys, &x0, &["Q9".to_string()], 0) {
        Err(AssembleError::Unknown { name, .. }) => assert_eq!(name, "Q9"),
        other => panic!("expected Unknown, got {other:?}"),
    }
}

/// A loop too long to close is `NoConvergence` naming the row it misses.
#[test]
fn assemble_reports_an_unreachable_loop() {
    let text = std::fs::read_to_string(models_dir().join("teaching/fourbar.gmodel")).unwrap().replace("L0 = 0.6 m", "L0 = 2 m");
    let m = Inline::new("fourbar-long", &text);
    let x0 = m.x(&[1.0, -1.0, 1.0], &[0.0; 3]);
    match assemble(&m.it, &x0, &[], 0) {
        Err(AssembleError::Constraints(ConstraintError::NoConvergence { row, residual, unit, .. })) => {
            assert_eq!(row, "`CLOSE_X`", "the loop misses along N1");
            // C reaches at most 0.3 + 0.6 + 0.3 m from O, the pin is 2 m away.
            assert!((0.8..1.0).contains(&residual), "residual {residual}");
            assert_eq!(unit, "m");
        }
        other => panic!("expected NoConvergence, got {other:?}"),
    }
}

/// Holding too much: every coordinate is `NothingFree`; two of the four-bar's
/// three (one left, two rows to close) is `Singular` over the free
/// coordinates, with the holding named as the likely cause.
#[test]
fn assemble_names_too_many_held_coordinates() {
    let sys = fourbar();
    let (q, u) = FourBar::parallelogram(1.0, 0.5);
    let x0 = fourbar_x(&[q[0], q[1] + 0.05, q[2]], &u, 0.0);
    let hold = |names: &[&str]| names.iter().map(|n| n.to_string()).collect::<Vec<_>>();
    match assemble(sys, &x0, &hold(&["Q1", "Q2", "Q3"]), 0) {
        Err(AssembleError::Constraints(e @ ConstraintError::NothingFree { .. })) => {
            let msg = e.to_string();
            assert!(msg.contains("every coordinate is held") && msg.contains("`CLOSE_X`") && msg.contains("`CLOSE_Y`"), "{msg}");
        }
        other => panic!("expected NothingFree, got {other:?}"),
    }
    match assemble(sys, &x0, &hold(&["Q1", "Q2"]), 0) {
        Err(AssembleError::Constraints(e @ ConstraintError::Singular { level: "position", rank: 1, rows: 2, held: true, .. })) => {
            let msg = e.to_string();
            assert!(msg.contains("over the free coordinates") && msg.contains("the coordinates held leave the loop unclosable"), "{msg}");
        }
        other => panic!("expected Singular with held coordinates, got {other:?}"),
    }
}

/// A constraint written twice is `Singular`, naming both, at the position
/// level (assembly) and the velocity level (the rank check of a run).
#[test]
fn duplicated_constraints_are_singular_and_named() {
    let text = std::fs::read_to_string(models_dir().join("teaching/fourbar.gmodel"))
        .unwrap()
        .replace("constrain CLOSE_Y:", "constrain AGAIN_X: dot(P_GROUNDPIN_C>, N1>) = 0\nconstrain CLOSE_Y:");
    let m = Inline::new("fourbar-twice", &text);
    let (q, u) = FourBar::parallelogram(1.0, 0.5);
    let x0 = m.x(&q, &u);
    let named = |rows: &str| {
        assert!(rows.contains("`CLOSE_X`") && rows.contains("`AGAIN_X`"), "{rows}");
        assert!(!rows.contains("CLOSE_Y"), "CLOSE_Y is independent: {rows}");
    };
    match assemble(&m.it, &x0, &[], 0) {
        Err(AssembleError::Constraints(ConstraintError::Singular { level, rank, rows, rows_named, .. })) => {
            assert_eq!((level, rank, rows), ("position", 2, 3));
            named(&rows_named);
        }
        other => panic!("expected Singular, got {other:?}"),
    }
    let consts: Vec<f64> = m.it.layout.constants.iter().map(|(_, v)| *v).collect();
    let mut set = ConstraintSet::new(&m.it, &consts);
    let y: Vec<f64> = q.iter().chain(&u).copied().collect();
    match set.check_rank(0.0, &y, &[]) {
        Err(ConstraintError::Singular { level, rank, rows, rows_named, .. }) => {
            assert_eq!((level, rank, rows), ("velocity", 2, 3));
            named(&rows_named);
        }
        other => panic!("expected Singular, got {other:?}"),
    }
    // A run refuses to start there.
    let err = simulate(&m.it, &x0, &SimulateOptions { variant: 0, t_end: 0.1, method: Method::DEFAULT, record: false }).unwrap_err();
    assert!(matches!(err, DriveError::Constraints(ConstraintError::Singular { level: "velocity", .. })), "{err:?}");
}

// ----------------------------------------------------------- simulate API

/// A start off the loop is refused, naming the worst row and its level; an
/// end before the start is an error; a recorded run starts at the state's
/// time and ends at `t_end`.
#[test]
fn simulate_checks_its_start_and_records_from_t0_to_t_end() {
    let m = grashof();
    let sys: &dyn System = &m.it;
    let fb = GRASHOF_LENGTHS;
    let x_at = |q: &[f64], u: &[f64], t: f64| {
        let mut x = m.x(q, u);
        x[0] = t;
        x
    };
    let opts = |t_end: f64| SimulateOptions { variant: 0, t_end, method: Method::DEFAULT, record: true };
    let (q, u) = fb.closed(0.7, 1.5);
    // Off at the position level.
    let bad_q = [q[0], q[1] + 1e-4, q[2]];
    let gap = fb.gap(&bad_q);
    let worst = if gap[0].abs() > gap[1].abs() { "`CLOSE_X`" } else { "`CLOSE_Y`" };
    match simulate(sys, &x_at(&bad_q, &u, 0.0), &opts(0.1)) {
        Err(DriveError::Inconsistent { row, level, residual, .. }) => {
            assert_eq!((row.as_str(), level), (worst, "position"));
            close("residual", residual, gap[0].abs().max(gap[1].abs()), 1e-12);
        }
        other => panic!("expected Inconsistent, got {other:?}"),
    }
    // Off at the velocity level only.
    let bad_u = [u[0], u[1] + 1e-3, u[2]];
    let rate = fb.gap_rate(&q, &bad_u);
    let worst = if rate[0].abs() > rate[1].abs() { "`CLOSE_X`" } else { "`CLOSE_Y`" };
    match simulate(sys, &x_at(&q, &bad_u, 0.0), &opts(0.1)) {
        Err(DriveError::Inconsistent { row, level, residual, .. }) => {
            assert_eq!((row.as_str(), level), (worst, "velocity"));
            close("residual", residual, rate[0].abs().max(rate[1].abs()), 1e-12);
        }
        other => panic!("expected Inconsistent, got {other:?}"),
    }
    // Within the consistency tolerance: accepted, and projected at once.
    let near_q = [q[0], q[1] + 1e-10, q[2]];
    let near = simulate(sys, &x_at(&near_q, &u, 0.0), &opts(0.01)).expect("a start within 1e-8 runs");
    assert!(max_gap(&fb, near.trajectory[1..].iter().map(|s| s.y.as_slice())) <= 1e-12);
    // An end before the start, or not finite.
    let err = simulate(sys, &x_at(&q, &u, 0.5), &opts(0.2)).unwrap_err();
    assert!(matches!(err, DriveError::Controls(_)), "{err:?}");
    let err = simulate(sys, &x_at(&q, &u, 0.0), &opts(f64::NAN)).unwrap_err();
    assert!(matches!(err, DriveError::Controls(_)), "{err:?}");
    // Recorded from t0 to t_end.
    let sim = simulate(sys, &x_at(&q, &u, 0.25), &opts(0.75)).expect("simulates");
    let (first, last) = (sim.trajectory.first().unwrap(), sim.trajectory.last().unwrap());
    assert_eq!(first.t, 0.25);
    assert_eq!(first.y, [q.as_slice(), u.as_slice()].concat());
    assert_eq!(last.t, 0.75);
    assert_eq!(sim.x_end[0], 0.75);
    assert_eq!(&sim.x_end[1..7], last.y.as_slice());
    assert_eq!(sim.steps + 1, sim.trajectory.len());
    assert!(sim.trajectory.windows(2).all(|w| w[1].t > w[0].t), "times increase");
    // Without recording, the same end.
    let quiet = simulate(sys, &x_at(&q, &u, 0.25), &SimulateOptions { record: false, ..opts(0.75) }).unwrap();
    assert!(quiet.trajectory.is_empty());
    assert_eq!(quiet.x_end, sim.x_end);
}
