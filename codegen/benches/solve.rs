//! Unrolled Cholesky (the algorithm the tapes write out, here as loops over a
//! compile-time size that LLVM fully unrolls) against nalgebra's fixed-size
//! Cholesky, on golfer6's 10×10 mass matrix at its initial state.
//!
//! `cargo bench -p codegen --bench solve`

use criterion::{Criterion, criterion_group, criterion_main};
use codegen::program::Program;
use codegen::tape::Tape;
use std::hint::black_box;

const N: usize = 10;

/// Cholesky factor and solve, in the order `program.rs` emits them.
fn unrolled(m: &[[f64; N]; N], b: &[f64; N]) -> [f64; N] {
    let mut l = [[0.0; N]; N];
    let mut inv = [0.0; N];
    for j in 0..N {
        let mut s = 0.0;
        for k in 0..j {
            s += l[j][k] * l[j][k];
        }
        l[j][j] = (m[j][j] - s).sqrt();
        inv[j] = 1.0 / l[j][j];
        for i in j + 1..N {
            let mut s = 0.0;
            for k in 0..j {
                s += l[i][k] * l[j][k];
            }
            l[i][j] = (m[i][j] - s) * inv[j];
        }
    }
    let mut y = [0.0; N];
    for i in 0..N {
        let mut s = 0.0;
        for k in 0..i {
            s += l[i][k] * y[k];
        }
        y[i] = (b[i] - s) * inv[i];
    }
    let mut x = [0.0; N];
    for i in (0..N).rev() {
        let mut s = 0.0;
        for k in i + 1..N {
            s += l[k][i] * x[k];
        }
        x[i] = (y[i] - s) * inv[i];
    }
    x
}

fn benches(c: &mut Criterion) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/golfer6.gmodel");
    let model = model_dsl::compile_path(&path).unwrap().model;
    let eq = codegen::derive(&model).unwrap();
    let v = &eq.variants[0];
    let nm = N * (N + 1) / 2;
    let p = Program { bindings: v.program.bindings.clone(), outputs: v.program.bindings[..nm + N].to_vec() };
    let tape = Tape::build(&eq.arena, &p, nm + N, &eq.layout, eq.layout.n_inputs()).unwrap();
    let mut x = vec![0.0];
    x.extend(model.coordinates.iter().map(|q| q.initial));
    x.extend(eq.layout.speed_index.iter().map(|&i| model.speeds[i as usize].initial));
    x.extend(eq.layout.constants.iter().map(|(_, v)| *v));
    x.extend(eq.layout.inputs.iter().map(|_| 0.0));
    let mut regs = vec![0.0; tape.scratch_len()];
    let mut out = vec![0.0; nm + N];
    tape.eval(&x, &mut regs, &mut out);
    let mut m = [[0.0; N]; N];
    let mut k = 0;
    for i in 0..N {
        for j in 0..=i {
            m[i][j] = out[k];
            m[j][i] = out[k];
            k += 1;
        }
    }
    let b: [f64; N] = std::array::from_fn(|i| out[nm + i]);
    let mn = nalgebra::SMatrix::<f64, N, N>::from_fn(|i, j| m[i][j]);
    let bn = nalgebra::SVector::<f64, N>::from_fn(|i, _| b[i]);
    let a = unrolled(&m, &b);
    let n = mn.cholesky().unwrap().solve(&bn);
    assert!((0..N).all(|i| (a[i] - n[i]).abs() <= 1e-9 * n[i].abs().max(1.0)));
    c.bench_function("cholesky10_unrolled", |bch| bch.iter(|| unrolled(black_box(&m), black_box(&b))));
    c.bench_function("cholesky10_nalgebra", |bch| bch.iter(|| black_box(black_box(mn).cholesky().unwrap().solve(black_box(&bn)))));
}

criterion_group!(group, benches);
criterion_main!(group);
