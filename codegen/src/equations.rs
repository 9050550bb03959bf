//! The top-level derivation: a model's equations for every variant, with the
//! names and sizes a runtime needs.

use crate::error::DeriveError;
use crate::expr::{Arena, ExprId, Sym};
use crate::kane::free_equations;
use crate::kin::Kin;
use crate::tape::{InputSlots, Tape, TapeError};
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
    /// Actuator velocity expressions (state functions), per actuator.
    pub actuator_velocity: Vec<ExprId>,
}

impl std::fmt::Debug for Equations {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Equations").field("model", &self.layout.model).field("nodes", &self.arena.len()).finish()
    }
}

/// Derives the equations of motion of every variant of `model`.
pub fn derive(model: &Model) -> Result<Equations, DeriveError> {
    let mut k = Kin::new(model)?;
    let free = free_equations(&mut k)?;
    let mut outputs = Vec::with_capacity(model.outputs.len());
    for o in &model.outputs {
        let e = k.scalar(&o.expr)?;
        outputs.push(k.motion(e));
    }
    let mut actuator_velocity = Vec::new();
    for a in &model.actuators {
        let e = k.scalar(&a.velocity)?;
        actuator_velocity.push(k.motion(e));
    }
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
    Ok(Equations { arena: k.ar, layout, variants, actuator_velocity })
}

/// The two tapes of one variant.
#[derive(Clone, Debug)]
pub struct VariantTapes {
    /// `[q̇, u̇, holding]`.
    pub rhs: Tape,
    /// `[q̇, u̇, holding, reactions, outputs]`.
    pub full: Tape,
}

impl Equations {
    /// Linearizes one variant.
    pub fn tapes(&self, variant: usize) -> Result<VariantTapes, TapeError> {
        let v = &self.variants[variant];
        let n = self.layout.n_inputs();
        let rhs = Tape::build(&self.arena, &v.program, v.rhs_len, &self.layout, n)?;
        let full = Tape::build(&self.arena, &v.program, v.program.outputs.len(), &self.layout, n)?;
        Ok(VariantTapes { rhs, full })
    }
}
