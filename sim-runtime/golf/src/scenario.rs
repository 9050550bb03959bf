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
use crate::locate::{Step, contains, locate};
use gsim_system::ModelInfo;
use sim_runtime::controls::control_names;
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

/// Output names the swing metrics read. Only the clubhead speed is
/// required (it is the objective); every other metric is computed when the
/// outputs it reads are named, and is absent from SWING JSON otherwise, so a
/// model without a shaft still swings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricOutputs {
    /// Horizontal clubhead speed along the target line (kinematic).
    pub speed: String,
    /// Lead (+) / lag (-) deflection.
    #[serde(default)]
    pub lead: Option<String>,
    /// Toe-up (+) / toe-down (-) deflection.
    #[serde(default)]
    pub droop: Option<String>,
    /// Rate of lead deflection.
    #[serde(default)]
    pub kick: Option<String>,
    /// Face elevation (positive: lofted) against the target (kinematic).
    #[serde(default)]
    pub elev: Option<String>,
    /// Face deviation (positive: closed) against the target (kinematic).
    #[serde(default)]
    pub dev: Option<String>,
    /// Coordinates of the shaft joints (zeroed for the "straight shaft" pose
    /// of the dynamic loft and close).
    #[serde(default)]
    pub shaft_coordinates: Vec<String>,
    /// Clubhead-to-ball distance across the target line.
    #[serde(default)]
    pub miss: Option<String>,
    /// Grip force on the club in the grip frame: along the shaft (outward), then across.
    #[serde(default)]
    pub grip_force: Option<[String; 3]>,
    /// Grip torque on the club about the two axes across the shaft.
    #[serde(default)]
    pub grip_torque: Option<[String; 2]>,
    /// Positions (x, y, z outputs) of the points of the stick figure, proximal to distal.
    #[serde(default)]
    pub stick_points: Vec<[String; 3]>,
    /// Grip and shaft-tip points (indices into `stick_points`), for the
    /// swing plane (with `head_velocity` and `up`).
    #[serde(default)]
    pub plane_grip: Option<usize>,
    /// See `plane_grip`.
    #[serde(default)]
    pub plane_tip: Option<usize>,
    /// Clubhead velocity outputs in N.
    #[serde(default)]
    pub head_velocity: Option<[String; 3]>,
    /// "Up" in N (against gravity), a unit vector.
    #[serde(default)]
    pub up: Option<[f64; 3]>,
    /// Energy outputs and the power of the non-conservative loads.
    #[serde(default)]
    pub energy: Option<[String; 3]>,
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

/// What reading of the thesis a scenario is: its name in reports (and the
/// folder of its part of a `gsim reproduce` report) and what it assumes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reading {
    /// Short name, a file-name-safe word (`reference`, `free-timing`).
    pub name: String,
    /// What the reading assumes, in a sentence or two.
    pub summary: String,
}

/// The whole scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Model: a `.gmodel` path relative to the scenario file's folder, or a
    /// bundled model's name (`golfer6.gmodel`).
    pub model: String,
    /// What reading of the thesis this scenario is (default: named after
    /// its file, no summary). Not inherited through `extends`.
    #[serde(default)]
    pub reading: Option<Reading>,
    /// Where every swing starts: a STATE JSON file (its `q` and `u`; relative
    /// to the scenario), e.g. the output of `gsim assemble` for a model whose
    /// closed loops its initial values do not close. Default: the model's
    /// initial values.
    #[serde(default)]
    pub initial_state: Option<String>,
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
    /// Values of the controls a golfer's shipped controls leave out (or of
    /// every control, for a golfer and club with none shipped): by control
    /// name, or by kind (`"onset"`, `"duration"`) for every control of that
    /// kind. A model with a new actuator needs only these (or its own
    /// shipped values) to swing.
    #[serde(default)]
    pub default_controls: BTreeMap<String, f64>,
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
        source: sim_runtime::files::ReadError,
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
    /// Names or values that do not fit the models, each located in the
    /// scenario file (`FILE:LINE:COL: error: MESSAGE`, one a line).
    #[error("{0}")]
    Invalid(String),
}

/// One problem of a scenario, at a place in its JSON.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// Where: keys and indices from the top.
    pub path: Vec<Step>,
    /// What is wrong.
    pub message: String,
}

/// The models a scenario names, for [`Scenario::problems`].
pub struct ScenarioModels<'m> {
    /// Each club's model (the scenario's, or its own).
    pub clubs: BTreeMap<String, &'m ModelInfo>,
    /// The club replay's model, if the scenario has a replay.
    pub replay: Option<&'m ModelInfo>,
}

impl Scenario {
    /// Reads a scenario file.
    pub fn read(path: &std::path::Path) -> Result<Scenario, ScenarioError> {
        let p = path.display().to_string();
        let text = read_scenario_text(path)?;
        Scenario::parse(&text, &p)
    }

    /// A scenario from its JSON text; `path` names it in errors.
    pub fn parse(text: &str, path: &str) -> Result<Scenario, ScenarioError> {
        sim_runtime::files::json_from_str(text).map_err(|message| ScenarioError::Format { path: path.to_string(), message })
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

impl Scenario {
    /// The controls of `golfer` with `club`: the shipped ones, completed by
    /// [`Scenario::default_controls`]; `None` when neither gives a value
    /// to some control (the first one missing).
    pub fn controls_for(&self, info: &ModelInfo, golfer: &str, club: &str) -> Result<BTreeMap<String, f64>, String> {
        let shipped = self.shipped_controls(golfer, club);
        let mut out = BTreeMap::new();
        for name in control_names(info) {
            let kind = if name.ends_with(".duration") { "duration" } else { "onset" };
            let v = shipped
                .and_then(|s| s.get(&name))
                .or_else(|| self.default_controls.get(&name))
                .or_else(|| self.default_controls.get(kind))
                .copied()
                .ok_or_else(|| name.clone())?;
            out.insert(name, v);
        }
        Ok(out)
    }

    /// Every name and value of the scenario that does not fit its models,
    /// each with its place in the file.
    pub fn problems(&self, models: &ScenarioModels<'_>) -> Vec<Problem> {
        let mut out = Vec::new();
        let mut problem = |path: Vec<Step>, message: String| out.push(Problem { path, message });
        let list = |names: &[String]| names.join(", ");
        let nearest = |name: &str, names: &[String]| {
            gsim_system::suggest(name, names.iter().map(String::as_str)).map_or(String::new(), |s| format!("; did you mean `{s}`?"))
        };
        let k = |s: &str| Step::Key(s.to_string());
        if !(self.t_max.is_finite() && self.t_max > 0.0) {
            problem(vec![k("t_max")], format!("`t_max` must be a time > 0 s, not {}", self.t_max));
        }
        if let Some(r) = &self.reading {
            if r.name.is_empty() || !r.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
                problem(vec![k("reading"), k("name")], format!("a reading's name names a folder: letters, digits, `-` and `_` only, not `{}`", r.name));
            }
        }
        let golfers: Vec<String> = self.golfers.keys().cloned().collect();
        let clubs: Vec<String> = self.clubs.keys().cloned().collect();
        for (what, name, names) in [("golfer", &self.default_golfer, golfers), ("club", &self.default_club, clubs)] {
            if !names.contains(name) {
                problem(vec![k(&format!("default_{what}"))], format!("unknown {what} `{name}` (the scenario's {what}s: {}){}", list(&names), nearest(name, &names)));
            }
        }
        // Names every club's model must have.
        let mut checked: Vec<&str> = Vec::new();
        for (club, info) in &models.clubs {
            let first = !checked.contains(&info.name.as_str());
            checked.push(&info.name);
            let m = format!("model `{}`", info.name);
            if let Some(c) = self.clubs.get(club) {
                let sets: Vec<String> = info.parameter_sets.iter().map(|p| p.name.clone()).collect();
                if !sets.contains(&c.parameters) {
                    problem(vec![k("clubs"), k(club), k("parameters")], format!("{m} has no parameter set `{}` (it has {}){}", c.parameters, list(&sets), nearest(&c.parameters, &sets)));
                }
                for (g, set) in &self.golfers {
                    if !sets.contains(set) && first {
                        problem(vec![k("golfers"), k(g)], format!("{m} has no parameter set `{set}` (it has {}){}", list(&sets), nearest(set, &sets)));
                    }
                }
            }
            if !first {
                continue;
            }
            let kinematic: Vec<String> = info.kinematic_outputs.iter().map(|&i| info.outputs[i].clone()).collect();
            let need_output = |path: Vec<Step>, name: &str, kin: bool, problem: &mut dyn FnMut(Vec<Step>, String)| {
                let names = if kin { &kinematic } else { &info.outputs };
                if !names.iter().any(|o| o == name) {
                    let message = if kin && info.output(name).is_some() {
                        format!("{m}'s output `{name}` is not kinematic (it needs accelerations, reactions or holding torques), and this must be")
                    } else {
                        format!("{m} has no output `{name}`{}", nearest(name, names))
                    };
                    problem(path, message);
                }
            };
            need_output(vec![k("impact")], &self.impact, true, &mut problem);
            let locks: Vec<String> = info.locks.iter().map(|l| l.name.clone()).collect();
            for name in self.release.keys() {
                if !locks.contains(name) {
                    problem(vec![k("release"), k(name)], format!("{m} has no lock `{name}` (its locks: {}){}", list(&locks), nearest(name, &locks)));
                }
            }
            let actuators: Vec<String> = info.actuators.iter().map(|a| a.name.clone()).collect();
            for (i, name) in self.release_all_at_onset.iter().enumerate() {
                if !actuators.contains(name) {
                    problem(vec![k("release_all_at_onset"), Step::Index(i)], format!("{m} has no actuator `{name}` (its actuators: {}){}", list(&actuators), nearest(name, &actuators)));
                }
            }
            let mt = &self.metrics;
            let mk = |f: &str| vec![k("metrics"), k(f)];
            need_output(mk("speed"), &mt.speed, true, &mut problem);
            for (f, o, kin) in [("lead", &mt.lead, false), ("droop", &mt.droop, false), ("kick", &mt.kick, false), ("elev", &mt.elev, true), ("dev", &mt.dev, true), ("miss", &mt.miss, false)] {
                if let Some(o) = o {
                    need_output(mk(f), o, kin, &mut problem);
                }
            }
            for (f, names) in [("grip_force", mt.grip_force.as_ref().map(|a| a.to_vec())), ("grip_torque", mt.grip_torque.as_ref().map(|a| a.to_vec())), ("head_velocity", mt.head_velocity.as_ref().map(|a| a.to_vec())), ("energy", mt.energy.as_ref().map(|a| a.to_vec()))] {
                for (i, o) in names.iter().flatten().enumerate() {
                    let mut p = mk(f);
                    p.push(Step::Index(i));
                    need_output(p, o, false, &mut problem);
                }
            }
            for (i, p) in mt.stick_points.iter().enumerate() {
                for (j, o) in p.iter().enumerate() {
                    need_output(vec![k("metrics"), k("stick_points"), Step::Index(i), Step::Index(j)], o, false, &mut problem);
                }
            }
            for (i, c) in mt.shaft_coordinates.iter().enumerate() {
                if !info.coordinates.contains(c) {
                    problem(vec![k("metrics"), k("shaft_coordinates"), Step::Index(i)], format!("{m} has no coordinate `{c}`{}", nearest(c, &info.coordinates)));
                }
            }
            let controls = control_names(info);
            let control_path = |path: Vec<Step>, name: &str, kinds: bool, problem: &mut dyn FnMut(Vec<Step>, String)| {
                if !(controls.iter().any(|c| c == name) || kinds && (name == "onset" || name == "duration")) {
                    let stop = name.strip_suffix(".stop").is_some_and(|a| actuators.iter().any(|x| x == a));
                    if !stop {
                        problem(path, format!("{m} has no control `{name}` (its controls: {}{}){}", list(&controls), if kinds { "; or `onset`, `duration` for all of a kind" } else { "" }, nearest(name, &controls)));
                    }
                }
            };
            for (name, [lo, hi]) in &self.bounds {
                control_path(vec![k("bounds"), k(name)], name, true, &mut problem);
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    problem(vec![k("bounds"), k(name)], format!("the bounds of `{name}` must be finite with lower < upper, not [{lo}, {hi}]"));
                }
            }
            for (name, v) in &self.fixed {
                control_path(vec![k("fixed"), k(name)], name, false, &mut problem);
                if !(v.is_finite() && *v >= 0.0) {
                    problem(vec![k("fixed"), k(name)], format!("`{name}` must be fixed at a time ≥ 0 s, not {v}"));
                }
            }
            for (name, v) in &self.default_controls {
                control_path(vec![k("default_controls"), k(name)], name, true, &mut problem);
                if !(v.is_finite() && *v >= 0.0) {
                    problem(vec![k("default_controls"), k(name)], format!("`{name}` must default to a time ≥ 0 s, not {v}"));
                }
            }
            for (pair, named) in &self.controls {
                let known = pair.split_once('/').is_some_and(|(g, c)| self.golfers.contains_key(g) && self.clubs.contains_key(c));
                if !known {
                    problem(vec![k("controls"), k(pair)], format!("`{pair}` is not `golfer/club` of the scenario's golfers and clubs"));
                }
                for (name, v) in named {
                    control_path(vec![k("controls"), k(pair), k(name)], name, false, &mut problem);
                    if !(v.is_finite() && *v >= 0.0) {
                        problem(vec![k("controls"), k(pair), k(name)], format!("`{name}` must be a time ≥ 0 s, not {v}"));
                    }
                }
            }
            for (i, p) in self.penalties.iter().enumerate() {
                let at = |f: &str| vec![k("penalties"), Step::Index(i), k(f)];
                if !(p.weight.is_finite() && p.weight >= 0.0) {
                    problem(at("weight"), format!("penalty `{}`: the weight must be ≥ 0, not {}", p.name, p.weight));
                }
                if !(p.low <= p.high) {
                    problem(at("low"), format!("penalty `{}`: `low` ({}) must not exceed `high` ({})", p.name, p.low, p.high));
                }
                let mut kind = at("kind");
                match &p.kind {
                    PenaltyKind::Impact { output } => {
                        kind.push(k("output"));
                        need_output(kind, output, true, &mut problem);
                    }
                    PenaltyKind::Range { combination } => {
                        for (j, (c, _)) in combination.iter().enumerate() {
                            if !info.coordinates.contains(c) {
                                let mut p = kind.clone();
                                p.extend([k("combination"), Step::Index(j)]);
                                problem(p, format!("{m} has no coordinate `{c}`{}", nearest(c, &info.coordinates)));
                            }
                        }
                    }
                    PenaltyKind::Timing { combination } => {
                        for (j, (term, _)) in combination.iter().enumerate() {
                            if term != "impact" {
                                let mut p = kind.clone();
                                p.extend([k("combination"), Step::Index(j)]);
                                control_path(p, term, false, &mut problem);
                            }
                        }
                    }
                    PenaltyKind::NoImpact => {}
                }
            }
            if let Some(cal) = &self.calibration {
                if !self.clubs.contains_key(&cal.club) {
                    problem(vec![k("calibration"), k("club")], format!("unknown club `{}`", cal.club));
                }
                if info.constant(&cal.constant).is_none() {
                    problem(vec![k("calibration"), k("constant")], format!("{m} has no constant `{}`{}", cal.constant, nearest(&cal.constant, &info.constants)));
                }
                for g in cal.targets.keys() {
                    if !self.golfers.contains_key(g) {
                        problem(vec![k("calibration"), k("targets"), k(g)], format!("unknown golfer `{g}`"));
                    }
                }
                if !(cal.tolerance.is_finite() && cal.tolerance > 0.0) {
                    problem(vec![k("calibration"), k("tolerance")], format!("the tolerance must be > 0 m/s, not {}", cal.tolerance));
                }
            }
            if let (Some(spec), Some(club)) = (&self.club_replay, models.replay) {
                let cm = format!("club model `{}`", club.name);
                let state: Vec<String> = club.coordinates.iter().chain(&club.speeds).cloned().collect();
                let swing_has = |n: &str| info.output(n).is_some() || info.input(n).is_some() || info.coordinates.iter().chain(&info.speeds).any(|x| x == n);
                for (input, from) in &spec.loads {
                    if club.input(input).is_none() {
                        problem(vec![k("club_replay"), k("loads"), k(input)], format!("{cm} has no input `{input}`{}", nearest(input, &club.inputs)));
                    }
                    if !swing_has(from) {
                        problem(vec![k("club_replay"), k("loads"), k(input)], format!("{m} has no output, input, coordinate or speed `{from}`"));
                    }
                }
                if !spec.loads.contains_key(&spec.radial) {
                    problem(vec![k("club_replay"), k("radial")], format!("the radial load `{}` is not one of the replay's loads", spec.radial));
                }
                for (name, from) in &spec.initial {
                    if !state.contains(name) {
                        problem(vec![k("club_replay"), k("initial"), k(name)], format!("{cm} has no coordinate or speed `{name}`{}", nearest(name, &state)));
                    }
                    if !swing_has(from) {
                        problem(vec![k("club_replay"), k("initial"), k(name)], format!("{m} has no output, input, coordinate or speed `{from}`"));
                    }
                }
            }
        }
        if let Some(up) = self.metrics.up {
            let n = (up[0] * up[0] + up[1] * up[1] + up[2] * up[2]).sqrt();
            if !(n.is_finite() && (n - 1.0).abs() < 1e-6) {
                problem(vec![k("metrics"), k("up")], format!("`up` must be a unit vector, not one of length {n}"));
            }
        }
        for (field, index) in [("plane_grip", self.metrics.plane_grip), ("plane_tip", self.metrics.plane_tip)] {
            if let Some(i) = index.filter(|&i| i >= self.metrics.stick_points.len()) {
                problem(vec![k("metrics"), k(field)], format!("point {i} is not among the {} stick points (0-based)", self.metrics.stick_points.len()));
            }
        }
        // One problem per place: a name every club's model lacks is reported once.
        let mut seen: Vec<Vec<Step>> = Vec::new();
        out.retain(|p| {
            let new = !seen.contains(&p.path);
            seen.push(p.path.clone());
            new
        });
        out
    }

    /// The problems as `FILE:LINE:COL: error: MESSAGE` lines, located in the
    /// scenario's text.
    pub fn render_problems(problems: &[Problem], sources: &[ScenarioSource]) -> String {
        let mut s = String::new();
        for p in problems {
            // The file that writes the value: the scenario, or one it extends.
            let source = sources.iter().find(|src| contains(&src.text, &p.path)).unwrap_or(&sources[0]);
            let (line, col) = locate(&source.text, &p.path);
            s.push_str(&format!("{}:{line}:{col}: error: {}\n", source.label, p.message));
        }
        let n = problems.len();
        s.push_str(&format!("error: {} has {n} problem{}", sources[0].label, if n == 1 { "" } else { "s" }));
        s
    }

    /// A scenario from its JSON text, resolving `"extends"`: the scenario
    /// named there (a file relative to `dir`, or a bundled scenario such as
    /// `golfer6.swing.json`) with this one applied on top as a JSON merge
    /// patch (RFC 7386: objects merge key by key, `null` removes a key, any
    /// other value replaces). Returns the scenario and every text it came
    /// from, the scenario's own first.
    pub fn parse_extending(text: &str, label: &str, dir: &std::path::Path) -> Result<(Scenario, Vec<ScenarioSource>), ScenarioError> {
        let format = |path: &str, message: String| ScenarioError::Format { path: path.to_string(), message };
        let mut sources = vec![ScenarioSource { label: label.to_string(), text: text.to_string() }];
        let mut patches: Vec<serde_json::Value> = Vec::new();
        let parse = |text: &str, label: &str| -> Result<serde_json::Value, ScenarioError> {
            sim_runtime::files::json_from_str(text).map_err(|m| format(label, m))
        };
        let mut current = parse(text, label)?;
        // A scenario is a reading of its own: it does not inherit its base's name.
        let own_reading = current.get("reading").is_some();
        loop {
            let base = match current.as_object_mut().and_then(|o| o.remove("extends")) {
                None => break,
                Some(serde_json::Value::String(b)) => b,
                Some(other) => return Err(format(&sources.last().expect("one").label, format!("`extends` names a scenario file, not {other}"))),
            };
            if sources.len() > 8 {
                return Err(format(label, "`extends` chains more than 8 scenarios (a cycle?)".into()));
            }
            let path = dir.join(&base);
            let (base_label, base_text) = if path.is_file() {
                let t = read_scenario_text(&path)?;
                (path.display().to_string(), t)
            } else if let Some(bundled) = models::find_scenario(&base) {
                (format!("models/{}", bundled.file), bundled.text.to_string())
            } else {
                return Err(format(
                    &sources.last().expect("one").label,
                    format!("`extends`: `{base}` is neither a file ({}) nor a bundled scenario ({})", path.display(), bundled_scenario_names()),
                ));
            };
            patches.push(current);
            current = parse(&base_text, &base_label)?;
            sources.push(ScenarioSource { label: base_label, text: base_text });
        }
        for patch in patches.into_iter().rev() {
            merge_patch(&mut current, patch);
        }
        if !own_reading {
            if let Some(o) = current.as_object_mut() {
                o.remove("reading");
            }
        }
        let scenario = serde_json::from_value(current).map_err(|e| format(label, e.to_string()))?;
        Ok((scenario, sources))
    }
}

/// The bundled scenarios' file names, for messages.
pub fn bundled_scenario_names() -> String {
    models::SCENARIOS.iter().map(|s| s.file).collect::<Vec<_>>().join(", ")
}

/// The text of a scenario file (a bounded regular file).
pub fn read_scenario_text(path: &std::path::Path) -> Result<String, ScenarioError> {
    sim_runtime::files::read_text(path, sim_runtime::files::MAX_INPUT_BYTES)
        .map_err(|source| ScenarioError::Io { path: path.display().to_string(), source })
}

/// One text a scenario came from, for locating its problems.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioSource {
    /// How messages name it (its path).
    pub label: String,
    /// Its JSON.
    pub text: String,
}

/// RFC 7386 JSON Merge Patch: `patch` applied to `target`.
fn merge_patch(target: &mut serde_json::Value, patch: serde_json::Value) {
    match patch {
        serde_json::Value::Object(p) => {
            if !target.is_object() {
                *target = serde_json::Value::Object(serde_json::Map::new());
            }
            let t = target.as_object_mut().expect("an object now");
            for (k, v) in p {
                if v.is_null() {
                    t.remove(&k);
                } else {
                    merge_patch(t.entry(k).or_insert(serde_json::Value::Null), v);
                }
            }
        }
        other => *target = other,
    }
}
