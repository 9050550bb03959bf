//! The whole pipeline on the bundled models: every model checks and derives;
//! locked variants against the free model; given against derived kinematics.

use gsim_tests::*;
use codegen::Interpreter;

/// Every bundled model checks and derives, and in every variant without
/// locks its accelerations satisfy the power balance `d(KE + PE)/dt = P` at
/// random states, `P` the power of the non-conservative loads — which a
/// wrong mass matrix, a missing or extra applied load, or a wrong
/// acceleration term breaks. (The balance is blind to workless terms; the
/// oracle of codegen/tests/equations.rs and the top's tests in physics.rs
/// see those.) Models with configuration constraints are excluded: a random
/// state violates them; tests/closed_loops.rs checks those on assembled
/// states.
#[test]
fn every_bundled_model_derives_equations_that_balance_power() {
    let mut balanced = Vec::new();
    for path in model_files() {
        let base = compile_text(&path, None);
        let interp = Interpreter::new(&base).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut r = rng(1);
        for v in 0..interp.variant_names.len() {
            let x = random_inputs(&interp, &mut r);
            let e = eval(&interp, v, &x);
            assert!(e.udot.iter().all(|x| x.is_finite()), "{}: {} not finite", path.display(), interp.variant_names[v]);
        }
        if !base.constraints.is_empty() {
            continue;
        }
        // The same model with its energy and power as outputs.
        let text = std::fs::read_to_string(&path).unwrap() + "\noutput ZZKE = ke(), ZZPE = pe(), ZZPOWER = power()\n";
        let m = compile_text(&path, Some(&text));
        let interp = Interpreter::new(&m).unwrap();
        let at = |name: &str| interp.layout.outputs.iter().position(|o| o == name).unwrap();
        let (ke, pe, power) = (at("ZZKE"), at("ZZPE"), at("ZZPOWER"));
        let (nq, nu) = (interp.layout.coordinates.len(), interp.layout.speeds.len());
        for (vi, v) in m.variants.iter().enumerate() {
            if !v.locks.is_empty() {
                continue;
            }
            for _ in 0..10 {
                // Smaller states than random_inputs', for a finite difference
                // that the stiff shaft does not swamp.
                let mut x = random_inputs(&interp, &mut r);
                for xi in &mut x[1..1 + nq + nu] {
                    *xi *= 0.1;
                }
                let e = eval(&interp, vi, &x);
                let energy = |h: f64| {
                    let mut y = x.clone();
                    y[0] += h;
                    for (k, d) in e.qdot.iter().chain(&e.udot).enumerate() {
                        y[1 + k] += h * d;
                    }
                    let o = eval(&interp, vi, &y).outputs;
                    o[ke] + o[pe]
                };
                let rate = |h: f64| (energy(h) - energy(-h)) / (2.0 * h);
                let (h, p) = (1e-6, e.outputs[power]);
                let (d1, d2) = (rate(h), rate(2.0 * h));
                // The scale of the terms that cancel in the balance.
                let scale = p.abs().max(d1.abs()).max((e.outputs[ke] + e.outputs[pe].abs()) * 1e-3).max(1e-12);
                let err = (d1 - p).abs();
                assert!(
                    err <= 1e-6 * scale + 4.0 * (d1 - d2).abs(),
                    "{}, {}: d(KE+PE)/dt = {d1} (or {d2} with twice the step) but the power is {p}",
                    path.display(),
                    v.name
                );
            }
            balanced.push(format!("{} {}", path.file_name().unwrap().to_string_lossy(), v.name));
        }
    }
    eprintln!("power balance checked for {} variants: {balanced:?}", balanced.len());
    for expected in ["golfer6.gmodel EQNS1", "golfer6-rigid.gmodel EQNS1", "top.gmodel", "golfer-shaft12.gmodel EQNS1", "golfer7-pelvis.gmodel"] {
        assert!(balanced.iter().any(|b| b.starts_with(expected)), "{expected} not checked: {balanced:?}");
    }
}

/// The holding torques a locked variant reports, fed as inputs to the free
/// variant at the same state, give accelerations that satisfy the locks and
/// equal the locked variant's.
#[test]
fn locked_variants_agree_with_the_free_model_driven_by_their_holding_torques() {
    let m = model("golfer6.gmodel");
    let interp = Interpreter::new(&m).unwrap();
    let free = interp.variant_names.iter().position(|n| n == "EQNS1").unwrap();
    let mut r = rng(7);
    for (vi, v) in m.variants.iter().enumerate() {
        if v.locks.is_empty() {
            continue;
        }
        for _ in 0..50 {
            let mut x = random_inputs(&interp, &mut r);
            // The state the lock implies: U2 = U1 for the shoulder, U3 = U4 = 0 for the others.
            for l in &v.locks {
                let lock = &m.locks[l.index()];
                let dep = speed_slot(&interp, &m.speeds[lock.speed.index()].name);
                x[dep] = match m.locks[l.index()].name.as_str() {
                    "SHOULDER" => x[speed_slot(&interp, "U1")],
                    _ => 0.0,
                };
                x[input_slot(&interp, &m.inputs[lock.held_by.index()].name)] = 0.0;
            }
            let locked = eval(&interp, vi, &x);
            let mut xf = x.clone();
            for (k, l) in v.locks.iter().enumerate() {
                let lock = &m.locks[l.index()];
                xf[input_slot(&interp, &m.inputs[lock.held_by.index()].name)] = locked.holding[k];
            }
            let freed = eval(&interp, free, &xf);
            let d = rel_diff(&locked.udot, &freed.udot);
            assert!(d < 1e-10, "{}: free model with holding torques differs by {d:e}", v.name);
            let u = |name: &str, e: &Eval| e.udot[interp.layout.speeds.iter().position(|n| n == name).unwrap()];
            let scale = freed.udot.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            for l in &v.locks {
                let lock = &m.locks[l.index()];
                let dep = u(&m.speeds[lock.speed.index()].name, &freed);
                let implied = if lock.name == "SHOULDER" { u("U1", &freed) } else { 0.0 };
                assert!((dep - implied).abs() <= 1e-10 * scale, "{}: lock {} violated: {dep} vs {implied}", v.name, lock.name);
            }
            assert!(locked.outputs.iter().zip(&freed.outputs).all(|(a, b)| (a - b).abs() <= 1e-9 * (1.0 + a.abs())), "{}: outputs differ", v.name);
        }
    }
}

/// Writing velocities out explicitly (`V_P_N> = V_Q_N> + dt(P_Q_P>, N)`) or dropping
/// the given angular velocities (deriving them from the rotations) gives the
/// same equations.
#[test]
fn given_and_derived_kinematics_give_the_same_equations() {
    let path = models_dir().join("golfer6.gmodel");
    let text = std::fs::read_to_string(&path).unwrap();
    let base = compile_text(&path, None);
    let mut explicit = text.clone();
    // Each point's velocity from its parent's (so the grip slip U13-U15,
    // given at P2B, still reaches the club's points).
    for p in &base.points {
        if let (None, Some((parent, _))) = (&p.velocity, &p.position) {
            let q = &base.points[parent.index()].name;
            explicit.push_str(&format!("V_{0}_N> = V_{1}_N> + dt(P_{1}_{0}>, N)\n", p.name, q));
        }
    }
    // Derived angular velocities: drop the given ones, except W_C_B (it
    // carries the auxiliary speeds that expose the grip torques).
    let derived: String = text
        .lines()
        .filter(|l| !(l.starts_with("W_") && !l.starts_with("W_C_B>")))
        .map(|l| format!("{l}\n"))
        .collect();
    let a = Interpreter::new(&base).unwrap();
    let b = Interpreter::new(&compile_text(&path, Some(&explicit))).unwrap();
    let c = Interpreter::new(&compile_text(&path, Some(&derived))).unwrap();
    let mut r = rng(11);
    for v in 0..a.variant_names.len() {
        for _ in 0..20 {
            let x = random_inputs(&a, &mut r);
            let (ea, eb, ec) = (eval(&a, v, &x), eval(&b, v, &x), eval(&c, v, &x));
            for (name, other) in [("explicit velocities", &eb), ("derived angular velocities", &ec)] {
                assert!(rel_diff(&ea.udot, &other.udot) < 1e-12, "{name}: u' differ");
                assert!(rel_diff(&ea.holding, &other.holding) < 1e-12, "{name}: holding differ");
                assert!(rel_diff(&ea.reactions, &other.reactions) < 1e-11, "{name}: reactions differ");
                assert!(rel_diff(&ea.outputs, &other.outputs) < 1e-11, "{name}: outputs differ");
            }
        }
    }
}

/// Appendix B's grouping of the 12-segment club gives Appendix C's INPUT
/// lines (Table 2.1.1.1) to the digits printed there.
#[test]
fn shaftspecs_reproduces_the_four_segment_club() {
    let m = model("shaftspecs.gmodel");
    let interp = Interpreter::new(&m).unwrap();
    let mut x = vec![0.0];
    x.extend(m.coordinates.iter().map(|c| c.initial));
    x.extend(m.speeds.iter().map(|s| s.initial));
    x.extend(m.constants.iter().map(|c| c.value));
    let e = eval(&interp, 0, &x);
    let out = |name: &str| e.outputs[interp.layout.outputs.iter().position(|o| o == name).unwrap()];
    // (output, value printed in Appendix C, digits after the decimal point)
    let printed = [
        ("MC4", 0.53385, 5),
        ("MD4", 0.021, 3),
        ("ME4", 0.0201, 4),
        ("MF4", 0.2129, 4),
        ("L5D", 0.05550716, 8),
        ("L7D", 0.1490476, 7),
        ("L9D", 0.149005, 6),
        ("L11D", 0.2174025, 7),
        ("L13D", 0.05166745, 8),
        ("L14D", 0.04697041, 8),
        ("IC1D", 0.0006287, 7),
        ("IC2D", 0.001181059, 9),
        ("IC3D", 0.001181059, 9),
        ("ID1D", 0.0000009, 7),
        ("ID2D", 0.000157931, 9),
        ("IE1D", 0.00000051, 8),
        ("IE2D", 0.0001509901, 10),
        ("IF1D", 0.0004199793, 10),
        ("IF2D", 0.0006621033, 10),
        ("IF3D", 0.0008792326, 10),
    ];
    for (name, value, digits) in printed {
        let got = out(name);
        let half_ulp = 0.5 * 10f64.powi(-digits) * (1.0 + 1e-9);
        assert!((got - value).abs() <= half_ulp, "{name}: {got} does not round to {value}");
    }
}

/// club4.gmodel repeats golfer6's club: the shared constants must agree.
#[test]
fn club4_and_golfer6_share_their_club() {
    let (g, c) = (model("golfer6.gmodel"), model("club4.gmodel"));
    let mut shared = 0;
    for k in &c.constants {
        if let Some(j) = g.constant(&k.name) {
            assert_eq!(g.constants[j.index()].value, k.value, "{} differs", k.name);
            shared += 1;
        }
    }
    assert!(shared >= 30, "only {shared} shared constants");
    // golfer6 also has its golfers' parameter sets; the clubs must match.
    let clubs = |m: &model_dsl::Model| {
        m.parameter_sets.iter().filter(|p| p.name.starts_with("club.")).map(|p| (p.name.clone(), p.values.len())).collect::<Vec<_>>()
    };
    assert_eq!(clubs(&g), clubs(&c));
    assert_eq!(clubs(&c).len(), c.parameter_sets.len(), "club4 declares only clubs");
}
