//! The interface between a model's equations and the runtime.
//!
//! Both back ends implement [`System`]: the code `codegen` emits for a bundled
//! model, and the interpreter that runs any model file. The runtime (sim-runtime)
//! sees only this trait — never a symbolic expression.
//!
//! Everything is slices of `f64` in a fixed layout described by [`ModelInfo`]:
//!
//! - input `x = [t, q (n_q), u (n_u), constants (n_c), inputs (n_i)]`;
//! - right-hand side `[q̇ (n_q), u̇ (n_u), holding torques of the variant]`;
//! - full evaluation: the right-hand side, then reactions, then outputs;
//! - auxiliary values `[actuator velocities, lock values, actuator
//!   parameters, limit bounds]` (see [`ModelInfo::aux_layout`]);
//! - constraint values `[position residuals, their Jacobian, the velocity
//!   constraints' matrix and rest]` (see [`ModelInfo::constraint_layout`]);
//! - energy `[kinetic, potential]`.
//!
//! Units are SI and radians. Calls never allocate: the caller owns a
//! [`Scratch`] sized by [`System::scratch_len`].

#![forbid(unsafe_code)]

/// One lock of a variant.
#[derive(Clone, Debug, PartialEq)]
pub struct LockInfo {
    /// Lock name.
    pub name: String,
    /// Index (among the real speeds) of the speed it makes dependent.
    pub speed: usize,
    /// Index of the input that holds it (its value is solved, not given).
    pub held_by: usize,
}

/// One constraint variant.
#[derive(Clone, Debug, PartialEq)]
pub struct VariantInfo {
    /// Variant name.
    pub name: String,
    /// Indices into [`ModelInfo::locks`] of the locks it holds.
    pub locks: Vec<usize>,
}

/// One actuator (muscle torque generator), numbers resolved at evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct ActuatorInfo {
    /// Name.
    pub name: String,
    /// Input it drives.
    pub input: usize,
    /// +1 or -1.
    pub direction: f64,
    /// Output cut to zero above `vmax`.
    pub cutoff: bool,
    /// Has a duration control.
    pub has_duration: bool,
}

/// One `constrain` of the model: a group of scalar residuals.
#[derive(Clone, Debug, PartialEq)]
pub struct ConstraintInfo {
    /// Name.
    pub name: String,
    /// A configuration constraint (`r(q, t) = 0`, held at position and
    /// velocity level) or a motion constraint (on speeds only).
    pub configuration: bool,
    /// Number of scalar residuals.
    pub rows: usize,
    /// Unit of the residuals (SI, as text).
    pub unit: String,
    /// Indices (into the outputs) of the outputs that report each
    /// residual's multiplier: the constraint's force or torque.
    pub reaction_outputs: Vec<usize>,
}

/// One joint limit: a one-sided stop on a coordinate, whose bounds are in
/// the auxiliary values ([`AuxLayout::limit_bounds`]).
#[derive(Clone, Debug, PartialEq)]
pub struct LimitInfo {
    /// Name.
    pub name: String,
    /// Index of the coordinate it stops.
    pub coordinate: usize,
}

/// A named set of constant values.
#[derive(Clone, Debug, PartialEq)]
pub struct ParameterSetInfo {
    /// Dotted name (`club.flexible`).
    pub name: String,
    /// `(constant index, value)`.
    pub values: Vec<(usize, f64)>,
}

/// Names, sizes and defaults of a model.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ModelInfo {
    /// Model name (its file stem).
    pub name: String,
    /// Generalized coordinates.
    pub coordinates: Vec<String>,
    /// Generalized speeds (real ones; auxiliary speeds are not state).
    pub speeds: Vec<String>,
    /// Constants.
    pub constants: Vec<String>,
    /// Default constant values.
    pub constant_defaults: Vec<f64>,
    /// Specified inputs.
    pub inputs: Vec<String>,
    /// Default input values.
    pub input_defaults: Vec<f64>,
    /// Reactions.
    pub reactions: Vec<String>,
    /// Outputs.
    pub outputs: Vec<String>,
    /// Indices (into `outputs`) of the kinematic outputs: those that need no
    /// accelerations, reactions or holding torques, evaluated by
    /// [`System::kinematic`] in this order, in any variant.
    pub kinematic_outputs: Vec<usize>,
    /// Locks.
    pub locks: Vec<LockInfo>,
    /// Variants.
    pub variants: Vec<VariantInfo>,
    /// The variant a simulation starts in.
    pub initial_variant: usize,
    /// Initial coordinates.
    pub initial_q: Vec<f64>,
    /// Initial speeds.
    pub initial_u: Vec<f64>,
    /// Actuators.
    pub actuators: Vec<ActuatorInfo>,
    /// Parameter sets.
    pub parameter_sets: Vec<ParameterSetInfo>,
    /// Auxiliary speeds: not state (always zero in the motion), named so
    /// that a state file may mention them only as zero.
    pub auxiliary_speeds: Vec<String>,
    /// Constraints, in model order; their rows in this order are the rows of
    /// [`System::constraints`].
    pub constraints: Vec<ConstraintInfo>,
    /// Joint limits.
    pub limits: Vec<LimitInfo>,
    /// Units (SI, as text) of the coordinates, speeds, inputs, reactions and
    /// outputs, in that order of lists.
    pub units: Units,
}

/// Units of a model's quantities, as text (`rad`, `m/s`, `N*m`, `1`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Units {
    /// Per coordinate.
    pub coordinates: Vec<String>,
    /// Per speed.
    pub speeds: Vec<String>,
    /// Per input.
    pub inputs: Vec<String>,
    /// Per reaction.
    pub reactions: Vec<String>,
    /// Per output.
    pub outputs: Vec<String>,
}

/// Where the auxiliary values are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AuxLayout {
    /// Actuator velocities start here (one per actuator).
    pub velocities: usize,
    /// Lock values (what each dependent speed equals) start here.
    pub lock_values: usize,
    /// Actuator parameters `[peak, vmax, rise, shape]` per actuator start here.
    pub actuator_params: usize,
    /// Limit bounds `[lower, upper]` per limit start here (an absent bound
    /// is infinite).
    pub limit_bounds: usize,
    /// Total length.
    pub len: usize,
}

/// Where the constraint values are ([`System::constraints`]): with `np`
/// position residuals (the rows of the configuration constraints), `nv`
/// velocity rows (every constraint's, in model order), `nq` coordinates and
/// `nu` speeds,
///
/// - `r(q, t)`, the position residuals, at `position`;
/// - `∂r/∂q`, `np × nq` row-major, at `jacobian`;
/// - `A`, `nv × nu` row-major, at `velocity_matrix`, and `b`, `nv`, at
///   `velocity_rest`: the velocity residuals are `A u + b` (for a
///   configuration constraint `dr/dt`, for a motion constraint its residual).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConstraintLayout {
    /// Position residuals (`np`).
    pub n_position: usize,
    /// Velocity rows (`nv`).
    pub n_velocity: usize,
    /// Offset of `r`.
    pub position: usize,
    /// Offset of `∂r/∂q`.
    pub jacobian: usize,
    /// Offset of `A`.
    pub velocity_matrix: usize,
    /// Offset of `b`.
    pub velocity_rest: usize,
    /// Total length.
    pub len: usize,
}

impl ModelInfo {
    /// Length of the input vector `[t, q, u, constants, inputs]`.
    pub fn n_inputs(&self) -> usize {
        1 + self.coordinates.len() + self.speeds.len() + self.constants.len() + self.inputs.len()
    }

    /// Offset of the constants in the input vector.
    pub fn constants_offset(&self) -> usize {
        1 + self.coordinates.len() + self.speeds.len()
    }

    /// Offset of the specified inputs in the input vector.
    pub fn inputs_offset(&self) -> usize {
        self.constants_offset() + self.constants.len()
    }

    /// Length of the right-hand side of `variant`.
    pub fn rhs_len(&self, variant: usize) -> usize {
        self.coordinates.len() + self.speeds.len() + self.variants[variant].locks.len()
    }

    /// Length of the full evaluation of `variant`.
    pub fn full_len(&self, variant: usize) -> usize {
        self.rhs_len(variant) + self.reactions.len() + self.outputs.len()
    }

    /// Layout of the auxiliary values.
    pub fn aux_layout(&self) -> AuxLayout {
        let na = self.actuators.len();
        let nl = self.locks.len();
        let limit_bounds = na + nl + 4 * na;
        AuxLayout { velocities: 0, lock_values: na, actuator_params: na + nl, limit_bounds, len: limit_bounds + 2 * self.limits.len() }
    }

    /// Layout of the constraint values.
    pub fn constraint_layout(&self) -> ConstraintLayout {
        let np: usize = self.constraints.iter().filter(|c| c.configuration).map(|c| c.rows).sum();
        let nv: usize = self.constraints.iter().map(|c| c.rows).sum();
        let (nq, nu) = (self.coordinates.len(), self.speeds.len());
        let jacobian = np;
        let velocity_matrix = jacobian + np * nq;
        let velocity_rest = velocity_matrix + nv * nu;
        ConstraintLayout { n_position: np, n_velocity: nv, position: 0, jacobian, velocity_matrix, velocity_rest, len: velocity_rest + nv }
    }

    /// Index of a variant by name.
    pub fn variant(&self, name: &str) -> Option<usize> {
        self.variants.iter().position(|v| v.name == name)
    }

    /// Index of an output by name.
    pub fn output(&self, name: &str) -> Option<usize> {
        self.outputs.iter().position(|v| v == name)
    }

    /// Position of output `name` among the kinematic outputs.
    pub fn kinematic_output(&self, name: &str) -> Option<usize> {
        let i = self.output(name)?;
        self.kinematic_outputs.iter().position(|&k| k == i)
    }

    /// Index of a constant by name.
    pub fn constant(&self, name: &str) -> Option<usize> {
        self.constants.iter().position(|v| v == name)
    }

    /// Index of an input by name.
    pub fn input(&self, name: &str) -> Option<usize> {
        self.inputs.iter().position(|v| v == name)
    }
}

/// Reusable working memory of one caller (one per thread).
#[derive(Clone, Debug, Default)]
pub struct Scratch(pub Vec<f64>);

impl Scratch {
    /// Scratch space for `system`.
    pub fn for_system(system: &dyn System) -> Scratch {
        Scratch(vec![0.0; system.scratch_len()])
    }
}

/// A model's equations of motion, one implementation per back end.
pub trait System: Send + Sync {
    /// Names, sizes and defaults.
    fn info(&self) -> &ModelInfo;

    /// Scratch length every evaluation needs.
    fn scratch_len(&self) -> usize;

    /// `[q̇, u̇, holding]` of `variant` at `x` into `out` (length
    /// [`ModelInfo::rhs_len`]). Dependent speeds are replaced by their lock
    /// values; held inputs in `x` are ignored.
    fn rhs(&self, variant: usize, x: &[f64], scratch: &mut Scratch, out: &mut [f64]);

    /// The right-hand side, reactions and outputs (length [`ModelInfo::full_len`]).
    fn full(&self, variant: usize, x: &[f64], scratch: &mut Scratch, out: &mut [f64]);

    /// Actuator velocities, lock values and actuator parameters at `x`
    /// (length [`ModelInfo::aux_layout`]`.len`).
    fn aux(&self, x: &[f64], scratch: &mut Scratch, out: &mut [f64]);

    /// The kinematic outputs ([`ModelInfo::kinematic_outputs`]) at `x`, a
    /// cheap evaluation for events and metrics.
    fn kinematic(&self, x: &[f64], scratch: &mut Scratch, out: &mut [f64]);

    /// The constraints' residuals and Jacobians at `x` (length
    /// [`ModelInfo::constraint_layout`]`.len`), for assembly, projection
    /// and the residual reported by every run.
    fn constraints(&self, x: &[f64], scratch: &mut Scratch, out: &mut [f64]);

    /// `[kinetic energy, potential energy]` at `x` (the model's `ke()` and
    /// `pe()`, springs and limits included).
    fn energy(&self, x: &[f64], scratch: &mut Scratch, out: &mut [f64]);

    /// Which back end this is ("compiled" or "interpreted"), for reports.
    fn backend(&self) -> &'static str;
}

/// Eigenvalues of a symmetric 3×3 matrix, ascending, by cyclic Jacobi
/// rotations (accurate for repeated eigenvalues, unlike the trigonometric
/// closed form). Both back ends call this one function for `principal(...)`,
/// so they agree to the last bit.
pub fn sym3_eigenvalues(mut a: [[f64; 3]; 3]) -> [f64; 3] {
    for _sweep in 0..50 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        let diag = a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2];
        if off == 0.0 || off <= 1e-30 * diag {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = if theta == 0.0 { 1.0 } else { theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt()) };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            let mut r = a;
            for k in 0..3 {
                r[k][p] = c * a[k][p] - s * a[k][q];
                r[k][q] = s * a[k][p] + c * a[k][q];
            }
            let mut n = r;
            for k in 0..3 {
                n[p][k] = c * r[p][k] - s * r[q][k];
                n[q][k] = s * r[p][k] + c * r[q][k];
            }
            a = n;
        }
    }
    let mut e = [a[0][0], a[1][1], a[2][2]];
    e.sort_by(f64::total_cmp);
    e
}

/// The language's `sign`: -1, 0 or 1 (0 at 0, unlike `f64::signum`). Both
/// back ends use it.
pub fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// `x^n` for `n ≥ 0` by repeated squaring, in a fixed order: both back ends
/// call this one function so their results agree to the last bit (LLVM's
/// `powi` lowering may differ between a constant and a variable exponent).
pub fn powi(x: f64, n: i32) -> f64 {
    let mut base = x;
    let mut e = n.unsigned_abs();
    let mut acc = 1.0;
    while e > 0 {
        if e & 1 == 1 {
            acc *= base;
        }
        e >>= 1;
        if e > 0 {
            base *= base;
        }
    }
    if n < 0 { 1.0 / acc } else { acc }
}

/// The name among `candidates` that `name` most likely misspells: equal
/// ignoring case, or within an edit distance of a third of its length
/// (insertions, deletions, substitutions, adjacent transpositions), ties
/// broken alphabetically. The model checker and the runtime's file readers
/// both call it, so every "did you mean" reads alike.
pub fn suggest<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let lower = name.to_lowercase();
    let mut best: Option<(usize, &str)> = None;
    for c in candidates {
        if c == name {
            continue;
        }
        let d = if c.to_lowercase() == lower { 0 } else { edit_distance(&lower, &c.to_lowercase()) };
        let limit = (name.chars().count().max(c.chars().count()) / 3).max(1);
        if d <= limit && best.is_none_or(|(bd, bc)| d < bd || (d == bd && c < bc)) {
            best = Some((d, c));
        }
    }
    best.map(|(_, c)| c)
}

/// Optimal-string-alignment distance: insertions, deletions, substitutions and
/// adjacent transpositions ("TILT" vs "TLIT") each cost one.
fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let w = b.len() + 1;
    let mut d = vec![0usize; (a.len() + 1) * w];
    for i in 0..=a.len() {
        d[i * w] = i;
    }
    for j in 0..=b.len() {
        d[j] = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut v = (d[(i - 1) * w + j - 1] + cost).min(d[(i - 1) * w + j] + 1).min(d[i * w + j - 1] + 1);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                v = v.min(d[(i - 2) * w + j - 2] + 1);
            }
            d[i * w + j] = v;
        }
    }
    d[a.len() * w + b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn powers() {
        assert_eq!(powi(2.0, 10), 1024.0);
        assert_eq!(powi(3.0, 0), 1.0);
        assert_eq!(powi(2.0, -2), 0.25);
    }

    #[test]
    fn eigenvalues() {
        let e = sym3_eigenvalues([[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 5.0]]);
        assert!((e[0] - 1.0).abs() < 1e-14 && (e[1] - 3.0).abs() < 1e-14 && (e[2] - 5.0).abs() < 1e-14);
        // Repeated eigenvalues come out exactly.
        let e = sym3_eigenvalues([[1e-3, 0.0, 0.0], [0.0, 1e-3, 0.0], [0.0, 0.0, 6e-4]]);
        assert_eq!(e, [6e-4, 1e-3, 1e-3]);
    }
}
