//! One golfer6 downswing (medium golfer, regular club), t = 0 to impact,
//! with the compiled equations: the default integrator (ROS34PW2 at the
//! tolerance that puts the clubhead speed within 1e-3 m/s of a tight
//! reference) and Kutta–Merson at the thesis's tolerances.
//!
//! `cargo bench -p gsim-tests --bench swing`

use criterion::{Criterion, criterion_group, criterion_main};
use gsim_tests::golfer6;
use sim_runtime::swing::{Method, SwingOptions};
use std::hint::black_box;

/// The controls of `tests/swing.rs`.
const CONTROLS: [f64; 7] = [0.0, 0.4, 0.08, 0.4, 0.12, 0.4, 0.2];

fn swing(c: &mut Criterion) {
    let g = golfer6("medium", "regular");
    let swing = g.swing();
    let mut group = c.benchmark_group("swing");
    for (name, method) in [("default", Method::DEFAULT), ("kutta_merson_thesis", Method::THESIS)] {
        let options = SwingOptions { method, record: false };
        group.bench_function(name, |b| b.iter(|| swing.run(black_box(&CONTROLS), &options).expect("integrates")));
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = swing
}
criterion_main!(benches);
