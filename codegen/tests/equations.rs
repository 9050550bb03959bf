//! The symbolic equations against the independent numeric derivation of
//! `oracle/mod.rs`, at random states, for every variant of the reference model.

use codegen::{Equations, VariantTapes};
use model_dsl::Model;
use crate::oracle::{Oracle, State};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::path::Path;

fn model(name: &str) -> Model {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models").join(name);
    model_dsl::compile_path(&path).unwrap_or_else(|e| panic!("{}", e.render())).model
}

struct Evaluated {
    qdot: Vec<f64>,
    udot: Vec<f64>,
    holding: Vec<f64>,
    reactions: Vec<f64>,
    outputs: Vec<f64>,
}

fn evaluate(eq: &Equations, tapes: &VariantTapes, variant: usize, s: &State, consts: &[f64]) -> Evaluated {
    let l = &eq.layout;
    let mut x = vec![s.t];
    x.extend(&s.q);
    x.extend(l.speed_index.iter().map(|&i| s.u[i as usize]));
    x.extend(consts);
    x.extend(&s.inputs);
    let mut regs = vec![0.0; tapes.full.scratch_len()];
    let mut out = vec![0.0; tapes.full.outputs.len()];
    tapes.full.eval(&x, &mut regs, &mut out);
    let (nq, nu) = (l.coordinates.len(), l.speeds.len());
    let nh = eq.variants[variant].held.len();
    let nr = l.reactions.len();
    Evaluated {
        qdot: out[..nq].to_vec(),
        udot: out[nq..nq + nu].to_vec(),
        holding: out[nq + nu..nq + nu + nh].to_vec(),
        reactions: out[nq + nu + nh..nq + nu + nh + nr].to_vec(),
        outputs: out[nq + nu + nh + nr..].to_vec(),
    }
}

fn random_state(m: &Model, rng: &mut Xoshiro256PlusPlus) -> State {
    State {
        t: rng.random_range(0.0..0.5),
        q: m.coordinates.iter().map(|_| rng.random_range(-3.0..3.0)).collect(),
        u: m.speeds.iter().map(|s| if s.auxiliary { 0.0 } else { rng.random_range(-6.0..6.0) }).collect(),
        udot: vec![0.0; m.speeds.len()],
        inputs: m.inputs.iter().map(|_| rng.random_range(-20.0..20.0)).collect(),
    }
}

/// Component by component, `a[i]` agrees with `b[i]` to `tol` relative to
/// its own size, beyond an absolute `floor` relative to the largest
/// component: the roundoff the solve leaves in the small components
/// ([`Oracle::roundoff`]). With one tolerance relative to the largest, a
/// slow coordinate's acceleration beside the stiff shaft's (~1e6) would be
/// checked only to ~1e-3 of its size.
fn assert_close_each(what: &str, a: &[f64], b: &[f64], tol: f64, floor: f64) {
    let scale = a.iter().chain(b).fold(0.0f64, |m, x| m.max(x.abs()));
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol * y.abs() + floor * scale, "{what}[{i}]: {x} vs {y} (relative {:e}, largest {scale:e}, floor {floor:e})", (x - y).abs() / y.abs());
    }
}

/// `a` and `b` agree to `tol` relative to the larger of the vector norms.
fn assert_close(what: &str, a: &[f64], b: &[f64], tol: f64) {
    let scale = a.iter().chain(b).fold(0.0f64, |m, x| m.max(x.abs())).max(1e-300);
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol * scale, "{what}[{i}]: {x} vs {y} (scale {scale:e})");
    }
}

#[test]
fn golfer6_every_variant_matches_the_numeric_derivation() {
    let m = model("golfer6.gmodel");
    let eq = codegen::derive(&m).expect("derives");
    let oracle = Oracle::new(&m);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(20261213);
    let out_index = |name: &str| eq.layout.outputs.iter().position(|o| o == name).expect("output");
    let body = |name: &str| m.bodies.iter().position(|b| b.name == name).unwrap();
    let point = |name: &str| m.points.iter().position(|p| p.name == name).unwrap();
    for (vi, v) in m.variants.iter().enumerate() {
        let tapes = eq.tapes(vi).expect("linearizes");
        for _ in 0..25 {
            let s = random_state(&m, &mut rng);
            let sym = evaluate(&eq, &tapes, vi, &s, &oracle.consts);
            let num = oracle.solve(vi, &s);
            let floor = oracle.roundoff(vi, &s);
            assert_close_each(&format!("{} u'", v.name), &sym.udot, &num.udot, 1e-9, floor);
            assert_close_each(&format!("{} holding", v.name), &sym.holding, &num.holding, 1e-9, floor);
            // q' = u with dependent speeds replaced.
            let real: Vec<f64> = eq.layout.speed_index.iter().map(|&i| num.state.u[i as usize]).collect();
            assert_close(&format!("{} q'", v.name), &sym.qdot, &real, 1e-12);
            // Outputs.
            let k = &num.kin;
            let n1 = k.rot[0].column(0).into_owned();
            let p7 = point("P7");
            assert_close("HEADSPEED", &[sym.outputs[out_index("HEADSPEED")]], &[k.vel[p7].dot(&n1)], 1e-10);
            assert_close("HEADACCEL", &[sym.outputs[out_index("HEADACCEL")]], &[k.acc[p7].dot(&n1)], 1e-9);
            let c_frame = m.bodies[body("C")].frame.index();
            let d = k.pos[point("P2")] - k.pos[point("P6")];
            let lead = d.dot(&k.rot[c_frame].column(2).into_owned());
            let droop = d.dot(&k.rot[c_frame].column(1).into_owned());
            assert_close("LEAD/DROOP", &[sym.outputs[out_index("LEAD")], sym.outputs[out_index("DROOP")]], &[lead, droop], 1e-10);
            assert_close("KE", &[sym.outputs[out_index("KE")]], &[oracle.kinetic(&num.state)], 1e-10);
            // Grip reactions: Newton–Euler on the club C-F about P2.
            let club: Vec<usize> = ["C", "D", "E", "F"].iter().map(|b| body(b)).collect();
            let (f, t) = oracle.grip_loads(&num, &club, point("P2"));
            let cb = |i: usize| k.rot[c_frame].column(i).into_owned();
            let tbc3 = num.state.inputs[m.inputs.iter().position(|i| i.name == "TBC3").unwrap()];
            assert_close("grip force", &sym.reactions[2..5], &[f.dot(&cb(0)), f.dot(&cb(1)), f.dot(&cb(2))], 1e-9);
            assert_close("grip torque", &sym.reactions[0..2], &[t.dot(&cb(0)), t.dot(&cb(1))], 1e-9);
            assert_close("wrist torque", &[t.dot(&cb(2))], &[tbc3], 1e-9);
        }
    }
}

/// Every bundled model file, sorted.
fn bundled_models() -> Vec<std::path::PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "gmodel") {
                out.push(p);
            }
        }
    }
    let mut v = Vec::new();
    walk(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../models"), &mut v);
    v.sort();
    v
}

/// The oracle on every bundled model it can read, every variant, each
/// acceleration and holding torque to 1e-9 of its own size.
#[test]
fn every_bundled_model_the_oracle_reads_matches_it_component_by_component() {
    let (mut read, mut skipped) = (Vec::new(), Vec::new());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(20261223);
    for path in bundled_models() {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let m = model_dsl::compile_path(&path).unwrap_or_else(|e| panic!("{}", e.render())).model;
        if let Some(why) = Oracle::cannot_read(&m) {
            skipped.push(format!("{name}: {why}"));
            continue;
        }
        let eq = codegen::derive(&m).expect("derives");
        let oracle = Oracle::new(&m);
        let mut worst = 0.0f64;
        for (vi, v) in m.variants.iter().enumerate() {
            let tapes = eq.tapes(vi).expect("linearizes");
            for _ in 0..5 {
                let s = random_state(&m, &mut rng);
                let num = oracle.solve(vi, &s);
                let sym = evaluate(&eq, &tapes, vi, &s, &oracle.consts);
                let floor = oracle.roundoff(vi, &s);
                // The symbolic solution satisfies the oracle's equations,
                // equation by equation, to the solve's roundoff...
                let backward = oracle.backward_error(vi, &s, &sym.udot, &sym.holding);
                assert!(backward <= floor, "{name} {}: backward error {backward:e}, roundoff {floor:e}", v.name);
                worst = worst.max(backward / floor);
                // ...and each acceleration and holding torque is the oracle's.
                assert_close_each(&format!("{name} {} u'", v.name), &sym.udot, &num.udot, 1e-9, floor);
                assert_close_each(&format!("{name} {} holding", v.name), &sym.holding, &num.holding, 1e-9, floor);
                let real: Vec<f64> = eq.layout.speed_index.iter().map(|&i| num.state.u[i as usize]).collect();
                assert_close_each(&format!("{name} {} q'", v.name), &sym.qdot, &real, 1e-12, 0.0);
            }
        }
        read.push(format!("{name} (backward error at most {worst:.2} of the roundoff bound)"));
    }
    eprintln!("oracle read {read:?}; skipped {skipped:?}");
    for expected in ["golfer6.gmodel", "golfer6-rigid.gmodel", "golfer-shaft4.gmodel", "golfer-shaft8.gmodel", "golfer-shaft12.gmodel", "golfer-arm.gmodel", "golfer7-pelvis.gmodel", "pendulum.gmodel"] {
        assert!(read.iter().any(|r| r.starts_with(expected)), "the oracle no longer reads {expected}: read {read:?}, skipped {skipped:?}");
    }
}

/// The range-space solve loses accuracy in golfer6-rigid only where its
/// locked shaft joints hold large spring torques (a shaft bent at random):
/// with the shaft straight, as in every swing, its equations satisfy the
/// oracle's a thousand times more closely.
#[test]
fn the_rigid_club_straight_is_solved_to_roundoff() {
    let m = model("golfer6-rigid.gmodel");
    let eq = codegen::derive(&m).expect("derives");
    let oracle = Oracle::new(&m);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    let shaft: Vec<usize> = ["QD3", "QD2", "QE3", "QE2", "QF3", "QF2"].iter().map(|q| m.coordinates.iter().position(|c| c.name == *q).unwrap()).collect();
    let mut worst = 0.0f64;
    for (vi, v) in m.variants.iter().enumerate() {
        let tapes = eq.tapes(vi).expect("linearizes");
        for _ in 0..10 {
            let mut s = random_state(&m, &mut rng);
            for &i in &shaft {
                s.q[i] = 0.0;
            }
            let sym = evaluate(&eq, &tapes, vi, &s, &oracle.consts);
            let backward = oracle.backward_error(vi, &s, &sym.udot, &sym.holding);
            // Measured: at most 1.0e-12 (RIGID5), 3.0e-9 with the shaft bent.
            assert!(backward <= oracle.roundoff(vi, &s) && backward < 1e-11, "{}: backward error {backward:e}", v.name);
            worst = worst.max(backward);
        }
    }
    eprintln!("golfer6-rigid, shaft straight: backward error at most {worst:e}");
}
