//! The controls of a driven model: every actuator's onset, and its duration
//! if it has one, in one flat vector (s); and the part of that vector a search
//! varies ([`SearchSpace`]).
//!
//! The order is fixed by the model: for each actuator in declaration order,
//! `NAME.onset` then `NAME.duration`. Names, not positions, cross every file
//! boundary (scenarios, OPT JSON, checkpoints' callers), so a model that
//! gains an actuator keeps its other controls' meaning.

use gsim_system::ModelInfo;
use std::collections::BTreeMap;

/// Names of a model's controls, in the order of a control vector: for each
/// actuator its onset, then its duration if it has one.
pub fn control_names(info: &ModelInfo) -> Vec<String> {
    let mut v = Vec::new();
    for a in &info.actuators {
        v.push(format!("{}.onset", a.name));
        if a.has_duration {
            v.push(format!("{}.duration", a.name));
        }
    }
    v
}

/// A bad control name or value.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// A name that is not one of the model's controls.
    #[error("unknown control `{name}`{where_} (the controls are {known})")]
    Unknown {
        /// The name.
        name: String,
        /// Where it was given (`" in bounds"`, or empty).
        where_: String,
        /// The model's controls.
        known: String,
    },
    /// A control without a value.
    #[error("missing control `{0}`")]
    Missing(String),
    /// A value that cannot be a control time.
    #[error("control `{name}` must be {what}, not {}", seconds(*value))]
    Value {
        /// The control.
        name: String,
        /// What it must be.
        what: &'static str,
        /// What it was.
        value: f64,
    },
    /// Every control is fixed.
    #[error("every control is fixed: nothing to search")]
    NothingFree,
    /// A value outside the control's search bounds.
    #[error("control `{name}` = {} s is outside its bounds [{lower}, {upper}] s", seconds(*value))]
    OutOfBounds {
        /// The control.
        name: String,
        /// What it was.
        value: f64,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
    /// A start that gives a fixed control another value than the scenario.
    #[error("control `{name}` is fixed at {fixed} s, but the start gives {} s", seconds(*value))]
    NotFixedValue {
        /// The control.
        name: String,
        /// What it was.
        value: f64,
        /// Its fixed value.
        fixed: f64,
    },
}

/// A time as messages write it: plainly, or in exponent form when plain
/// digits would fill the screen (an onset of 1e300 s).
fn seconds(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs()) { format!("{v:e}") } else { format!("{v}") }
}

/// A control vector from named values; every control must be given, each a
/// finite time ≥ 0 s.
pub fn control_vector(info: &ModelInfo, named: &BTreeMap<String, f64>) -> Result<Vec<f64>, ControlError> {
    let names = control_names(info);
    for k in named.keys() {
        if !names.contains(k) {
            return Err(ControlError::Unknown { name: k.clone(), where_: String::new(), known: names.join(", ") });
        }
    }
    names
        .iter()
        .map(|n| {
            let v = named.get(n).copied().ok_or_else(|| ControlError::Missing(n.clone()))?;
            if v.is_finite() && v >= 0.0 { Ok(v) } else { Err(ControlError::Value { name: n.clone(), what: "a finite time ≥ 0 s", value: v }) }
        })
        .collect()
}

/// The controls a search varies, their bounds, and the values of the ones
/// held fixed: a searched vector has only the free controls, in
/// [`control_names`] order, and [`SearchSpace::expand`] makes it whole.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchSpace {
    /// Every control, free ones holding a placeholder.
    template: Vec<f64>,
    /// Indices of the free controls in the full vector.
    free: Vec<usize>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// Every control's name and the bounds its name or kind gives (a fixed
    /// control's too), for checking given controls.
    names: Vec<String>,
    ranges: Vec<[f64; 2]>,
}

impl SearchSpace {
    /// The search space of `info`'s controls: `bounds` by control name, or
    /// by kind (`"onset"`, `"duration"`) for every control of that kind
    /// (without either, `[0, default_upper]`); `fixed` controls held at
    /// their values.
    pub fn new(
        info: &ModelInfo,
        bounds: &BTreeMap<String, [f64; 2]>,
        fixed: &BTreeMap<String, f64>,
        default_upper: f64,
    ) -> Result<SearchSpace, ControlError> {
        let names = control_names(info);
        let unknown = |k: &str, where_: &str| ControlError::Unknown { name: k.to_string(), where_: where_.to_string(), known: names.join(", ") };
        for k in bounds.keys() {
            if k != "onset" && k != "duration" && !names.contains(k) {
                return Err(unknown(k, " in bounds"));
            }
        }
        for (k, v) in fixed {
            if !names.contains(k) {
                return Err(unknown(k, " in fixed"));
            }
            if !(v.is_finite() && *v >= 0.0) {
                return Err(ControlError::Value { name: k.clone(), what: "a fixed time ≥ 0 s", value: *v });
            }
        }
        let mut space =
            SearchSpace { template: Vec::new(), free: Vec::new(), lower: Vec::new(), upper: Vec::new(), names: names.clone(), ranges: Vec::new() };
        for (i, n) in names.iter().enumerate() {
            let kind = if n.ends_with(".duration") { "duration" } else { "onset" };
            let [l, h] = bounds.get(n).or_else(|| bounds.get(kind)).copied().unwrap_or([0.0, default_upper]);
            space.ranges.push([l, h]);
            if let Some(&v) = fixed.get(n) {
                space.template.push(v);
                continue;
            }
            if !(l.is_finite() && h.is_finite() && l < h) {
                return Err(ControlError::Value { name: n.clone(), what: "bounded by finite [lower, upper] with lower < upper", value: if l.is_finite() { h } else { l } });
            }
            space.template.push(l);
            space.free.push(i);
            space.lower.push(l);
            space.upper.push(h);
        }
        if space.free.is_empty() {
            return Err(ControlError::NothingFree);
        }
        Ok(space)
    }

    /// Number of free controls.
    pub fn dimension(&self) -> usize {
        self.free.len()
    }

    /// Whether the control `name` is searched (not fixed, and one of the
    /// model's).
    pub fn is_free(&self, name: &str) -> bool {
        self.names.iter().position(|n| n == name).is_some_and(|i| self.free.contains(&i))
    }

    /// Lower and upper bounds of the free controls.
    pub fn bounds(&self) -> (&[f64], &[f64]) {
        (&self.lower, &self.upper)
    }

    /// The full control vector of a vector of free controls.
    pub fn expand(&self, free: &[f64]) -> Vec<f64> {
        assert_eq!(free.len(), self.free.len(), "one value per free control");
        let mut full = self.template.clone();
        for (&i, &v) in self.free.iter().zip(free) {
            full[i] = v;
        }
        full
    }

    /// Checks controls to be simulated: each within the bounds its name or
    /// kind has in the search (a fixed control may also hold its fixed
    /// value), so that a typo such as an onset of 1e300 s is an error, not a
    /// generator that silently never fires.
    pub fn check_within(&self, full: &[f64]) -> Result<(), ControlError> {
        for (i, (&v, &[lower, upper])) in full.iter().zip(&self.ranges).enumerate() {
            let fixed_value = !self.free.contains(&i) && v == self.template[i];
            if !fixed_value && !(lower..=upper).contains(&v) {
                return Err(ControlError::OutOfBounds { name: self.names[i].clone(), value: v, lower, upper });
            }
        }
        Ok(())
    }

    /// Checks the start of a search: free controls within their bounds
    /// (never clamped: a start outside them is a mistake to report), fixed
    /// ones at their fixed values.
    pub fn check_start(&self, full: &[f64]) -> Result<(), ControlError> {
        for (i, &v) in full.iter().enumerate() {
            match self.free.iter().position(|&f| f == i) {
                Some(k) if !(self.lower[k]..=self.upper[k]).contains(&v) => {
                    return Err(ControlError::OutOfBounds { name: self.names[i].clone(), value: v, lower: self.lower[k], upper: self.upper[k] });
                }
                None if v != self.template[i] => {
                    return Err(ControlError::NotFixedValue { name: self.names[i].clone(), value: v, fixed: self.template[i] });
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// The free controls of a full control vector (the fixed ones dropped).
    pub fn restrict(&self, full: &[f64]) -> Vec<f64> {
        assert_eq!(full.len(), self.template.len(), "one value per control");
        self.free.iter().map(|&i| full[i]).collect()
    }
}
