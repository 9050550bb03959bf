//! Measures the compiled-model cache on the reference model, golfer6: what
//! computing the cache key costs `open`, how long compiling takes, and how
//! fast the cached library's right-hand side is beside the bundled code and
//! the interpreter (all in this one binary).
//!
//! `cargo bench -p gsim-load --bench measure_golfer6` (it compiles golfer6
//! into a fresh temporary cache, so it takes a while).

use gsim_load::{BackendChoice, LoadOptions, compile_cached, open, open_bundled};
use gsim_system::Scratch;
use std::path::Path;
use std::time::Instant;

/// Median over `runs` of the wall time of `f`, in milliseconds.
fn median_ms<T>(runs: usize, mut f: impl FnMut() -> T) -> f64 {
    let mut v: Vec<f64> = (0..runs)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(f());
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median per-call time of `f` in nanoseconds, batches of about 20 ms.
fn per_call_ns(mut f: impl FnMut()) -> f64 {
    let t = Instant::now();
    let mut n = 0usize;
    while t.elapsed().as_millis() < 20 {
        f();
        n += 1;
    }
    let mut v: Vec<f64> = (0..15)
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

fn main() {
    let original = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/golfer6.gmodel");
    let tmp = std::env::temp_dir().join(format!("gsim-load-measure-{}", std::process::id()));
    let cache = tmp.join("cache");
    std::fs::create_dir_all(&tmp).unwrap();
    // A copy with a comment added: the same equations, but no bundled code
    // matches its text.
    let copy = tmp.join("golfer6.gmodel");
    std::fs::write(&copy, format!("{}\n% a copy\n", std::fs::read_to_string(&original).unwrap())).unwrap();
    let opts = |backend| LoadOptions { backend, cache_dir: Some(cache.clone()), progress: true, ..LoadOptions::default() };

    let c = model_dsl::compile_path(&copy).unwrap();
    let derive = median_ms(5, || codegen::derive(&c.model).unwrap());
    let eq = codegen::derive(&c.model).unwrap();
    let emit = median_ms(5, || codegen::emit::emit_module(&eq, "model", 0).unwrap());
    let tokens = codegen::emit::emit_module(&eq, "model", 0).unwrap();
    let text = median_ms(5, || tokens.to_string());
    println!("golfer6: derive {derive:.1} ms, emit {emit:.1} ms, to_string {text:.1} ms ({} bytes)", tokens.to_string().len());

    let bundled_open = median_ms(5, || open(&original, &opts(BackendChoice::Auto)).unwrap());
    let interp_open = median_ms(5, || open(&copy, &opts(BackendChoice::Interpreted)).unwrap());
    let auto_empty = median_ms(5, || open(&copy, &opts(BackendChoice::Auto)).unwrap());
    println!("open: bundled {bundled_open:.1} ms, interpreted {interp_open:.1} ms, auto with no entry {auto_empty:.1} ms");

    let t = Instant::now();
    let entry = compile_cached(&copy, &opts(BackendChoice::Compiled)).unwrap();
    let build = t.elapsed().as_secs_f64();
    println!(
        "compile_cached (fresh cache, gsim_system rlib included): {build:.1} s; manifest build_seconds {:.1}; library {} bytes",
        entry.build_seconds,
        std::fs::metadata(&entry.library).unwrap().len()
    );
    let auto_cached = median_ms(5, || open(&copy, &opts(BackendChoice::Auto)).unwrap());
    println!("open: auto with the entry cached {auto_cached:.1} ms (key: derive + emit + hash + rustc -vV once + load)");

    let cached = open(&copy, &opts(BackendChoice::Auto)).unwrap();
    assert!(matches!(cached.backend, gsim_load::Backend::Cached(_)));
    let bundled = open_bundled("golfer6.gmodel").unwrap();
    let interp = open(&copy, &opts(BackendChoice::Interpreted)).unwrap();
    let info = bundled.system.info().clone();
    let mut x = vec![0.0; info.n_inputs()];
    x[1..1 + info.coordinates.len()].copy_from_slice(&info.initial_q);
    let cu = 1 + info.coordinates.len();
    x[cu..cu + info.speeds.len()].copy_from_slice(&info.initial_u);
    let co = info.constants_offset();
    x[co..co + info.constants.len()].copy_from_slice(&info.constant_defaults);
    let io = info.inputs_offset();
    x[io..io + info.inputs.len()].copy_from_slice(&info.input_defaults);
    for v in 0..info.variants.len() {
        let mut ns = Vec::new();
        let mut outs = Vec::new();
        for sys in [&bundled.system, &cached.system, &interp.system] {
            let mut s = Scratch::for_system(&**sys);
            let mut out = vec![0.0; info.rhs_len(v)];
            ns.push(per_call_ns(|| sys.rhs(v, std::hint::black_box(&x), &mut s, &mut out)));
            sys.rhs(v, &x, &mut s, &mut out);
            outs.push(out);
        }
        let same = outs[0].iter().zip(&outs[1]).all(|(a, b)| a.to_bits() == b.to_bits());
        println!(
            "rhs {:<10} bundled {:>8.0} ns   cached {:>8.0} ns ({:.2}x bundled)   interpreted {:>8.0} ns   cached == bundled bit for bit: {same}",
            info.variants[v].name,
            ns[0],
            ns[1],
            ns[1] / ns[0],
            ns[2]
        );
    }
    drop(cached);
    let _ = std::fs::remove_dir_all(&tmp);
}
