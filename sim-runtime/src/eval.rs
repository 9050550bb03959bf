//! One evaluation of a model's equations at a state, as EVAL JSON
//! (CONTRACT.md): `udot`, `qdot`, the variant's holding torques and every
//! output, by name. `gsim eval` prints it; the Python bindings return it.

use crate::state::State;
use gsim_system::{ModelInfo, Scratch, System};
use serde_json::{Map, Value, json};

/// Why an evaluation has no answer.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EvalError {
    /// No variant of that name.
    #[error("unknown variant `{name}` (the model has {variants}){hint}")]
    UnknownVariant {
        /// The name asked for.
        name: String,
        /// The model's variants.
        variants: String,
        /// `; did you mean ...?` or nothing.
        hint: String,
    },
    /// A held input given a value.
    #[error("`{input}` holds a lock in variant `{variant}`, so it is an unknown there; remove it from `inputs`")]
    HeldInputGiven {
        /// The input.
        input: String,
        /// The variant.
        variant: String,
    },
    /// Some values came out infinite or NaN.
    #[error("the equations of variant `{variant}` are singular or undefined at this state: {names} not finite (is the mass matrix singular, a constraint redundant, or an output out of its domain?)")]
    NotFinite {
        /// The variant.
        variant: String,
        /// The quantities.
        names: String,
    },
}

/// The index of variant `name`, or the model's first.
pub fn variant_index(info: &ModelInfo, name: Option<&str>) -> Result<usize, EvalError> {
    let Some(name) = name else { return Ok(0) };
    info.variant(name).ok_or_else(|| {
        let names: Vec<&str> = info.variants.iter().map(|v| v.name.as_str()).collect();
        let hint = gsim_system::suggest(name, names.iter().copied()).map_or(String::new(), |s| format!("; did you mean `{s}`?"));
        EvalError::UnknownVariant { name: name.to_string(), variants: names.join(", "), hint }
    })
}

/// EVAL JSON of `system` in `variant` at `state`. No actuator and no runtime
/// logic: the inputs are the state's; a held input is an unknown and must
/// not be given.
pub fn eval_json(system: &dyn System, variant: usize, state: &State) -> Result<Value, EvalError> {
    let info = system.info();
    for &l in &info.variants[variant].locks {
        let name = &info.inputs[info.locks[l].held_by];
        if state.given_inputs.iter().any(|g| g == name) {
            return Err(EvalError::HeldInputGiven { input: name.clone(), variant: info.variants[variant].name.clone() });
        }
    }
    let mut out = vec![0.0; info.full_len(variant)];
    system.full(variant, &state.x, &mut Scratch::for_system(system), &mut out);
    let (nq, nu) = (info.coordinates.len(), info.speeds.len());
    let held: Vec<&str> = info.variants[variant].locks.iter().map(|&l| info.inputs[info.locks[l].held_by].as_str()).collect();
    let (nh, nr) = (held.len(), info.reactions.len());
    let mut bad: Vec<String> = Vec::new();
    let mut section = |names: &mut dyn Iterator<Item = &str>, values: &[f64]| -> Map<String, Value> {
        let mut m = Map::new();
        for (n, x) in names.zip(values) {
            if !x.is_finite() {
                bad.push(n.to_string());
            }
            m.insert(n.to_string(), json!(x));
        }
        m
    };
    let udot = section(&mut info.speeds.iter().map(String::as_str), &out[nq..nq + nu]);
    let qdot = section(&mut info.coordinates.iter().map(String::as_str), &out[..nq]);
    let holding = section(&mut held.iter().copied(), &out[nq + nu..nq + nu + nh]);
    let outputs = section(&mut info.outputs.iter().map(String::as_str), &out[nq + nu + nh + nr..]);
    if !bad.is_empty() {
        return Err(EvalError::NotFinite { variant: info.variants[variant].name.clone(), names: bad.join(", ") });
    }
    Ok(json!({
        "variant": info.variants[variant].name,
        "udot": udot,
        "qdot": qdot,
        "holding": holding,
        "outputs": outputs,
    }))
}
