//! `gsim bench`: times the hot paths on this machine. Every number is the
//! median of repeated batches; BENCH JSON keys say their unit.

use crate::Reported;
use gsim_system::{Scratch, System};
use serde_json::{Map, Value, json};
use std::time::Instant;

/// Median of `f`'s per-call time (ns) over `batches` batches of `n` calls.
fn time_ns(batches: usize, n: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut v: Vec<f64> = (0..batches)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..n {
                f();
            }
            t.elapsed().as_secs_f64() * 1e9 / n as f64
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Calls per batch so that a batch takes about 10 ms.
fn calibrate(mut f: impl FnMut()) -> usize {
    let t = Instant::now();
    let mut n = 0;
    while t.elapsed().as_millis() < 10 {
        f();
        n += 1;
    }
    n.max(1)
}

fn inputs(info: &gsim_system::ModelInfo) -> Vec<f64> {
    let mut x = vec![0.05];
    x.extend(info.initial_q.iter().map(|q| q + 0.05));
    x.extend(info.initial_u.iter().map(|u| u + 0.5));
    x.extend(&info.constant_defaults);
    x.extend(info.inputs.iter().map(|_| 2.0));
    x
}

/// Runs the benchmarks and prints them.
pub(crate) fn run(json: bool) -> Result<(), Reported> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/golfer6.gmodel");
    let c = crate::compile(&path)?;
    let mut results: Vec<(String, f64)> = Vec::new();
    let mut derive_ms: Vec<f64> = (0..15)
        .map(|_| {
            let t = Instant::now();
            let eq = codegen::derive(&c.model).expect("golfer6 derives");
            std::hint::black_box(&eq);
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    derive_ms.sort_by(f64::total_cmp);
    results.push(("derive_golfer6_ms".into(), derive_ms[derive_ms.len() / 2]));
    let interp = codegen::Interpreter::new(&c.model).map_err(|e| Reported(format!("error: {e}")))?;
    let compiled = crate::bundled_system(&path, &c)?;
    let info = compiled.info();
    let x = inputs(info);
    for (label, sys) in [("", compiled), ("interp_", &interp as &dyn System)] {
        let mut scratch = Scratch::for_system(sys);
        for v in 0..info.variants.len() {
            let vname = info.variants[v].name.to_lowercase();
            let mut out = vec![0.0; info.full_len(v)];
            let mut rhs = || sys.rhs(v, std::hint::black_box(&x), &mut scratch, &mut out);
            let n = calibrate(&mut rhs);
            results.push((format!("rhs_{label}{vname}_ns"), time_ns(15, n, rhs)));
            let mut full = || sys.full(v, std::hint::black_box(&x), &mut scratch, &mut out);
            let n = calibrate(&mut full);
            results.push((format!("full_{label}{vname}_ns"), time_ns(15, n, full)));
        }
    }
    // One swing t = 0 → impact, compiled, default integrator: the shipped
    // controls of the default golfer and club.
    let s = crate::swing::setup(crate::swing::Pick::default())?;
    let controls = crate::swing::controls(&s, None)?;
    let swing = sim_runtime::swing::Swing::new(s.system, &s.scenario, s.constants.clone()).map_err(|e| Reported(format!("error: {e}")))?;
    let options = sim_runtime::swing::SwingOptions::default();
    let mut one = || {
        std::hint::black_box(swing.run(std::hint::black_box(&controls), &options).expect("the shipped swing integrates"));
    };
    let n = calibrate(&mut one).max(3);
    results.push(("swing_ms".into(), time_ns(15, n, one) * 1e-6));
    if json {
        let mut m = Map::new();
        for (k, v) in &results {
            m.insert(k.clone(), json!(v));
        }
        println!("{}", serde_json::to_string_pretty(&Value::Object(m)).expect("serializes"));
    } else {
        for (k, v) in &results {
            println!("{k:28} {v:>12.1}");
        }
    }
    Ok(())
}
