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

/// A model's equations at fixed variant, constants and inputs, as an ODE
/// `y' = f(t, y)` with `y = [q, u]`.
pub struct Ode<'a> {
    /// The equations.
    pub system: &'a dyn gsim_system::System,
    /// The variant.
    pub variant: usize,
    /// `[t, q, u, constants, inputs]`, with constants and inputs filled.
    pub x: Vec<f64>,
    scratch: gsim_system::Scratch,
    out: Vec<f64>,
}

impl<'a> Ode<'a> {
    /// Default constants (with `overrides` by name) and zero inputs.
    pub fn new(system: &'a dyn gsim_system::System, variant: usize, overrides: &[(&str, f64)]) -> Self {
        let info = system.info();
        let mut x = vec![0.0; info.n_inputs()];
        let c0 = info.constants_offset();
        x[c0..c0 + info.constants.len()].copy_from_slice(&info.constant_defaults);
        for (name, v) in overrides {
            x[c0 + info.constant(name).unwrap_or_else(|| panic!("no constant {name}"))] = *v;
        }
        let out = vec![0.0; info.full_len(variant)];
        Ode { system, variant, x, scratch: gsim_system::Scratch::for_system(system), out }
    }

    /// The initial state `[q0, u0]`.
    pub fn initial(&self) -> Vec<f64> {
        let info = self.system.info();
        info.initial_q.iter().chain(&info.initial_u).copied().collect()
    }

    /// An output at `(t, y)`.
    pub fn output(&mut self, t: f64, y: &[f64], name: &str) -> f64 {
        let info = self.system.info();
        self.x[0] = t;
        self.x[1..1 + y.len()].copy_from_slice(y);
        self.system.full(self.variant, &self.x, &mut self.scratch, &mut self.out);
        let k = info.output(name).unwrap_or_else(|| panic!("no output {name}"));
        self.out[info.full_len(self.variant) - info.outputs.len() + k]
    }
}

impl sim_runtime::integrate::OdeSystem for Ode<'_> {
    fn dim(&self) -> usize {
        let i = self.system.info();
        i.coordinates.len() + i.speeds.len()
    }

    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), sim_runtime::integrate::RhsError> {
        self.x[0] = t;
        self.x[1..1 + y.len()].copy_from_slice(y);
        self.system.rhs(self.variant, &self.x, &mut self.scratch, &mut self.out);
        dydt.copy_from_slice(&self.out[..y.len()]);
        Ok(())
    }
}

/// The reference model (compiled, bundled) with the scenario's constants
/// for one golfer and club.
pub struct Golfer6 {
    /// `models/golfer6.swing.json`.
    pub scenario: gsim_golf::scenario::Scenario,
    /// The model the club is simulated with.
    pub system: std::sync::Arc<dyn gsim_system::System>,
    /// Constants of the golfer and club.
    pub constants: Vec<f64>,
}

impl Golfer6 {
    /// A swing of this golfer and club, under the scenario's rules.
    pub fn swing(&self) -> sim_runtime::drive::Drive<'_> {
        sim_runtime::drive::Drive::new(&*self.system, &self.scenario.rules(), self.constants.clone()).expect("the scenario fits the model")
    }
}

/// The reference scenario for `golfer` and `club`.
pub fn golfer6(golfer: &str, club: &str) -> Golfer6 {
    golfer6_in("golfer6.swing.json", golfer, club)
}

/// A bundled scenario of the reference model (`models/SCENARIO`) for
/// `golfer` and `club`.
pub fn golfer6_in(scenario: &str, golfer: &str, club: &str) -> Golfer6 {
    let bundled = models::find_scenario(scenario).expect("a bundled scenario");
    let study = gsim_golf::Study::bundled(bundled, &gsim_load::LoadOptions::default()).expect("the bundled scenario");
    let setup = study.setup(Some(golfer), Some(club)).expect("known golfer and club");
    assert_eq!(setup.model.backend, gsim_load::Backend::Bundled, "the reference model runs compiled");
    Golfer6 { scenario: study.scenario().clone(), system: setup.model.system.clone(), constants: setup.constants }
}
