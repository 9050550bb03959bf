//! Shared helpers of the integration tests: loading bundled models, random
//! states, evaluating the interpreter by name.

use codegen::Interpreter;
use model_dsl::Model;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::path::{Path, PathBuf};

/// The folder of bundled models.
pub fn models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models")
}

/// Every bundled model file, sorted.
pub fn model_files() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = walk(&models_dir());
    v.sort();
    v
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).expect("models folder") {
        let p = e.expect("entry").path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else if p.extension().is_some_and(|x| x == "gmodel") {
            out.push(p);
        }
    }
    out
}

/// Compiles a bundled model by file name (relative to `models/`).
pub fn model(name: &str) -> Model {
    compile_text(&models_dir().join(name), None)
}

/// Compiles a model file, or `text` as if it were that file.
pub fn compile_text(path: &Path, text: Option<&str>) -> Model {
    let r = match text {
        Some(t) => model_dsl::compile_str(path, t),
        None => model_dsl::compile_path(path),
    };
    r.unwrap_or_else(|e| panic!("{}", e.render())).model
}

/// A deterministic random generator.
pub fn rng(seed: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(seed)
}

/// A random input vector `[t, q, u, constants (defaults), inputs]`.
pub fn random_inputs(interp: &Interpreter, rng: &mut Xoshiro256PlusPlus) -> Vec<f64> {
    let l = &interp.layout;
    let mut x = vec![rng.random_range(0.0..0.5)];
    x.extend(l.coordinates.iter().map(|_| rng.random_range(-3.0..3.0)));
    x.extend(l.speeds.iter().map(|_| rng.random_range(-6.0..6.0)));
    x.extend(l.constants.iter().map(|(_, v)| *v));
    x.extend(l.inputs.iter().map(|_| rng.random_range(-20.0..20.0)));
    x
}

/// Named view of one full evaluation.
pub struct Eval {
    /// `q̇`.
    pub qdot: Vec<f64>,
    /// `u̇`.
    pub udot: Vec<f64>,
    /// Holding torques of the variant.
    pub holding: Vec<f64>,
    /// Reactions.
    pub reactions: Vec<f64>,
    /// Outputs.
    pub outputs: Vec<f64>,
}

/// Evaluates everything for `variant` at `x`.
pub fn eval(interp: &Interpreter, variant: usize, x: &[f64]) -> Eval {
    let l = &interp.layout;
    let mut out = vec![0.0; interp.full_len(variant)];
    interp.eval_full(variant, x, &mut Vec::new(), &mut out);
    let (nq, nu, nh, nr) = (l.coordinates.len(), l.speeds.len(), interp.held[variant].len(), l.reactions.len());
    Eval {
        qdot: out[..nq].to_vec(),
        udot: out[nq..nq + nu].to_vec(),
        holding: out[nq + nu..nq + nu + nh].to_vec(),
        reactions: out[nq + nu + nh..nq + nu + nh + nr].to_vec(),
        outputs: out[nq + nu + nh + nr..].to_vec(),
    }
}

/// Slot of a named input in the input vector.
pub fn input_slot(interp: &Interpreter, name: &str) -> usize {
    let l = &interp.layout;
    let i = l.inputs.iter().position(|(n, _)| n == name).unwrap_or_else(|| panic!("no input {name}"));
    1 + l.coordinates.len() + l.speeds.len() + l.constants.len() + i
}

/// Slot of a named speed in the input vector.
pub fn speed_slot(interp: &Interpreter, name: &str) -> usize {
    let l = &interp.layout;
    1 + l.coordinates.len() + l.speeds.iter().position(|n| n == name).unwrap_or_else(|| panic!("no speed {name}"))
}

/// Largest absolute difference relative to the larger vector's scale.
pub fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let scale = a.iter().chain(b).fold(0.0f64, |m, x| m.max(x.abs())).max(1e-300);
    a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs())) / scale
}
