//! Benchmarks of the interpreter on the reference model: for every variant,
//! the right-hand side and the full evaluation in the compiled form the
//! [`codegen::Interpreter`] runs, against the reference evaluator
//! [`codegen::tape::Tape::eval`]; and the cost of compiling the tapes.
//! (`gsim bench` compares the interpreter with the compiled Rust.)
//!
//! `cargo bench -p codegen --bench interp`

use codegen::Interpreter;
use criterion::{Criterion, criterion_group, criterion_main};
use gsim_system::{Scratch, System};
use std::hint::black_box;
use std::path::Path;

fn golfer6() -> model_dsl::Model {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/golfer6.gmodel");
    model_dsl::compile_path(&p).expect("golfer6 checks").model
}

/// The state `gsim bench` uses: initial state nudged, default constants.
fn inputs(info: &gsim_system::ModelInfo) -> Vec<f64> {
    let mut x = vec![0.05];
    x.extend(info.initial_q.iter().map(|q| q + 0.05));
    x.extend(info.initial_u.iter().map(|u| u + 0.5));
    x.extend(&info.constant_defaults);
    x.extend(info.inputs.iter().map(|_| 2.0));
    x
}

fn benches(c: &mut Criterion) {
    let interp = Interpreter::new(&golfer6()).expect("golfer6 derives");
    let x = inputs(interp.info());
    let mut scratch = Scratch::for_system(&interp);
    for v in 0..interp.variant_names.len() {
        let name = interp.variant_names[v].to_lowercase();
        let mut out = vec![0.0; interp.full_len(v)];
        c.bench_function(&format!("interp_{name}_rhs"), |b| b.iter(|| interp.rhs(v, black_box(&x), &mut scratch, &mut out)));
        c.bench_function(&format!("interp_{name}_full"), |b| b.iter(|| interp.full(v, black_box(&x), &mut scratch, &mut out)));
        for (what, t) in [("rhs", &interp.tapes[v].rhs), ("full", &interp.tapes[v].full)] {
            let mut regs = vec![0.0; t.scratch_len()];
            c.bench_function(&format!("reference_{name}_{what}"), |b| b.iter(|| t.eval(black_box(&x), &mut regs, &mut out)));
        }
    }
    let full = &interp.tapes[0].full;
    c.bench_function("compile_eqns1_full", |b| b.iter(|| codegen::interp::CompiledTape::new(black_box(full))));
}

criterion_group! {
    name = group;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(2));
    targets = benches
}
criterion_main!(group);
