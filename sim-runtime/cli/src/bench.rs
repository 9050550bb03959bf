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

/// Runs the benchmarks on the scenario's model (golfer6 by default) and
/// prints them.
pub(crate) fn run(scenario: &crate::ScenarioArg, json: bool) -> Result<(), Reported> {
    let study = scenario.study()?;
    let s = study.setup(None, None)?;
    let model = s.model.compiled.as_ref().map(|c| &c.model).ok_or_else(|| {
        Reported(format!("error: the scenario's model `{}` was found by its bundled name, not as a file: bench needs its text", study.scenario().model))
    })?;
    let mut results: Vec<(String, f64)> = Vec::new();
    let mut derive_ms: Vec<f64> = (0..15)
        .map(|_| {
            let t = Instant::now();
            let eq = codegen::derive(model);
            std::hint::black_box(&eq);
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    derive_ms.sort_by(f64::total_cmp);
    results.push((format!("derive_{}_ms", model.name.replace('-', "_")), derive_ms[derive_ms.len() / 2]));
    let interp = codegen::Interpreter::new(model).map_err(|e| Reported(format!("error: {e}")))?;
    // The compiled code: the setup's own when it runs compiled, else built
    // (or found) in the cache.
    let compiled_model;
    let compiled: &dyn System = if s.system().backend() == "compiled" {
        s.system()
    } else {
        let path = s.model.path.as_deref().expect("read from a file");
        compiled_model = gsim_load::open(path, &gsim_load::LoadOptions { backend: gsim_load::BackendChoice::Compiled, ..Default::default() })?;
        &*compiled_model.system
    };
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
    // One swing t = 0 → impact with the setup's back end, default
    // integrator: the shipped controls of the default golfer and club.
    let controls = s.shipped_controls()?;
    let drive = s.drive()?;
    let options = sim_runtime::drive::DriveOptions::default();
    drive.run(&controls, &options).map_err(|e| Reported(format!("error: the shipped swing does not integrate: {e}")))?;
    let mut one = || {
        std::hint::black_box(drive.run(std::hint::black_box(&controls), &options).expect("integrated once already"));
    };
    let n = calibrate(&mut one).max(3);
    results.push(("swing_ms".into(), time_ns(15, n, one) * 1e-6));
    if json {
        let mut m = Map::new();
        for (k, v) in &results {
            m.insert(k.clone(), json!(v));
        }
        outln!("{}", serde_json::to_string_pretty(&Value::Object(m)).expect("serializes"));
    } else {
        for (k, v) in &results {
            outln!("{k:28} {v:>12.1}");
        }
    }
    Ok(())
}
