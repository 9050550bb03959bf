//! Property tests of the expression engine: canonicalization never changes a
//! value, derivatives agree with finite differences, time derivatives agree
//! with differences along a trajectory, and the mass matrix of the reference
//! model is the quadratic form of its kinetic energy, positive definite.

use codegen::expr::{Arena, ExprId, Sym};
use codegen::program::Program;
use codegen::tape::Tape;
use proptest::prelude::*;

/// A random expression tree, evaluated directly and built in the arena.
#[derive(Clone, Debug)]
enum T {
    X(u32),
    C(f64),
    Add(Box<T>, Box<T>),
    Sub(Box<T>, Box<T>),
    Mul(Box<T>, Box<T>),
    Div(Box<T>, Box<T>),
    Sin(Box<T>),
    Cos(Box<T>),
    Pow(Box<T>, i32),
    SqrtSq(Box<T>),
}

fn tree() -> impl Strategy<Value = T> {
    let leaf = prop_oneof![(0u32..3).prop_map(T::X), (-3.0f64..3.0).prop_map(T::C), Just(T::C(0.0)), Just(T::C(1.0))];
    leaf.prop_recursive(6, 64, 2, |inner| {
        prop_oneof![
            (inner.clone(), inner.clone()).prop_map(|(a, b)| T::Add(Box::new(a), Box::new(b))),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| T::Sub(Box::new(a), Box::new(b))),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| T::Mul(Box::new(a), Box::new(b))),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| T::Div(Box::new(a), Box::new(b))),
            inner.clone().prop_map(|a| T::Sin(Box::new(a))),
            inner.clone().prop_map(|a| T::Cos(Box::new(a))),
            (inner.clone(), -3i32..4).prop_map(|(a, n)| T::Pow(Box::new(a), n)),
            inner.prop_map(|a| T::SqrtSq(Box::new(a))),
        ]
    })
}

fn value(t: &T, x: &[f64]) -> f64 {
    match t {
        T::X(i) => x[*i as usize],
        T::C(c) => *c,
        T::Add(a, b) => value(a, x) + value(b, x),
        T::Sub(a, b) => value(a, x) - value(b, x),
        T::Mul(a, b) => value(a, x) * value(b, x),
        T::Div(a, b) => value(a, x) / value(b, x),
        T::Sin(a) => value(a, x).sin(),
        T::Cos(a) => value(a, x).cos(),
        T::Pow(a, n) => value(a, x).powi(*n),
        T::SqrtSq(a) => (value(a, x).powi(2) + 1.0).sqrt(),
    }
}

fn build(t: &T, a: &mut Arena) -> ExprId {
    match t {
        T::X(i) => a.sym(Sym::Coord(*i)),
        T::C(c) => a.num(*c),
        T::Add(p, q) => {
            let (x, y) = (build(p, a), build(q, a));
            a.add(x, y)
        }
        T::Sub(p, q) => {
            let (x, y) = (build(p, a), build(q, a));
            a.sub(x, y)
        }
        T::Mul(p, q) => {
            let (x, y) = (build(p, a), build(q, a));
            a.mul(x, y)
        }
        T::Div(p, q) => {
            let (x, y) = (build(p, a), build(q, a));
            a.div(x, y)
        }
        T::Sin(p) => {
            let x = build(p, a);
            a.sin(x)
        }
        T::Cos(p) => {
            let x = build(p, a);
            a.cos(x)
        }
        T::Pow(p, n) => {
            let x = build(p, a);
            a.powi(x, *n)
        }
        T::SqrtSq(p) => {
            let x = build(p, a);
            let x2 = a.powi(x, 2);
            let one = a.one();
            let s = a.add(x2, one);
            a.sqrt(s)
        }
    }
}

fn eval(a: &Arena, e: ExprId, x: &[f64]) -> f64 {
    let mut memo = Default::default();
    a.eval(e, &mut |s| match s {
        Sym::Coord(i) => x[i as usize],
        Sym::Speed(i) => x[3 + i as usize],
        Sym::SpeedDot(i) => x[6 + i as usize],
        _ => f64::NAN,
    }, &mut memo)
}

/// Whether `t` at `x` is a value the canonical form must reproduce: every
/// intermediate finite and at most 1e6, and no division by (nearly) zero —
/// `0/(1/0)` is 0 evaluated as built but undefined, and the canonical form
/// rightly need not agree. Cases that are not are skipped with
/// `prop_assume!`, so proptest counts them and fails the test when too many
/// are (its global reject limit) instead of passing silently.
fn well_conditioned(t: &T, x: &[f64]) -> bool {
    let ok = |v: f64| v.is_finite() && v.abs() <= 1e6;
    let sub = match t {
        T::X(_) | T::C(_) => true,
        T::Add(a, b) | T::Sub(a, b) | T::Mul(a, b) => well_conditioned(a, x) && well_conditioned(b, x),
        T::Div(a, b) => well_conditioned(a, x) && well_conditioned(b, x) && value(b, x).abs() >= 1e-6,
        T::Pow(a, n) => well_conditioned(a, x) && (*n >= 0 || value(a, x).abs() >= 1e-6),
        T::Sin(a) | T::Cos(a) | T::SqrtSq(a) => well_conditioned(a, x),
    };
    sub && ok(value(t, x))
}

/// `a` and `b` agree to `tol` relative to their size (plus `tol` absolute);
/// a non-finite `b` never agrees with a finite `a`.
fn agree(a: f64, b: f64, tol: f64) -> bool {
    b.is_finite() && (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, .. ProptestConfig::default() })]

    #[test]
    fn simplification_never_changes_a_value(t in tree(), x in prop::array::uniform3(-2.0f64..2.0)) {
        let mut a = Arena::new();
        let e = build(&t, &mut a);
        prop_assume!(well_conditioned(&t, &x));
        let direct = value(&t, &x);
        let canon = eval(&a, e, &x);
        prop_assert!(agree(direct, canon, 1e-9), "{direct} vs {canon}");
        // Building it again gives the same node.
        let e2 = build(&t, &mut a);
        prop_assert_eq!(e, e2);
    }

    #[test]
    fn derivatives_match_finite_differences(t in tree(), x in prop::array::uniform3(-2.0f64..2.0), i in 0u32..3) {
        let mut a = Arena::new();
        let e = build(&t, &mut a);
        let d = a.diff(e, Sym::Coord(i));
        let h = 1e-6;
        let (mut xp, mut xm) = (x, x);
        xp[i as usize] += h;
        xm[i as usize] -= h;
        let (fp, fm) = (value(&t, &xp), value(&t, &xm));
        let fd = (fp - fm) / (2.0 * h);
        let exact = eval(&a, d, &x);
        // Skip where the function is too curved for central differences.
        let (fp2, fm2) = ({ let mut y = x; y[i as usize] += 2.0 * h; value(&t, &y) }, { let mut y = x; y[i as usize] -= 2.0 * h; value(&t, &y) });
        let fd2 = (fp2 - fm2) / (4.0 * h);
        // Central differences lose |f|·1e-10 to roundoff: skip large values.
        prop_assume!(well_conditioned(&t, &xp) && well_conditioned(&t, &xm) && (fd - fd2).abs() < 1e-6 * (1.0 + fd.abs()) && value(&t, &x).abs() < 1e3);
        prop_assert!(agree(fd, exact, 1e-5), "exact {exact} vs fd {fd}");
    }

    #[test]
    fn time_derivatives_follow_trajectories(t in tree(), q0 in prop::array::uniform3(-1.0f64..1.0), u0 in prop::array::uniform3(-1.0f64..1.0), ud in prop::array::uniform3(-1.0f64..1.0)) {
        // q' = u, u' = ud: q(t) = q0 + u0 t + ud t²/2.
        let mut a = Arena::new();
        let e = build(&t, &mut a);
        let qdot: Vec<ExprId> = (0..3).map(|i| a.sym(Sym::Speed(i))).collect();
        let mut td = codegen::diff::TimeDerivative::new(qdot, true);
        let d = td.dt(&mut a, e);
        let at = |s: f64| -> [f64; 3] { std::array::from_fn(|i| q0[i] + u0[i] * s + 0.5 * ud[i] * s * s) };
        let h = 1e-6;
        let fd = (value(&t, &at(h)) - value(&t, &at(-h))) / (2.0 * h);
        let mut x = [0.0; 9];
        x[..3].copy_from_slice(&q0);
        x[3..6].copy_from_slice(&u0);
        x[6..].copy_from_slice(&ud);
        let exact = eval(&a, d, &x);
        let fd2 = (value(&t, &at(2.0 * h)) - value(&t, &at(-2.0 * h))) / (4.0 * h);
        prop_assume!(well_conditioned(&t, &at(h)) && well_conditioned(&t, &at(-h)) && (fd - fd2).abs() < 1e-6 * (1.0 + fd.abs()) && value(&t, &at(0.0)).abs() < 1e3);
        prop_assert!(agree(fd, exact, 1e-5), "exact {exact} vs fd {fd}");
    }
}

/// The mass matrix the program stores as its lower triangle is the quadratic
/// form of the kinetic energy, which the model computes separately from the
/// bodies' velocities (`KE = ½ uᵀ M u` for every `u` determines all of
/// `M`, upper triangle included), and it is positive definite.
#[test]
fn golfer6_mass_matrix_is_the_kinetic_energy_form_and_positive_definite() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/golfer6.gmodel");
    let m = model_dsl::compile_path(&path).unwrap().model;
    let eq = codegen::derive(&m).unwrap();
    let v = &eq.variants[0];
    let n = eq.layout.speeds.len();
    // The first n(n+1)/2 bindings of a program are the mass matrix's lower triangle.
    let nm = n * (n + 1) / 2;
    let p = Program { bindings: v.program.bindings.clone(), outputs: v.program.bindings[..nm].to_vec() };
    let tape = Tape::build(&eq.arena, &p, nm, &eq.layout, eq.layout.n_inputs()).unwrap();
    let energy = Tape::build(&eq.arena, &eq.energy, 2, &eq.layout, eq.layout.n_inputs()).unwrap();
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
    for _ in 0..200 {
        let mut x = vec![0.0];
        x.extend(eq.layout.coordinates.iter().map(|_| rng.random_range(-3.14..3.14)));
        x.extend(eq.layout.speeds.iter().map(|_| 0.0));
        x.extend(eq.layout.constants.iter().map(|(_, v)| *v));
        x.extend(eq.layout.inputs.iter().map(|_| 0.0));
        let mut regs = vec![0.0; tape.scratch_len()];
        let mut out = vec![0.0; nm];
        tape.eval(&x, &mut regs, &mut out);
        let mut mm = nalgebra::DMatrix::zeros(n, n);
        let mut k = 0;
        for i in 0..n {
            for j in 0..=i {
                mm[(i, j)] = out[k];
                mm[(j, i)] = out[k];
                k += 1;
            }
        }
        // Against the kinetic energy at random speeds.
        let mut regs = vec![0.0; energy.scratch_len()];
        let mut ke = [0.0; 2];
        for _ in 0..4 {
            let u = nalgebra::DVector::from_fn(n, |_, _| rng.random_range(-10.0..10.0));
            let s0 = 1 + eq.layout.coordinates.len();
            x[s0..s0 + n].copy_from_slice(u.as_slice());
            energy.eval(&x, &mut regs, &mut ke);
            let form = 0.5 * (u.transpose() * &mm * &u)[(0, 0)];
            assert!((form - ke[0]).abs() <= 1e-10 * ke[0].abs(), "½uᵀMu = {form} vs KE = {}", ke[0]);
        }
        let eig = mm.clone().symmetric_eigen().eigenvalues;
        let min = eig.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(min > 0.0, "mass matrix not positive definite: smallest eigenvalue {min}");
    }
}
