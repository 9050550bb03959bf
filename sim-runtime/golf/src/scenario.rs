//! A swing scenario: everything golf-specific about simulating a model, as
//! data (a JSON file next to the model, e.g. `models/golfer6.swing.json`), so
//! that a new model needs no Rust.
//!
//! It names the golfers and clubs (parameter sets, and for the rigid club a
//! model of its own), the impact event (an output crossing zero going up),
//! the lock-release rules of the thesis's MUSCLE subroutine, the outputs the
//! swing metrics read, the penalties of the objective and the shipped
//! controls.

use sim_runtime::controls::{ControlError, SearchSpace};
use sim_runtime::drive::{DriveRules, ReleaseRule};
use sim_runtime::muscle::Eccentric;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A club: a parameter set, and possibly a model of its own (the rigid club).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Club {
    /// Parameter set of the model (e.g. `club.flexible`).
    pub parameters: String,
    /// Model file to use instead of the scenario's (relative to the scenario).
    #[serde(default)]
    pub model: Option<String>,
}

/// Output names the swing metrics read.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricOutputs {
    /// Horizontal clubhead speed along the target line.
    pub speed: String,
    /// Lead (+) / lag (-) deflection.
    pub lead: String,
    /// Toe-up (+) / toe-down (-) deflection.
    pub droop: String,
    /// Rate of lead deflection.
    pub kick: String,
    /// Face elevation (positive: lofted) and deviation (positive: closed) against the target.
    pub elev: String,
    /// See `elev`.
    pub dev: String,
    /// Coordinates of the shaft joints (zeroed for the "straight shaft" pose).
    pub shaft_coordinates: Vec<String>,
    /// Clubhead-to-ball distance across the target line.
    pub miss: String,
    /// Grip force on the club in the grip frame: along the shaft (outward), then across.
    pub grip_force: [String; 3],
    /// Grip torque on the club about the two axes across the shaft.
    pub grip_torque: [String; 2],
    /// Positions (x, y, z outputs) of the points of the stick figure, proximal to distal.
    pub stick_points: Vec<[String; 3]>,
    /// Grip and shaft-tip points (indices into `stick_points`) and the
    /// clubhead velocity outputs, for the swing plane.
    pub plane_grip: usize,
    /// See `plane_grip`.
    pub plane_tip: usize,
    /// See `plane_grip`.
    pub head_velocity: [String; 3],
    /// "Up" in N (against gravity).
    pub up: [f64; 3],
    /// Energy outputs and the power of the non-conservative loads.
    pub energy: [String; 3],
}

/// A penalty of the objective (issue 6 designs the set).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Penalty {
    /// Its name in reports (SWING JSON `penalties`).
    pub name: String,
    /// What is penalised.
    pub kind: PenaltyKind,
    /// Weight (objective units per unit of violation).
    pub weight: f64,
    /// Allowed band: no penalty inside `[low, high]`.
    #[serde(default = "neg_inf")]
    pub low: f64,
    /// See `low`.
    #[serde(default = "pos_inf")]
    pub high: f64,
}

fn neg_inf() -> f64 {
    f64::NEG_INFINITY
}

fn pos_inf() -> f64 {
    f64::INFINITY
}

/// Kinds of penalty.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "on")]
pub enum PenaltyKind {
    /// A kinematic output at impact.
    Impact {
        /// Output name.
        output: String,
    },
    /// An expression of coordinates over the whole swing, `Σ cᵢ qᵢ` (e.g. the
    /// arm's angle relative to the torso): the worst excursion counts.
    Range {
        /// `(coordinate, coefficient)`.
        combination: Vec<(String, f64)>,
    },
    /// A combination of control times and the impact time, `Σ cᵢ tᵢ` (s):
    /// each term is a control (`WRIST.onset`, `WRIST.duration`), an
    /// actuator's stop (`WRIST.stop`, onset plus duration) or `impact`. Says
    /// in what order generators start or whether one is still on at impact;
    /// a combination with `impact` scores nothing in a swing without impact
    /// (`no_impact` scores that).
    Timing {
        /// `(term, coefficient)`.
        combination: Vec<(String, f64)>,
    },
    /// No impact before `t_max`.
    NoImpact,
}

/// The calibration of the golfers (issue 6): one constant per golfer chosen
/// so that the optimised clubhead speed with one club hits a target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// The club the targets are for.
    pub club: String,
    /// The constant that scales the golfer (golfer6: `STRENGTH`).
    pub constant: String,
    /// Golfer → target clubhead speed (m/s).
    pub targets: BTreeMap<String, f64>,
    /// Accepted distance from the target (m/s).
    pub tolerance: f64,
}

/// The whole scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Model file, relative to the scenario file.
    pub model: String,
    /// Golfer name → parameter set.
    pub golfers: BTreeMap<String, String>,
    /// Club name → club.
    pub clubs: BTreeMap<String, Club>,
    /// Default golfer and club.
    pub default_golfer: String,
    /// See `default_golfer`.
    pub default_club: String,
    /// Latest time of impact (s).
    pub t_max: f64,
    /// Output whose upward zero crossing is impact.
    pub impact: String,
    /// Lock name → release rule; locks not listed are never released.
    pub release: BTreeMap<String, ReleaseRule>,
    /// Actuators whose onset releases every lock held by an actuator's input
    /// (MUSCLE's `SW = 1` on the arm-rotation torque); other locks stay.
    #[serde(default)]
    pub release_all_at_onset: Vec<String>,
    /// Reading of the force–velocity relation when lengthening.
    #[serde(default)]
    pub eccentric: Eccentric,
    /// Outputs the metrics read.
    pub metrics: MetricOutputs,
    /// Search bounds of the controls (s): `onset` and `duration` for every
    /// actuator, or a control's own name (`"WRIST.onset"`) to override.
    #[serde(default)]
    pub bounds: BTreeMap<String, [f64; 2]>,
    /// Controls every search holds at a value (s), by name; the others are
    /// searched. The reference scenario fixes what §3.1.1 reports of the
    /// thesis's optima (torso on from t = 0, torso and shoulder on to
    /// impact), leaving the four genes of Appendix D.
    #[serde(default)]
    pub fixed: BTreeMap<String, f64>,
    /// Penalties of the objective.
    #[serde(default)]
    pub penalties: Vec<Penalty>,
    /// How `gsim calibrate` sets the golfers' strength.
    #[serde(default)]
    pub calibration: Option<Calibration>,
    /// Shipped controls: `"golfer/club"` → control name → value (s).
    #[serde(default)]
    pub controls: BTreeMap<String, BTreeMap<String, f64>>,
    /// How the club alone replays a swing's grip loads (§2.3.3), if it can.
    #[serde(default)]
    pub club_replay: Option<ClubReplaySpec>,
}

/// The club alone, driven by the loads a swing applied at the grip (the
/// thesis's §2.3.3): which model, which of the swing's values drive it and
/// start it. Names on the right are the swing model's outputs, inputs (as
/// applied, holding torques included), coordinates or speeds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClubReplaySpec {
    /// The club model, relative to the scenario file; its parameter sets
    /// carry the scenario's club names.
    pub model: String,
    /// Club-model input → the swing value that drives it.
    pub loads: BTreeMap<String, String>,
    /// The club-model input that is the grip force along the shaft (radial).
    pub radial: String,
    /// Club-model coordinate or speed → the swing value it starts from.
    pub initial: BTreeMap<String, String>,
}

/// A scenario problem, with the file it came from.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a valid scenario.
    #[error("{path}: not a valid scenario: {message}")]
    Format {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
    /// A golfer or club the scenario does not define.
    #[error("unknown {what} `{name}` (choose {choices})")]
    Choice {
        /// `golfer` or `club`.
        what: &'static str,
        /// The name asked for.
        name: String,
        /// The names defined.
        choices: String,
    },
    /// A name in the scenario does not exist in the model.
    #[error("scenario for `{model}`: unknown {what} `{name}`")]
    Unknown {
        /// The model.
        model: String,
        /// What kind of name.
        what: &'static str,
        /// The name.
        name: String,
    },
}

impl Scenario {
    /// Reads a scenario file.
    pub fn read(path: &std::path::Path) -> Result<Scenario, ScenarioError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io { path: p.clone(), source })?;
        Scenario::parse(&text, &p)
    }

    /// A scenario from its JSON text; `path` names it in errors.
    pub fn parse(text: &str, path: &str) -> Result<Scenario, ScenarioError> {
        serde_json::from_str(text).map_err(|e| ScenarioError::Format { path: path.to_string(), message: e.to_string() })
    }

    /// The model file a club is simulated with (relative to the scenario).
    pub fn model_file(&self, club: &str) -> Result<&str, ScenarioError> {
        let c = self.club(club)?;
        Ok(c.model.as_deref().unwrap_or(&self.model))
    }

    /// The constant vector of `info` for a golfer and a club: the model's
    /// defaults overridden by the golfer's, then the club's, parameter set.
    pub fn constants(&self, info: &gsim_system::ModelInfo, golfer: &str, club: &str) -> Result<Vec<f64>, ScenarioError> {
        let golfer_set = self.golfers.get(golfer).ok_or_else(|| ScenarioError::Choice {
            what: "golfer",
            name: golfer.to_string(),
            choices: self.golfers.keys().cloned().collect::<Vec<_>>().join(", "),
        })?;
        Self::with_sets(info, [golfer_set, &self.club(club)?.parameters])
    }

    /// The constants of `info` (a model of the club alone, such as the
    /// club replay's) with only the club's parameter set applied.
    pub fn club_constants(&self, info: &gsim_system::ModelInfo, club: &str) -> Result<Vec<f64>, ScenarioError> {
        Self::with_sets(info, [&self.club(club)?.parameters])
    }

    /// The parameter set of `info` that the club names (e.g. `club.regular`).
    pub fn club_parameter_set<'i>(&self, info: &'i gsim_system::ModelInfo, club: &str) -> Result<&'i gsim_system::ParameterSetInfo, ScenarioError> {
        Self::parameter_set(info, &self.club(club)?.parameters)
    }

    fn parameter_set<'i>(info: &'i gsim_system::ModelInfo, name: &str) -> Result<&'i gsim_system::ParameterSetInfo, ScenarioError> {
        info.parameter_sets.iter().find(|p| p.name == name).ok_or_else(|| ScenarioError::Unknown {
            model: info.name.clone(),
            what: "parameter set",
            name: name.to_string(),
        })
    }

    fn with_sets<'n>(info: &gsim_system::ModelInfo, sets: impl IntoIterator<Item = &'n String>) -> Result<Vec<f64>, ScenarioError> {
        let mut constants = info.constant_defaults.clone();
        for set in sets {
            let p = Self::parameter_set(info, set)?;
            for &(c, v) in &p.values {
                constants[c] = v;
            }
        }
        Ok(constants)
    }

    fn club(&self, club: &str) -> Result<&Club, ScenarioError> {
        self.clubs.get(club).ok_or_else(|| ScenarioError::Choice {
            what: "club",
            name: club.to_string(),
            choices: self.clubs.keys().cloned().collect::<Vec<_>>().join(", "),
        })
    }

    /// The shipped controls of a golfer and club, if any.
    pub fn shipped_controls(&self, golfer: &str, club: &str) -> Option<&BTreeMap<String, f64>> {
        self.controls.get(&format!("{golfer}/{club}"))
    }
}

impl Scenario {
    /// The rules of its driven runs: stop at impact, release rules, the
    /// eccentric reading.
    pub fn rules(&self) -> DriveRules {
        DriveRules {
            t_max: self.t_max,
            stop: Some(self.impact.clone()),
            release: self.release.clone(),
            release_all_at_onset: self.release_all_at_onset.clone(),
            eccentric: self.eccentric,
        }
    }

    /// The controls its searches vary: [`Scenario::bounds`] (without an
    /// entry, `[0, t_max]`) and [`Scenario::fixed`].
    pub fn search_space(&self, info: &gsim_system::ModelInfo) -> Result<SearchSpace, ControlError> {
        SearchSpace::new(info, &self.bounds, &self.fixed, self.t_max)
    }
}
