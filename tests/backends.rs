//! Compiled and interpreted equations, from one tape, must agree: for every
//! bundled model, every variant, at 1000 random states (right-hand side, full
//! evaluation, auxiliary values). They run the same operations in the same
//! order, so the expected difference is zero; the test allows 1e-12 relative.

use codegen::Interpreter;
use gsim_system::{Scratch, System};
use gsim_tests::*;
use rand::RngExt;

#[test]
fn compiled_and_interpreted_agree_on_every_bundled_model() {
    for b in models::bundled() {
        let m = model(b.file);
        let interp = Interpreter::new(&m).unwrap();
        let compiled = b.system;
        assert_eq!(compiled.info(), interp.info(), "{}: model info differs", b.file);
        let info = compiled.info();
        let mut r = rng(42);
        let (mut sc, mut si) = (Scratch::for_system(compiled), Scratch::for_system(&interp));
        let mut worst = 0.0f64;
        for v in 0..info.variants.len() {
            let (mut a, mut bb) = (vec![0.0; info.full_len(v)], vec![0.0; info.full_len(v)]);
            let (mut ra, mut rb) = (vec![0.0; info.rhs_len(v)], vec![0.0; info.rhs_len(v)]);
            for _ in 0..1000 {
                let mut x = random_inputs(&interp, &mut r);
                // Also vary the constants a little.
                for c in info.constants_offset()..info.inputs_offset() {
                    x[c] *= 1.0 + r.random_range(-0.1..0.1);
                }
                compiled.full(v, &x, &mut sc, &mut a);
                interp.full(v, &x, &mut si, &mut bb);
                compiled.rhs(v, &x, &mut sc, &mut ra);
                interp.rhs(v, &x, &mut si, &mut rb);
                for (p, q) in a.iter().zip(&bb).chain(ra.iter().zip(&rb)) {
                    if p.is_finite() || q.is_finite() {
                        let d = (p - q).abs() / (1.0 + p.abs().max(q.abs()));
                        worst = worst.max(d);
                        assert!(d <= 1e-12, "{} {}: compiled {p} vs interpreted {q}", b.file, info.variants[v].name);
                    }
                }
                // The right-hand side is the start of the full evaluation.
                assert_eq!(&a[..ra.len()], &ra[..], "{}: rhs differs from full", b.file);
            }
        }
        let mut xa = vec![0.0; info.aux_layout().len];
        let mut xb = xa.clone();
        let x = random_inputs(&interp, &mut r);
        compiled.aux(&x, &mut sc, &mut xa);
        interp.aux(&x, &mut si, &mut xb);
        assert_eq!(xa, xb, "{}: aux differs", b.file);
        eprintln!("{}: largest relative difference {worst:e}", b.file);
    }
}

/// The typed API of a generated module: named fields, slice access, parameter sets.
#[test]
fn generated_typed_items() {
    use models::golfer6::{Constants, Inputs, State, Variant, input_vector};
    let s = State::default();
    assert_eq!(s.QA3, 270f64.to_radians());
    assert_eq!(s.U1, -5.0);
    assert_eq!(State::from_slice(&s.to_array()), Some(s));
    let flex = Constants::with_parameter_set("club.flexible").unwrap();
    assert_eq!((flex.K1, flex.K2, flex.K3), (501.0, 135.0, 81.0));
    assert_eq!(Constants::default().K1, 536.0);
    assert!(Constants::with_parameter_set("club.none").is_none());
    assert_eq!(Variant::EQNS5.name(), "EQNS5");
    assert_eq!(Variant::ALL.len(), 6);
    let x = input_vector(0.0, &s, &Constants::default(), &Inputs::default());
    let sys = &models::golfer6::Model;
    let mut out = vec![0.0; sys.info().rhs_len(Variant::EQNS5.index())];
    sys.rhs(Variant::EQNS5.index(), &x, &mut Scratch::for_system(sys), &mut out);
    // Shoulder lock: U2' = U1'.
    assert_eq!(out[10], out[11]);
    // Hostile names compiled to valid identifiers and kept apart.
    let h = models::hostile_names::Constants::default();
    assert_eq!((h.r#type, h.Type), (1.5, 0.4));
    assert_eq!(models::hostile_names::State::default().q, 10f64.to_radians());
    assert_eq!(models::hostile_names::State::default().Q, -20f64.to_radians());
}
