//! One golfer6 downswing (medium golfer, regular club), t = 0 to impact,
//! with the compiled equations: the default integrator (ROS34PW2, rtol
//! 1e-4) and Kutta–Merson at the thesis's tolerances, for the shipped
//! optimised controls (the swing `gsim swing` runs) and for the hand-made
//! controls of `tests/swing.rs`. `examples/tolerance.rs`-style accuracy
//! figures are in the README.
//!
//! `cargo bench -p gsim-tests --bench swing`

use criterion::{Criterion, criterion_group, criterion_main};
use gsim_tests::golfer6;
use sim_runtime::drive::{Method, DriveOptions};
use std::hint::black_box;

/// The controls of `tests/swing.rs`.
const CONTROLS: [f64; 7] = [0.0, 0.4, 0.08, 0.4, 0.12, 0.4, 0.2];

fn swing(c: &mut Criterion) {
    let g = golfer6("medium", "regular");
    let swing = g.swing();
    let named = g.scenario.shipped_controls("medium", "regular").expect("shipped controls");
    let shipped = sim_runtime::controls::control_vector(g.system.info(), named).expect("valid controls");
    let mut group = c.benchmark_group("swing");
    for (controls, which) in [(&shipped[..], "shipped"), (&CONTROLS[..], "hand_made")] {
        for (name, method) in [("default", Method::DEFAULT), ("kutta_merson_thesis", Method::THESIS)] {
            let options = DriveOptions { method, record: false };
            group.bench_function(format!("{which}/{name}"), |b| {
                b.iter(|| swing.run(black_box(controls), &options).expect("integrates"))
            });
        }
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = swing
}
criterion_main!(benches);
