//! The top-level derivation: a model's equations for every variant, with the
//! names and sizes a runtime needs.

use crate::error::DeriveError;
use crate::expr::{Arena, Sym};
use crate::kane::free_equations;
use crate::kin::Kin;
use crate::tape::{InputSlots, Tape, TapeError};
use crate::program::Program;
use crate::variants::{VariantProgram, variant_programs};
use model_dsl::Model;

/// Sizes and names, in the order of the state and input vectors.
#[derive(Clone, Debug, Default)]
pub struct Layout {
    /// Model name.
    pub model: String,
    /// Coordinates.
    pub coordinates: Vec<String>,
    /// Real speeds (the state's speeds), with their model indices.
    pub speeds: Vec<String>,
    /// Model index of each state speed.
    pub speed_index: Vec<u32>,
    /// Constants and defaults.
    pub constants: Vec<(String, f64)>,
    /// Specified inputs and defaults.
    pub inputs: Vec<(String, f64)>,
    /// Reactions.
    pub reactions: Vec<String>,
    /// Outputs.
    pub outputs: Vec<String>,
}

impl Layout {
    /// Number of tape input slots: `[t, q, u, constants, inputs]`.
    pub fn n_inputs(&self) -> usize {
        1 + self.coordinates.len() + self.speeds.len() + self.constants.len() + self.inputs.len()
    }
}

impl InputSlots for Layout {
    fn slot(&self, s: Sym) -> Option<u32> {
        let nq = self.coordinates.len() as u32;
        let nu = self.speeds.len() as u32;
        let nc = self.constants.len() as u32;
        match s {
            Sym::Time => Some(0),
            Sym::Coord(i) => Some(1 + i),
            Sym::Speed(i) => self.speed_index.iter().position(|&x| x == i).map(|p| 1 + nq + p as u32),
            Sym::Const(i) => Some(1 + nq + nu + i),
            Sym::Input(i) => Some(1 + nq + nu + nc + i),
            _ => None,
        }
    }
}

/// A model's derived equations.
pub struct Equations {
    /// The expressions.
    pub arena: Arena,
    /// Names and sizes.
    pub layout: Layout,
    /// One program per variant, in model order.
    pub variants: Vec<VariantProgram>,
    /// `[actuator velocities, lock values, actuator parameters (peak, vmax,
    /// rise, shape) per actuator]`, see [`gsim_system::AuxLayout`].
    pub aux: Program,
    /// The kinematic outputs (see [`gsim_system::ModelInfo::kinematic_outputs`]).
    pub kinematic: Program,
    /// The constraints' residuals and Jacobians (see
    /// [`gsim_system::ConstraintLayout`]).
    pub constraints: Program,
    /// `[kinetic energy, potential energy]`.
    pub energy: Program,
    /// What the runtime needs to know of the model.
    pub info: gsim_system::ModelInfo,
}

impl std::fmt::Debug for Equations {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Equations").field("model", &self.layout.model).field("nodes", &self.arena.len()).finish()
    }
}

/// Derives the equations of motion of every variant of `model`.
pub fn derive(model: &Model) -> Result<Equations, DeriveError> {
    let result = derive_reporting(model);
    crate::progress::finish();
    result
}

fn derive_reporting(model: &Model) -> Result<Equations, DeriveError> {
    crate::progress::report("kinematics", 0, 1, 0);
    let mut k = Kin::new(model)?;
    let free = free_equations(&mut k)?;
    let mut outputs = Vec::with_capacity(model.outputs.len());
    for o in &model.outputs {
        let e = k.scalar(&o.expr)?;
        outputs.push(k.motion(e));
    }
    let mut aux = Vec::new();
    for a in &model.actuators {
        let e = k.scalar(&a.velocity)?;
        aux.push(k.motion(e));
    }
    for l in &model.locks {
        let e = k.scalar(&l.value)?;
        aux.push(e);
    }
    for a in &model.actuators {
        for p in [&a.peak, &a.vmax, &a.rise, &a.shape] {
            aux.push(k.scalar(p)?);
        }
    }
    for l in &model.limits {
        for (bound, none) in [(&l.lower, f64::NEG_INFINITY), (&l.upper, f64::INFINITY)] {
            aux.push(match bound {
                Some(b) => k.scalar(b)?,
                None => k.ar.num(none),
            });
        }
    }
    let constraints = constraint_program(&mut k, &free)?;
    let ke = k.kinetic_energy()?;
    let pe = k.potential_energy()?;
    crate::progress::report("constraint variants", 0, model.variants.len(), k.ar.len());
    k.ar.check_size()?;
    let variants = variant_programs(&mut k, &free, &outputs)?;
    let layout = Layout {
        model: model.name.clone(),
        coordinates: model.coordinates.iter().map(|c| c.name.clone()).collect(),
        speeds: free.real.iter().map(|&i| model.speeds[i as usize].name.clone()).collect(),
        speed_index: free.real.clone(),
        constants: model.constants.iter().map(|c| (c.name.clone(), c.value)).collect(),
        inputs: model.inputs.iter().map(|i| (i.name.clone(), i.default)).collect(),
        reactions: model.reactions.iter().map(|r| r.name.clone()).collect(),
        outputs: model.outputs.iter().map(|o| o.name.clone()).collect(),
    };
    // Outputs computable from the state alone, in any variant.
    let held: Vec<u32> = model.locks.iter().map(|l| l.held_by.0).collect();
    let mut kinematic_outputs = Vec::new();
    let mut kinematic = Vec::new();
    for (i, &o) in outputs.iter().enumerate() {
        let state_only = k.ar.symbols(o).iter().all(|s| match s {
            Sym::SpeedDot(_) | Sym::Reaction(_) | Sym::Multiplier(_) | Sym::InputDot(..) | Sym::Temp(_) => false,
            Sym::Input(j) => !held.contains(j),
            _ => true,
        });
        if state_only {
            kinematic_outputs.push(i);
            kinematic.push(o);
        }
    }
    let mut info = model_info(model, &layout);
    info.kinematic_outputs = kinematic_outputs;
    Ok(Equations {
        arena: k.ar,
        layout,
        variants,
        aux: Program { bindings: Vec::new(), outputs: aux },
        kinematic: Program { bindings: Vec::new(), outputs: kinematic },
        constraints,
        energy: Program { bindings: Vec::new(), outputs: vec![ke, pe] },
        info,
    })
}

/// The constraint values of [`gsim_system::ConstraintLayout`]: position
/// residuals of the configuration constraints and `∂r/∂q`, then for every
/// constraint the velocity residual `A u + b` as `A = ∂ṙ/∂u` and `b = ṙ|u=0`
/// (a configuration constraint's rate through the kinematic equations, a
/// motion constraint's residual), all in the actual motion.
fn constraint_program(k: &mut Kin<'_>, free: &crate::kane::FreeEquations) -> Result<Program, DeriveError> {
    let m = k.m;
    let (mut position, mut jacobian, mut matrix, mut rest) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let zero = k.ar.zero();
    let real = free.real.clone();
    let no_speeds = |s: Sym| match s {
        Sym::Speed(i) if real.contains(&i) => Some(zero),
        _ => None,
    };
    let mut memo = rustc_hash::FxHashMap::default();
    for c in &m.constraints {
        for r in &c.residuals {
            let g0 = k.scalar(r)?;
            let g0 = k.motion(g0);
            let rate = match c.kind {
                model_dsl::model::ConstraintKind::Configuration => {
                    position.push(g0);
                    for q in 0..m.coordinates.len() {
                        jacobian.push(k.ar.diff(g0, Sym::Coord(q as u32)));
                    }
                    let d = k.td.dt(&mut k.ar, g0);
                    k.motion(d)
                }
                model_dsl::model::ConstraintKind::Motion => g0,
            };
            for &s in &free.real {
                matrix.push(k.ar.diff(rate, Sym::Speed(s)));
            }
            rest.push(k.ar.subs(rate, &no_speeds, &mut memo));
        }
    }
    let outputs = position.into_iter().chain(jacobian).chain(matrix).chain(rest).collect();
    Ok(Program { bindings: Vec::new(), outputs })
}

/// The runtime's view of a model.
fn model_info(m: &Model, l: &Layout) -> gsim_system::ModelInfo {
    use gsim_system::*;
    let state_speed = |s: u32| l.speed_index.iter().position(|&x| x == s).expect("locks hold real speeds");
    ModelInfo {
        name: m.name.clone(),
        coordinates: l.coordinates.clone(),
        speeds: l.speeds.clone(),
        constants: l.constants.iter().map(|(n, _)| n.clone()).collect(),
        constant_defaults: l.constants.iter().map(|(_, v)| *v).collect(),
        inputs: l.inputs.iter().map(|(n, _)| n.clone()).collect(),
        input_defaults: l.inputs.iter().map(|(_, v)| *v).collect(),
        reactions: l.reactions.clone(),
        outputs: l.outputs.clone(),
        kinematic_outputs: Vec::new(),
        locks: m
            .locks
            .iter()
            .map(|k| LockInfo { name: k.name.clone(), speed: state_speed(k.speed.0), held_by: k.held_by.index() })
            .collect(),
        variants: m
            .variants
            .iter()
            .map(|v| VariantInfo { name: v.name.clone(), locks: v.locks.iter().map(|x| x.index()).collect() })
            .collect(),
        initial_variant: m.initial_variant.index(),
        initial_q: m.coordinates.iter().map(|c| c.initial).collect(),
        initial_u: l.speed_index.iter().map(|&i| m.speeds[i as usize].initial).collect(),
        actuators: m
            .actuators
            .iter()
            .map(|a| ActuatorInfo {
                name: a.name.clone(),
                input: a.input.index(),
                direction: a.direction,
                cutoff: a.cutoff,
                has_duration: a.has_duration,
            })
            .collect(),
        auxiliary_speeds: m.speeds.iter().filter(|s| s.auxiliary).map(|s| s.name.clone()).collect(),
        constraints: m
            .constraints
            .iter()
            .map(|c| ConstraintInfo {
                name: c.name.clone(),
                configuration: c.kind == model_dsl::model::ConstraintKind::Configuration,
                rows: c.residuals.len(),
                unit: unit(c.dims, "1"),
                reaction_outputs: c.reaction_outputs.iter().map(|o| l.outputs.iter().position(|x| x == o).expect("a reaction output")).collect(),
            })
            .collect(),
        limits: m.limits.iter().map(|x| LimitInfo { name: x.name.clone(), coordinate: x.coordinate.index() }).collect(),
        parameter_sets: m
            .parameter_sets
            .iter()
            .map(|p| ParameterSetInfo { name: p.name.clone(), values: p.values.iter().map(|(c, v)| (c.index(), *v)).collect() })
            .collect(),
        units: Units {
            coordinates: m.coordinates.iter().map(|c| unit(c.dims, "rad")).collect(),
            speeds: l.speed_index.iter().map(|&i| unit(m.speeds[i as usize].dims, "rad")).collect(),
            inputs: m.inputs.iter().map(|i| unit(i.dims, "1")).collect(),
            reactions: m.reactions.iter().map(|r| unit(r.dims, "1")).collect(),
            outputs: m.outputs.iter().map(|o| unit(o.dims, "1")).collect(),
        },
    }
}

/// A unit as text; `angle` names the dimensionless unit (radians for
/// coordinates, so speeds of angles read `rad/s`).
fn unit(d: model_dsl::units::Dims, angle: &str) -> String {
    use model_dsl::units::Dims;
    if d.is_none() {
        angle.to_string()
    } else if angle == "rad" && d == Dims::RATE {
        "rad/s".to_string()
    } else {
        d.to_string()
    }
}

/// The two tapes of one variant; `rhs` is exactly the prefix of `full`.
#[derive(Clone, Debug)]
pub struct VariantTapes {
    /// `[q̇, u̇, holding]`.
    pub rhs: Tape,
    /// `[q̇, u̇, holding, reactions, outputs]`.
    pub full: Tape,
}

impl Equations {
    /// Linearizes the kinematic outputs.
    pub fn kinematic_tape(&self) -> Result<Tape, TapeError> {
        Tape::build(&self.arena, &self.kinematic, self.kinematic.outputs.len(), &self.layout, self.layout.n_inputs())
    }

    /// Linearizes the constraint program.
    pub fn constraint_tape(&self) -> Result<Tape, TapeError> {
        Tape::build(&self.arena, &self.constraints, self.constraints.outputs.len(), &self.layout, self.layout.n_inputs())
    }

    /// Linearizes the energy program.
    pub fn energy_tape(&self) -> Result<Tape, TapeError> {
        Tape::build(&self.arena, &self.energy, self.energy.outputs.len(), &self.layout, self.layout.n_inputs())
    }

    /// Linearizes the auxiliary program.
    pub fn aux_tape(&self) -> Result<Tape, TapeError> {
        Tape::build(&self.arena, &self.aux, self.aux.outputs.len(), &self.layout, self.layout.n_inputs())
    }

    /// Linearizes one variant.
    pub fn tapes(&self, variant: usize) -> Result<VariantTapes, TapeError> {
        let v = &self.variants[variant];
        let n = self.layout.n_inputs();
        let full = Tape::build_grouped(&self.arena, &v.program, v.rhs_len, v.program.outputs.len(), &self.layout, n)?;
        let rhs = full.prefix();
        Ok(VariantTapes { rhs, full })
    }
}
