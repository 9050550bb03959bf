//! The interpreter: evaluates a model's tapes without compiling Rust and
//! without allocating.
//!
//! [`Tape::eval`] is the reference evaluator: one operation per dispatch, one
//! register per operation, simple enough to check by eye. [`Interpreter`]
//! runs each tape in its [`CompiledTape`] form instead (see [`compiled`]):
//! the same operations on the same operands, so the same bits as the
//! reference and as the emitted Rust, several times faster.

pub mod compiled;
#[cfg(test)]
mod tests;

pub use compiled::CompiledTape;

use crate::tape::{Op, Tape};

impl Tape {
    /// Registers needed by [`Tape::eval`].
    pub fn scratch_len(&self) -> usize {
        self.ops.len()
    }

    /// Evaluates the tape: `inputs` by slot, `regs` scratch of
    /// [`Tape::scratch_len`], results into `out` (one per output).
    pub fn eval(&self, inputs: &[f64], regs: &mut [f64], out: &mut [f64]) {
        debug_assert!(inputs.len() >= self.n_inputs && regs.len() >= self.ops.len() && out.len() >= self.outputs.len());
        for (i, op) in self.ops.iter().enumerate() {
            let v = match *op {
                Op::Input(s) => inputs[s as usize],
                Op::Const(c) => c,
                Op::Add(a, b) => regs[a as usize] + regs[b as usize],
                Op::Sub(a, b) => regs[a as usize] - regs[b as usize],
                Op::Mul(a, b) => regs[a as usize] * regs[b as usize],
                Op::Div(a, b) => regs[a as usize] / regs[b as usize],
                Op::Neg(a) => -regs[a as usize],
                Op::Powi(a, n) => gsim_system::powi(regs[a as usize], n),
                Op::Pow(a, b) => regs[a as usize].powf(regs[b as usize]),
                Op::F1(f, a) => f.apply(regs[a as usize]),
                Op::Atan2(y, x) => regs[y as usize].atan2(regs[x as usize]),
                Op::Eig3(k, m) => {
                    let x = m.map(|r| regs[r as usize]);
                    gsim_system::sym3_eigenvalues([[x[0], x[3], x[5]], [x[3], x[1], x[4]], [x[5], x[4], x[2]]])[k as usize]
                }
            };
            regs[i] = v;
        }
        for (o, &r) in out.iter_mut().zip(&self.outputs) {
            *o = regs[r as usize];
        }
    }
}

/// A model's equations ready to evaluate without compiling: one pair of tapes
/// per variant and the auxiliary tape, behind the [`gsim_system::System`]
/// trait like compiled code.
#[derive(Debug)]
pub struct Interpreter {
    /// Names and sizes of the tape slots.
    pub layout: crate::Layout,
    /// Variant names, in model order.
    pub variant_names: Vec<String>,
    /// Held inputs of each variant (input indices), in lock order.
    pub held: Vec<Vec<u32>>,
    /// The tapes of each variant. The interpreter runs their
    /// [`CompiledTape`] forms, made from these when it is made.
    pub tapes: Vec<crate::VariantTapes>,
    /// The auxiliary tape.
    pub aux: Tape,
    /// The kinematic-outputs tape.
    pub kinematic: Tape,
    /// The constraints' tape.
    pub constraints: Tape,
    /// The energy tape.
    pub energy: Tape,
    info: gsim_system::ModelInfo,
    /// What runs: `rhs` and `full` of each variant, compiled from `tapes`
    /// when the interpreter is made.
    fast: Vec<FastVariant>,
    fast_aux: CompiledTape,
    fast_kinematic: CompiledTape,
    fast_constraints: CompiledTape,
    fast_energy: CompiledTape,
    scratch: usize,
}

/// The compiled forms of one variant's tapes.
#[derive(Debug)]
struct FastVariant {
    rhs: CompiledTape,
    full: CompiledTape,
}

impl Interpreter {
    /// Derives and linearizes every variant of a model.
    pub fn new(model: &model_dsl::Model) -> Result<Interpreter, crate::DeriveError> {
        let eq = crate::derive(model)?;
        Self::from_equations(&eq)
    }

    /// Linearizes already derived equations.
    pub fn from_equations(eq: &crate::Equations) -> Result<Interpreter, crate::DeriveError> {
        let err = |e: crate::tape::TapeError| crate::DeriveError::Unsupported(e.0);
        let mut tapes = Vec::with_capacity(eq.variants.len());
        for i in 0..eq.variants.len() {
            tapes.push(eq.tapes(i).map_err(err)?);
        }
        let aux = eq.aux_tape().map_err(err)?;
        let kinematic = eq.kinematic_tape().map_err(err)?;
        let constraints = eq.constraint_tape().map_err(err)?;
        let energy = eq.energy_tape().map_err(err)?;
        let fast: Vec<FastVariant> =
            tapes.iter().map(|t| FastVariant { rhs: CompiledTape::new(&t.rhs), full: CompiledTape::new(&t.full) }).collect();
        let (fast_aux, fast_kinematic) = (CompiledTape::new(&aux), CompiledTape::new(&kinematic));
        let (fast_constraints, fast_energy) = (CompiledTape::new(&constraints), CompiledTape::new(&energy));
        let scratch = fast
            .iter()
            .flat_map(|f| [f.rhs.scratch_len(), f.full.scratch_len()])
            .chain([fast_aux.scratch_len(), fast_kinematic.scratch_len(), fast_constraints.scratch_len(), fast_energy.scratch_len()])
            .max()
            .unwrap_or(0);
        Ok(Interpreter {
            layout: eq.layout.clone(),
            variant_names: eq.variants.iter().map(|v| v.name.clone()).collect(),
            held: eq.variants.iter().map(|v| v.held.clone()).collect(),
            tapes,
            aux,
            kinematic,
            constraints,
            energy,
            info: eq.info.clone(),
            fast,
            fast_aux,
            fast_kinematic,
            fast_constraints,
            fast_energy,
            scratch,
        })
    }

    /// Number of outputs of the full tape of `variant`:
    /// `[q̇, u̇, holding, reactions, outputs]`.
    pub fn full_len(&self, variant: usize) -> usize {
        self.tapes[variant].full.outputs.len()
    }

    /// Evaluates everything for `variant` at the input vector
    /// `[t, q, u, constants, inputs]` (see [`crate::Layout`]).
    pub fn eval_full(&self, variant: usize, x: &[f64], scratch: &mut Vec<f64>, out: &mut [f64]) {
        run(&self.fast[variant].full, x, scratch, out);
    }

    /// The compiled form of the right-hand side (`full == false`) or full
    /// tape of `variant`.
    pub fn compiled(&self, variant: usize, full: bool) -> &CompiledTape {
        let f = &self.fast[variant];
        if full { &f.full } else { &f.rhs }
    }
}

/// Evaluates `t`, growing `scratch` first if a caller made it too short (once;
/// [`gsim_system::Scratch::for_system`] makes it long enough).
fn run(t: &CompiledTape, x: &[f64], scratch: &mut Vec<f64>, out: &mut [f64]) {
    if scratch.len() < t.scratch_len() {
        scratch.resize(t.scratch_len(), 0.0);
    }
    t.eval(x, scratch, out);
}

impl gsim_system::System for Interpreter {
    fn info(&self) -> &gsim_system::ModelInfo {
        &self.info
    }

    fn scratch_len(&self) -> usize {
        self.scratch
    }

    fn rhs(&self, variant: usize, x: &[f64], scratch: &mut gsim_system::Scratch, out: &mut [f64]) {
        run(&self.fast[variant].rhs, x, &mut scratch.0, out);
    }

    fn full(&self, variant: usize, x: &[f64], scratch: &mut gsim_system::Scratch, out: &mut [f64]) {
        run(&self.fast[variant].full, x, &mut scratch.0, out);
    }

    fn aux(&self, x: &[f64], scratch: &mut gsim_system::Scratch, out: &mut [f64]) {
        run(&self.fast_aux, x, &mut scratch.0, out);
    }

    fn kinematic(&self, x: &[f64], scratch: &mut gsim_system::Scratch, out: &mut [f64]) {
        run(&self.fast_kinematic, x, &mut scratch.0, out);
    }

    fn constraints(&self, x: &[f64], scratch: &mut gsim_system::Scratch, out: &mut [f64]) {
        run(&self.fast_constraints, x, &mut scratch.0, out);
    }

    fn energy(&self, x: &[f64], scratch: &mut gsim_system::Scratch, out: &mut [f64]) {
        run(&self.fast_energy, x, &mut scratch.0, out);
    }

    fn backend(&self) -> &'static str {
        "interpreted"
    }
}
