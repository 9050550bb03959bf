//! STATE JSON: the input of `gsim eval` (CONTRACT.md).
//!
//! ```json
//! { "t": 0.0, "q": {"QA3": 4.71}, "u": {"U1": -5.0},
//!   "constants": {"K1": 536.0}, "inputs": {"TNA": 10.0} }
//! ```
//! Every coordinate and (real) speed must be given; constants override the
//! model's defaults; inputs not given are 0. Unknown names are errors. Values
//! are SI and radians.

use crate::Reported;
use gsim_system::ModelInfo;
use serde::Deserialize;
use std::collections::BTreeMap;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StateFile {
    #[serde(default)]
    t: f64,
    q: BTreeMap<String, f64>,
    u: BTreeMap<String, f64>,
    #[serde(default)]
    constants: BTreeMap<String, f64>,
    #[serde(default)]
    inputs: BTreeMap<String, f64>,
}

/// A full input vector `[t, q, u, constants, inputs]` and which inputs were given.
pub(crate) struct Inputs {
    pub(crate) x: Vec<f64>,
    pub(crate) given_inputs: Vec<String>,
}

/// The model's initial values: coordinates and speeds as declared, default
/// constants and inputs, t = 0.
pub(crate) fn initial(info: &ModelInfo) -> Inputs {
    let mut x = vec![0.0];
    x.extend(&info.initial_q);
    x.extend(&info.initial_u);
    x.extend(&info.constant_defaults);
    x.extend(&info.input_defaults);
    Inputs { x, given_inputs: Vec::new() }
}

/// Reads a STATE JSON file against a model.
pub(crate) fn read(path: &std::path::Path, model: &model_dsl::Model, info: &ModelInfo) -> Result<Inputs, Reported> {
    let where_ = path.display();
    let text = std::fs::read_to_string(path).map_err(|e| Reported(format!("error: cannot read {where_}: {e}")))?;
    let s: StateFile =
        serde_json::from_str(&text).map_err(|e| Reported(format!("error: {where_}: not a STATE JSON file: {e}")))?;
    let mut x = initial(info).x;
    let nq = info.coordinates.len();
    let nu = info.speeds.len();
    let nc = info.constants.len();
    x[0] = s.t;
    let mut errors = Vec::new();
    fill(&s.q, &info.coordinates, &mut x[1..1 + nq], "coordinate", true, &mut errors);
    // Auxiliary speeds are zero by definition; accept them only as zero.
    let mut u = s.u.clone();
    for sp in model.speeds.iter().filter(|sp| sp.auxiliary) {
        if let Some(v) = u.remove(&sp.name) {
            if v != 0.0 {
                errors.push(format!("`{}` is an auxiliary speed, always 0 (given {v})", sp.name));
            }
        }
    }
    fill(&u, &info.speeds, &mut x[1 + nq..1 + nq + nu], "speed", true, &mut errors);
    fill(&s.constants, &info.constants, &mut x[1 + nq + nu..1 + nq + nu + nc], "constant", false, &mut errors);
    // Inputs not given are 0, not the model's default (CONTRACT.md).
    for v in &mut x[1 + nq + nu + nc..] {
        *v = 0.0;
    }
    fill(&s.inputs, &info.inputs, &mut x[1 + nq + nu + nc..], "input", false, &mut errors);
    if !errors.is_empty() {
        let msg: String = errors.iter().map(|e| format!("error: {where_}: {e}\n")).collect();
        return Err(Reported(msg));
    }
    Ok(Inputs { x, given_inputs: s.inputs.keys().cloned().collect() })
}

fn fill(
    given: &BTreeMap<String, f64>,
    names: &[String],
    slots: &mut [f64],
    what: &str,
    required: bool,
    errors: &mut Vec<String>,
) {
    for (name, v) in given {
        match names.iter().position(|n| n == name) {
            Some(i) => {
                if v.is_finite() {
                    slots[i] = *v;
                } else {
                    errors.push(format!("{what} `{name}` is not a finite number"));
                }
            }
            None => {
                let hint = model_dsl::diag::suggest(name, names.iter().map(String::as_str))
                    .map_or(String::new(), |s| format!("; did you mean `{s}`?"));
                errors.push(format!("unknown {what} `{name}`{hint}"));
            }
        }
    }
    if required {
        let missing: Vec<&str> = names.iter().filter(|n| !given.contains_key(*n)).map(String::as_str).collect();
        if !missing.is_empty() {
            errors.push(format!("missing {what}{} {}", if missing.len() == 1 { "" } else { "s" }, missing.join(", ")));
        }
    }
}
