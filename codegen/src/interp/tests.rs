//! The compiled form must give what the reference evaluator gives, bit for
//! bit (NaN compared as NaN): for every operation kind at special values
//! (zeros of both signs, infinities, NaN, subnormals), for each fused
//! pattern, for random tapes (proptest) and for every tape of the reference
//! model at random and extreme states.

use super::compiled::{CompiledTape, MAX_REGS};
use crate::expr::F1;
use crate::tape::{Op, Tape};
use proptest::prelude::*;

const F1S: [F1; 11] =
    [F1::Sin, F1::Cos, F1::Tan, F1::Asin, F1::Acos, F1::Atan, F1::Exp, F1::Log, F1::Sqrt, F1::Abs, F1::Sign];

const SPECIAL: [f64; 14] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    -2.5,
    3.0,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::NAN,
    f64::MIN_POSITIVE / 4.0,
    -f64::MIN_POSITIVE,
    1e300,
    -7.25e-300,
];

fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

fn tape(n_inputs: usize, ops: Vec<Op>, outputs: Vec<u32>) -> Tape {
    let prefix_ops = ops.len();
    let prefix_outputs = outputs.len();
    Tape { ops, outputs, n_inputs, tree_ops: 0.0, prefix_ops, prefix_outputs }
}

/// Evaluates `t` both ways (compiled, then forced onto the reference path)
/// and checks them against [`Tape::eval`]. The scratch starts dirty, as it
/// does when tapes share it.
fn check(t: &Tape, x: &[f64]) {
    let mut want = vec![0.0; t.outputs.len()];
    let mut regs = vec![f64::NAN; t.scratch_len()];
    t.eval(x, &mut regs, &mut want);
    for c in [CompiledTape::new(t), CompiledTape::with_limit(t, 0)] {
        let mut got = vec![0.0; t.outputs.len()];
        let mut scratch = vec![12345.0; c.scratch_len()];
        for _ in 0..2 {
            c.eval(x, &mut scratch, &mut got);
            for (k, (&w, &g)) in want.iter().zip(&got).enumerate() {
                assert!(same(w, g), "output {k}: reference {w:?}, compiled {g:?} (packed {}) at {x:?}\n{t:?}", c.is_packed());
            }
        }
    }
}

#[test]
fn every_operation_at_special_values() {
    let mut ops: Vec<Op> = vec![Op::Input(0), Op::Input(1), Op::Input(2), Op::Const(-0.0), Op::Const(f64::NAN)];
    for (a, b) in [(0, 1), (1, 0), (0, 0), (0, 3), (2, 4)] {
        ops.extend([Op::Add(a, b), Op::Sub(a, b), Op::Mul(a, b), Op::Div(a, b), Op::Pow(a, b), Op::Atan2(a, b)]);
    }
    for a in 0..5 {
        ops.push(Op::Neg(a));
        for n in [-3, -1, 0, 1, 2, 5, 17] {
            ops.push(Op::Powi(a, n));
        }
        ops.extend(F1S.map(|f| Op::F1(f, a)));
    }
    for k in 0..3 {
        ops.push(Op::Eig3(k, [0, 1, 2, 1, 0, 2]));
        ops.push(Op::Eig3(k, [0, 0, 0, 1, 1, 1]));
    }
    let outputs = (0..ops.len() as u32).collect();
    let t = tape(3, ops, outputs);
    for &a in &SPECIAL {
        for &b in &SPECIAL {
            for c in [0.0, -1.5, f64::INFINITY] {
                check(&t, &[a, b, c]);
            }
        }
    }
}

#[test]
fn fused_products_every_way_round() {
    // Each product is used once, by a sum or a difference, on either side.
    let ops = vec![
        Op::Input(0),
        Op::Input(1),
        Op::Input(2),
        Op::Mul(0, 1), // 3
        Op::Add(2, 3), // c + a*b
        Op::Mul(1, 2), // 5
        Op::Add(5, 0), // a*b + c
        Op::Mul(0, 2), // 7
        Op::Sub(1, 7), // c - a*b
        Op::Mul(2, 2), // 9
        Op::Sub(9, 1), // a*b - c
        Op::Mul(4, 6), // 11
        Op::Mul(8, 10),
        Op::Add(11, 12), // both sides products: one fused
        Op::Sub(13, 13),
        Op::Neg(14),
    ];
    let t = tape(3, ops, vec![15, 13, 4]);
    let c = CompiledTape::new(&t);
    assert!(c.is_packed());
    // Loads vanish and five products fuse: 16 operations, 3 loads.
    assert_eq!(c.instructions_and_runs().0, 16 - 3 - 5);
    for &a in &SPECIAL {
        for &b in &SPECIAL {
            check(&t, &[a, b, 0.75]);
            check(&t, &[b, -0.0, a]);
        }
    }
}

#[test]
fn products_that_must_not_fuse() {
    let ops = vec![
        Op::Input(0),
        Op::Input(1),
        Op::Mul(0, 1), // 2: used twice
        Op::Add(2, 2),
        Op::Mul(0, 0), // 4: an output as well
        Op::Sub(4, 1),
        Op::Mul(1, 1), // 6: used by a division
        Op::Div(6, 0),
        Op::Mul(0, 1), // 8: dead
        Op::Add(8, 0), // dead
    ];
    let t = tape(2, ops, vec![3, 4, 5, 7, 0, 1, 4]);
    let c = CompiledTape::new(&t);
    assert_eq!(c.instructions_and_runs().0, 6);
    for &a in &SPECIAL {
        for &b in &SPECIAL {
            check(&t, &[a, b]);
        }
    }
}

#[test]
fn outputs_straight_from_loads_and_empty_tapes() {
    let t = tape(2, vec![Op::Const(2.5), Op::Input(1), Op::Input(0)], vec![1, 0, 2, 1]);
    check(&t, &[-0.0, f64::NAN]);
    check(&tape(0, vec![], vec![]), &[]);
}

#[test]
fn too_many_registers_keeps_the_reference_evaluator() {
    let t = tape(1, vec![Op::Input(0), Op::Mul(0, 0), Op::Add(1, 0)], vec![2]);
    assert!(CompiledTape::new(&t).is_packed());
    assert!(!CompiledTape::with_limit(&t, 1).is_packed());
    assert!(CompiledTape::with_limit(&t, MAX_REGS).is_packed());
    check(&t, &[3.0]);
}

#[test]
fn registers_are_reused() {
    // A long chain needs few live values: the register file stays small.
    let mut ops = vec![Op::Input(0), Op::Input(1)];
    for i in 2..5000u32 {
        ops.push(if i % 3 == 0 { Op::Mul(i - 1, i - 2) } else { Op::Add(i - 1, i % 2) });
    }
    let t = tape(2, ops, vec![4999, 4000]);
    let c = CompiledTape::new(&t);
    assert_eq!(c.scratch_len(), 1024);
    check(&t, &[0.999, 1e-3]);
}

/// A random tape: `n_inputs` inputs, a few constants, then operations on
/// anything earlier; outputs anywhere.
fn random_tape() -> impl Strategy<Value = (Tape, Vec<f64>)> {
    let value = prop_oneof![
        3 => -4.0f64..4.0,
        1 => prop::sample::select(SPECIAL.to_vec()),
        1 => any::<f64>(),
    ];
    let op = (0u8..24, any::<u32>(), any::<u32>(), any::<[u32; 4]>(), -6i32..7);
    (1usize..5, prop::collection::vec(value.clone(), 0..4), prop::collection::vec(op, 1..80), prop::collection::vec(any::<u32>(), 1..10))
        .prop_flat_map(move |(ni, consts, ops, outs)| (Just((ni, consts, ops, outs)), prop::collection::vec(value.clone(), ni)))
        .prop_map(|((ni, consts, spec, outs), x)| {
            let mut ops: Vec<Op> = (0..ni as u32).map(Op::Input).collect();
            ops.extend(consts.into_iter().map(Op::Const));
            for (kind, p, q, m, n) in spec {
                let i = ops.len() as u32;
                // Mostly recent operands, as in real tapes, sometimes far.
                let pick = |r: u32| if r % 4 == 0 { r / 4 % i } else { i - 1 - (r / 4 % i.min(8)) };
                let (a, b) = (pick(p), pick(q));
                ops.push(match kind {
                    0..=5 => Op::Mul(a, b),
                    6..=9 => Op::Add(a, b),
                    10..=12 => Op::Sub(a, b),
                    13 => Op::Neg(a),
                    14 => Op::Div(a, b),
                    15 => Op::Powi(a, n),
                    16 => Op::Pow(a, b),
                    17 => Op::Atan2(a, b),
                    18 => Op::Eig3((p % 3) as u8, [a, b, pick(m[0]), pick(m[1]), pick(m[2]), pick(m[3])]),
                    19 => Op::Input(p % ni as u32),
                    20 => Op::Const(f64::from(q % 7) - 3.0),
                    _ => Op::F1(F1S[(q % 11) as usize], a),
                });
            }
            let n = ops.len() as u32;
            let outputs = outs.into_iter().map(|o| o % n).collect();
            (tape(ni, ops, outputs), x)
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, .. ProptestConfig::default() })]

    #[test]
    fn random_tapes_evaluate_bit_for_bit((t, x) in random_tape()) {
        check(&t, &x);
    }
}

fn golfer6() -> crate::Interpreter {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/golfer6.gmodel");
    let c = model_dsl::compile_path(&path).unwrap_or_else(|e| panic!("{}", e.render()));
    crate::Interpreter::new(&c.model).expect("golfer6 derives")
}

#[test]
fn reference_model_tapes_bit_for_bit() {
    use gsim_system::System;
    use rand::{RngExt, SeedableRng};
    let it = golfer6();
    let info = it.info().clone();
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
    let mut unit = || rng.random_range(-1.0..1.0);
    let n = it.layout.n_inputs();
    let mut scratch = gsim_system::Scratch::for_system(&it);
    for trial in 0..60 {
        let mut x: Vec<f64> = vec![0.1 * unit()];
        x.extend(info.initial_q.iter().map(|q| q + unit()));
        x.extend(info.initial_u.iter().map(|u| u + 5.0 * unit()));
        x.extend(info.constant_defaults.iter().map(|c| c * (1.0 + 0.2 * unit())));
        x.extend(info.inputs.iter().map(|_| 10.0 * unit()));
        assert_eq!(x.len(), n);
        // Some states far outside the physical range, some with a special
        // value in one slot.
        if trial % 5 == 4 {
            x.iter_mut().for_each(|v| *v *= 1e3);
        }
        if trial % 7 == 6 {
            let k = trial % n;
            x[k] = SPECIAL[trial % SPECIAL.len()];
        }
        for v in 0..it.variant_names.len() {
            for (full, t) in [(false, &it.tapes[v].rhs), (true, &it.tapes[v].full)] {
                let mut want = vec![0.0; t.outputs.len()];
                t.eval(&x, &mut vec![0.0; t.scratch_len()], &mut want);
                let mut got = vec![0.0; t.outputs.len()];
                if full {
                    it.full(v, &x, &mut scratch, &mut got);
                } else {
                    it.rhs(v, &x, &mut scratch, &mut got);
                }
                assert!(it.compiled(v, full).is_packed());
                for (k, (&w, &g)) in want.iter().zip(&got).enumerate() {
                    assert!(same(w, g), "variant {v} full {full} output {k}: {w:?} vs {g:?}");
                }
            }
        }
        for (t, f) in [(&it.aux, 0), (&it.kinematic, 1)] {
            let mut want = vec![0.0; t.outputs.len()];
            t.eval(&x, &mut vec![0.0; t.scratch_len()], &mut want);
            let mut got = vec![0.0; t.outputs.len()];
            if f == 0 {
                it.aux(&x, &mut scratch, &mut got);
            } else {
                it.kinematic(&x, &mut scratch, &mut got);
            }
            assert!(want.iter().zip(&got).all(|(&w, &g)| same(w, g)), "aux/kinematic {f}");
        }
    }
    assert_eq!(scratch.0.len(), it.scratch_len(), "the scratch never had to grow");
}

#[test]
fn reference_model_runs_fewer_longer_instructions() {
    let it = golfer6();
    for v in 0..it.variant_names.len() {
        let t = &it.tapes[v].rhs;
        let (instructions, runs) = it.compiled(v, false).instructions_and_runs();
        assert!(instructions * 4 < t.ops.len() * 3, "variant {v}: {instructions} of {} operations", t.ops.len());
        assert!(runs * 10 < instructions, "variant {v}: {runs} runs");
    }
}
