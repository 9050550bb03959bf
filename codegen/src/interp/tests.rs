//! The compiled form must give what the reference evaluator gives, bit for
//! bit (NaN compared as NaN): for every operation kind at special values
//! (zeros of both signs, infinities, NaN, subnormals), for each fused
//! pattern, for random tapes (proptest) and for every tape of the reference
//! model at random and extreme states.

use super::compiled::{CompiledTape, MAX_REGS, RULE_CHAIN, RULE_TRIPLE, RULES_ALL};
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
    let forms = [CompiledTape::new(t), CompiledTape::with_options(t, MAX_REGS, 0), CompiledTape::with_limit(t, 0)];
    for c in forms {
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
    // Every fused kind, each product or product-sum used once.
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
        Op::Mul(4, 6), // 11: stays a product
        Op::Mul(8, 10),
        Op::Add(11, 12), // 13: c + a*b
        Op::Sub(13, 13),
        Op::Neg(14), // 15
        Op::Mul(0, 1),
        Op::Mul(16, 2),
        Op::Add(15, 17), // 18: e + (a*b)*c
        Op::Mul(1, 2),
        Op::Mul(0, 19),
        Op::Sub(18, 20), // 21: e - a*(b*c)
        Op::Mul(0, 0),
        Op::Add(21, 22), // 23: c + a*b, absorbed by 25
        Op::Mul(1, 1),
        Op::Add(23, 24), // 25: (f + c*e) + a*b
        Op::Mul(2, 2),
        Op::Sub(25, 26), // 27: absorbed by 29
        Op::Mul(0, 2),
        Op::Sub(27, 28), // 29: (f - c*e) - a*b
        Op::Mul(1, 2),
        Op::Add(29, 30), // 31: absorbed by 33
        Op::Mul(0, 1),
        Op::Sub(31, 32), // 33: (f + c*e) - a*b
        Op::Mul(2, 0),
        Op::Sub(1, 34), // 35: absorbed by 37
        Op::Mul(0, 0),
        Op::Add(35, 36), // 37: (f - c*e) + a*b
        Op::Mul(1, 0),
        Op::Mul(38, 2),
        Op::Sub(33, 39), // 40: e - (a*b)*c
        Op::Mul(2, 1),
        Op::Mul(0, 41),
        Op::Add(40, 42), // 43: e + a*(b*c)
    ];
    let t = tape(3, ops, vec![43, 37, 13, 4]);
    // 44 operations, 3 loads; 17 products join a sum or difference, then
    // each rule fuses four more (the chain rule alone six: 18 and 40 stay
    // plain product-sums, so 21 and 43 can absorb them).
    let count = |rules| {
        let c = CompiledTape::with_options(&t, MAX_REGS, rules);
        assert!(c.is_packed());
        c.instructions_and_runs().0
    };
    assert_eq!([0, RULE_TRIPLE, RULE_CHAIN, RULES_ALL].map(count), [24, 20, 18, 16]);
    for &a in &SPECIAL {
        for &b in &SPECIAL {
            check(&t, &[a, b, 0.75]);
            check(&t, &[b, -0.0, a]);
            check(&t, &[-0.0, a, b]);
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
fn register_file_is_the_least_power_of_two_that_fits() {
    let mut ops = vec![Op::Input(0), Op::Input(1)];
    for i in 2..3000u32 {
        ops.push(if i % 3 == 0 { Op::Mul(i - 1, i - 2) } else { Op::Add(i - 1, i % 2) });
    }
    let t = tape(2, ops, vec![2999, 2000]);
    let c = CompiledTape::new(&t);
    let (instructions, _) = c.instructions_and_runs();
    assert!(instructions < 2998);
    assert_eq!(c.scratch_len(), (instructions + 2).next_power_of_two().max(1024));
    check(&t, &[0.999, 1e-3]);
}

#[test]
fn every_fusion_rule_set_agrees() {
    // Sums of products of two and three factors, signs mixed, chains of
    // several lengths.
    let mut ops = vec![Op::Input(0), Op::Input(1), Op::Input(2), Op::Input(3)];
    let mut acc = 3u32;
    for i in 0..300u32 {
        let p = ops.len() as u32;
        ops.push(Op::Mul(i % 4, (i / 4) % 4));
        let q = if i % 3 == 0 {
            ops.push(Op::Mul(p, (i / 16) % 4));
            p + 1
        } else {
            p
        };
        ops.push(if i % 5 < 2 { Op::Sub(acc, q) } else { Op::Add(acc, q) });
        acc = ops.len() as u32 - 1;
        if i % 7 == 6 {
            // End the chain: a fresh sum starts from an input.
            ops.push(Op::Mul(acc, acc));
            acc = ops.len() as u32 - 1;
        }
    }
    let t = tape(4, ops, vec![acc, 40, 41]);
    let mut counts = Vec::new();
    for rules in 0..=RULES_ALL {
        counts.push(CompiledTape::with_options(&t, MAX_REGS, rules).instructions_and_runs().0);
    }
    assert!(counts[0] > counts[RULE_TRIPLE as usize].max(counts[RULE_CHAIN as usize]), "{counts:?}");
    assert!(counts[RULES_ALL as usize] < counts[RULE_TRIPLE as usize].min(counts[RULE_CHAIN as usize]), "{counts:?}");
    for x in [[0.5, -1.25, 3.0, 0.1], [-0.0, 0.0, 1.0, -1.0], [1e200, 1e200, -1e-200, f64::NAN]] {
        for rules in 0..=RULES_ALL {
            let c = CompiledTape::with_options(&t, MAX_REGS, rules);
            let mut want = vec![0.0; 3];
            t.eval(&x, &mut vec![0.0; t.scratch_len()], &mut want);
            let mut got = vec![0.0; 3];
            c.eval(&x, &mut vec![0.0; c.scratch_len()], &mut got);
            assert!(want.iter().zip(&got).all(|(&w, &g)| same(w, g)), "rules {rules}: {want:?} {got:?}");
        }
    }
}

/// A random tape: `n_inputs` inputs, a few constants, then operations on
/// anything earlier; outputs anywhere, and the last value.
fn random_tape() -> impl Strategy<Value = (Tape, Vec<f64>)> {
    let value = prop_oneof![
        3 => -4.0f64..4.0,
        1 => prop::sample::select(SPECIAL.to_vec()),
        1 => any::<f64>(),
    ];
    let op = (0u8..30, any::<u32>(), any::<u32>(), any::<[u32; 4]>(), -6i32..7);
    (1usize..5, prop::collection::vec(value.clone(), 0..4), prop::collection::vec(op, 1..80), prop::collection::vec(any::<u32>(), 1..10))
        .prop_flat_map(move |(ni, consts, ops, outs)| (Just((ni, consts, ops, outs)), prop::collection::vec(value.clone(), ni)))
        .prop_map(|((ni, consts, spec, outs), x)| {
            let mut ops: Vec<Op> = (0..ni as u32).map(Op::Input).collect();
            ops.extend(consts.into_iter().map(Op::Const));
            for (kind, p, q, m, n) in spec {
                let i = ops.len() as u32;
                // Mostly recent operands, as in real tapes, sometimes far.
                let pick = |r: u32| if r.is_multiple_of(4) { r / 4 % i } else { i - 1 - (r / 4 % i.min(8)) };
                let (a, b) = (pick(p), pick(q));
                if kind >= 24 {
                    // A sum of products of two or three factors, signs
                    // mixed, as in Kane's equations: every step used once
                    // by the next, so the chain fuses.
                    let mut acc = a;
                    for step in 0..2 + p % 5 {
                        let f = |k: usize| pick(m[k % 4].rotate_left(step * 8));
                        ops.push(Op::Mul(f(0), f(1)));
                        if (q >> step) & 1 == 1 {
                            let t = ops.len() as u32 - 1;
                            ops.push(if (q >> (step + 8)) & 1 == 1 { Op::Mul(t, f(2)) } else { Op::Mul(f(3), t) });
                        }
                        let t = ops.len() as u32 - 1;
                        ops.push(if (q >> (step + 16)) & 1 == 1 { Op::Sub(acc, t) } else { Op::Add(acc, t) });
                        acc = ops.len() as u32 - 1;
                    }
                    continue;
                }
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
            // The last value too: it usually depends on much of the rest.
            let outputs = outs.into_iter().map(|o| o % n).chain([n - 1]).collect();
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
        assert!(runs * 6 < instructions, "variant {v}: {runs} runs");
    }
}
