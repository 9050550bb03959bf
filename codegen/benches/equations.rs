//! Benchmarks of the symbolic pipeline (issue 3): deriving all variants of the
//! reference model, linearizing a variant, one interpreted evaluation of
//! EQNS1, and derivation of the N-segment shaft family.
//!
//! `cargo bench -p codegen --bench equations`

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::Path;

fn model(rel: &str) -> model_dsl::Model {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models").join(rel);
    model_dsl::compile_path(&p).expect("model checks").model
}

fn inputs(interp: &codegen::Interpreter, m: &model_dsl::Model) -> Vec<f64> {
    let l = &interp.layout;
    let mut x = vec![0.0];
    x.extend(m.coordinates.iter().map(|c| c.initial + 0.1));
    x.extend(l.speed_index.iter().map(|&i| m.speeds[i as usize].initial + 0.3));
    x.extend(l.constants.iter().map(|(_, v)| *v));
    x.extend(l.inputs.iter().map(|_| 1.0));
    x
}

fn benches(c: &mut Criterion) {
    let golfer = model("golfer6.gmodel");
    c.bench_function("derive_golfer6_all_variants", |b| b.iter(|| codegen::derive(black_box(&golfer)).unwrap()));
    c.bench_function("derive_and_linearize_golfer6", |b| b.iter(|| codegen::Interpreter::new(black_box(&golfer)).unwrap()));
    let interp = codegen::Interpreter::new(&golfer).unwrap();
    let x = inputs(&interp, &golfer);
    let mut regs = gsim_system::Scratch::for_system(&interp);
    let mut out = vec![0.0; interp.tapes[0].rhs.outputs.len()];
    c.bench_function("interp_eqns1_rhs", |b| {
        b.iter(|| gsim_system::System::rhs(&interp, 0, black_box(&x), &mut regs, &mut out))
    });
    let mut scratch = Vec::new();
    let mut full = vec![0.0; interp.full_len(0)];
    c.bench_function("interp_eqns1_full", |b| b.iter(|| interp.eval_full(0, black_box(&x), &mut scratch, &mut full)));
    for n in [4, 8, 12] {
        let m = model(&format!("scaling/golfer-shaft{n}.gmodel"));
        c.bench_function(&format!("derive_shaft{n}"), |b| b.iter(|| codegen::derive(black_box(&m)).unwrap()));
    }
}

criterion_group! {
    name = group;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(3));
    targets = benches
}
criterion_main!(group);
