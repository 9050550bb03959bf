//! STATE JSON (CONTRACT.md): a model's time, coordinates, speeds, constants
//! and inputs by name — what `gsim eval`, `simulate` and `assemble` read and
//! what `simulate` and `assemble` write.
//!
//! ```json
//! { "t": 0.0, "q": {"QA3": 4.71}, "u": {"U1": -5.0},
//!   "constants": {"K1": 536.0}, "inputs": {"TNA": 10.0} }
//! ```
//! Every coordinate and (real) speed must be given; auxiliary speeds only as
//! zero; constants override the model's defaults; inputs not given are 0.
//! Unknown names are errors, each with the closest name the model has.
//! Values are SI and radians.

use gsim_system::ModelInfo;
use serde::Deserialize;
use serde_json::{Map, Value, json};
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

/// A full input vector `[t, q, u, constants, inputs]` and the inputs given
/// by name.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// `[t, q, u, constants, inputs]`.
    pub x: Vec<f64>,
    /// The inputs the file named (a held input in a locked variant must not
    /// be given).
    pub given_inputs: Vec<String>,
}

/// Why a state file does not fit its model: every problem found, one a line.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{}", problems.iter().map(|p| format!("{file}: {p}")).collect::<Vec<_>>().join("\nerror: "))]
pub struct StateError {
    /// The file.
    pub file: String,
    /// What is wrong, one entry per problem.
    pub problems: Vec<String>,
}

impl State {
    /// The model's initial values: coordinates and speeds as declared,
    /// default constants and inputs, t = 0.
    pub fn initial(info: &ModelInfo) -> State {
        let mut x = vec![0.0];
        x.extend(&info.initial_q);
        x.extend(&info.initial_u);
        x.extend(&info.constant_defaults);
        x.extend(&info.input_defaults);
        State { x, given_inputs: Vec::new() }
    }

    /// Reads STATE JSON text against a model; `file` names it in errors.
    pub fn parse(text: &str, file: &str, info: &ModelInfo) -> Result<State, StateError> {
        let err = |problems: Vec<String>| StateError { file: file.to_string(), problems };
        let s: StateFile = crate::files::json_from_str(text).map_err(|e| err(vec![format!("not a STATE JSON file: {e}")]))?;
        let mut x = State::initial(info).x;
        let nq = info.coordinates.len();
        let nu = info.speeds.len();
        let nc = info.constants.len();
        if !s.t.is_finite() {
            return Err(err(vec![format!("`t` is not a finite number ({})", s.t)]));
        }
        x[0] = s.t;
        let mut problems = Vec::new();
        fill(&s.q, &info.coordinates, &mut x[1..1 + nq], "coordinate", true, &mut problems);
        // Auxiliary speeds are zero by definition; accept them only as zero.
        let mut u = s.u.clone();
        for name in &info.auxiliary_speeds {
            if let Some(v) = u.remove(name) {
                if v != 0.0 {
                    problems.push(format!("`{name}` is an auxiliary speed, always 0 (given {v})"));
                }
            }
        }
        fill(&u, &info.speeds, &mut x[1 + nq..1 + nq + nu], "speed", true, &mut problems);
        fill(&s.constants, &info.constants, &mut x[1 + nq + nu..1 + nq + nu + nc], "constant", false, &mut problems);
        // Inputs not given are 0, not the model's default (CONTRACT.md).
        for v in &mut x[1 + nq + nu + nc..] {
            *v = 0.0;
        }
        fill(&s.inputs, &info.inputs, &mut x[1 + nq + nu + nc..], "input", false, &mut problems);
        if !problems.is_empty() {
            return Err(err(problems));
        }
        Ok(State { x, given_inputs: s.inputs.keys().cloned().collect() })
    }

    /// Reads a STATE JSON file against a model.
    pub fn read(path: &std::path::Path, info: &ModelInfo) -> Result<State, StateError> {
        let file = path.display().to_string();
        let text = crate::files::read_text(path, crate::files::MAX_INPUT_BYTES)
            .map_err(|e| StateError { file: file.clone(), problems: vec![format!("cannot read it: {e}")] })?;
        State::parse(&text, &file, info)
    }

    /// `[q, u]`.
    pub fn y(&self, info: &ModelInfo) -> &[f64] {
        &self.x[1..1 + info.coordinates.len() + info.speeds.len()]
    }

    /// STATE JSON of this state: every coordinate, speed, constant and input.
    pub fn to_json(&self, info: &ModelInfo) -> Value {
        let (nq, nu, nc) = (info.coordinates.len(), info.speeds.len(), info.constants.len());
        let section = |names: &[String], values: &[f64]| -> Value {
            Value::Object(names.iter().zip(values).map(|(n, v)| (n.clone(), json!(v))).collect::<Map<_, _>>())
        };
        json!({
            "t": self.x[0],
            "q": section(&info.coordinates, &self.x[1..1 + nq]),
            "u": section(&info.speeds, &self.x[1 + nq..1 + nq + nu]),
            "constants": section(&info.constants, &self.x[1 + nq + nu..1 + nq + nu + nc]),
            "inputs": section(&info.inputs, &self.x[1 + nq + nu + nc..]),
        })
    }
}

fn fill(given: &BTreeMap<String, f64>, names: &[String], slots: &mut [f64], what: &str, required: bool, problems: &mut Vec<String>) {
    for (name, v) in given {
        match names.iter().position(|n| n == name) {
            Some(i) => {
                if v.is_finite() {
                    slots[i] = *v;
                } else {
                    problems.push(format!("{what} `{name}` is not a finite number"));
                }
            }
            None => {
                let hint = gsim_system::suggest(name, names.iter().map(String::as_str)).map_or(String::new(), |s| format!("; did you mean `{s}`?"));
                problems.push(format!("unknown {what} `{name}`{hint}"));
            }
        }
    }
    if required {
        let missing: Vec<&str> = names.iter().filter(|n| !given.contains_key(*n)).map(String::as_str).collect();
        if !missing.is_empty() {
            problems.push(format!("missing {what}{} {}", if missing.len() == 1 { "" } else { "s" }, missing.join(", ")));
        }
    }
}
