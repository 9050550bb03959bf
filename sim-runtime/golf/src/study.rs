//! A study: a swing scenario opened with its models, and one golfer with one
//! club of it ([`Setup`]) simulated, scored and measured.
//!
//! This is the entry point of everything golf: `gsim swing`, `optimize`,
//! `calibrate` and `reproduce` are thin shells over it, and so will be the
//! Python bindings. A scenario names its model by path, relative to the
//! scenario file's folder, or by a bundled model's name; the model is opened
//! by `gsim-load`, which uses compiled code only for the very text it was
//! compiled from.

use crate::metrics::{SwingMetrics, measure};
use crate::objective::{Evaluation, Objective};
use crate::scenario::{Scenario, ScenarioError, ScenarioModels, ScenarioSource};
use gsim_load::{LoadError, LoadOptions, LoadedModel};
use gsim_system::{ModelInfo, System};
use serde_json::{Map, Value, json};
use sim_runtime::controls::{ControlError, control_names, control_vector};
use sim_runtime::drive::{Drive, DriveError, DriveOptions, Method};
use sim_runtime::record::{Row, rows};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Why a study could not be set up or run.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The scenario is unreadable, or names something its model lacks.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A model could not be opened (its text errors render located).
    #[error(transparent)]
    Load(#[from] LoadError),
    /// A scenario's model is neither a file nor a bundled model.
    #[error("the scenario's model `{name}` is neither a file ({tried}) nor a bundled model ({bundled})")]
    ModelNotFound {
        /// The name the scenario gives.
        name: String,
        /// The path tried.
        tried: String,
        /// The bundled models.
        bundled: String,
    },
    /// Neither shipped nor default controls give a value to a control.
    #[error("golfer `{golfer}` with club `{club}`: the scenario ships no value for control `{missing}` and has no default for it (`default_controls`); give a controls file (controls: {controls})")]
    NoShippedControls {
        /// Golfer.
        golfer: String,
        /// Club.
        club: String,
        /// The first control without a value.
        missing: String,
        /// The model's controls.
        controls: String,
    },
    /// The scenario's initial state does not fit the model.
    #[error("{scenario}: initial_state: {message}")]
    InitialState {
        /// The scenario file.
        scenario: String,
        /// What is wrong.
        message: String,
    },
    /// Controls that do not fit the model.
    #[error("{origin}: {source}")]
    Controls {
        /// Where they came from (a file, "shipped controls").
        origin: String,
        /// What is wrong.
        source: ControlError,
    },
    /// The rules of a run do not fit the model.
    #[error(transparent)]
    Drive(#[from] DriveError),
    /// A swing failed to simulate.
    #[error("the swing of golfer `{golfer}` with club `{club}` failed: {source}")]
    Swing {
        /// Golfer.
        golfer: String,
        /// Club.
        club: String,
        /// Why.
        source: DriveError,
    },
    /// A swing's metrics could not be computed.
    #[error("golfer `{golfer}` with club `{club}`: {message}")]
    Measure {
        /// Golfer.
        golfer: String,
        /// Club.
        club: String,
        /// Why.
        message: String,
    },
    /// A file could not be read or written.
    #[error("cannot {action} {path}: {message}")]
    Io {
        /// `read` or `write`.
        action: &'static str,
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
    /// A search could not run.
    #[error("{0}")]
    Search(String),
    /// A chapter-3 experiment could not run.
    #[error("{0}")]
    Experiment(String),
}

impl StudyError {
    /// An I/O failure on `path`.
    pub fn io(action: &'static str, path: &Path, e: impl std::fmt::Display) -> StudyError {
        StudyError::Io { action, path: path.display().to_string(), message: e.to_string() }
    }
}

/// A scenario and the models it names, opened once each.
pub struct Study {
    scenario: Arc<Scenario>,
    /// The scenario's JSON text and those it extends (to locate its problems).
    sources: Vec<ScenarioSource>,
    /// The scenario file; `None` for a bundled scenario.
    file: Option<PathBuf>,
    /// How reports name the scenario (its path, `models/...` when bundled).
    label: String,
    /// Where the scenario's relative paths start.
    dir: PathBuf,
    load: LoadOptions,
    models: Mutex<BTreeMap<String, Arc<LoadedModel>>>,
}

impl Study {
    /// The reference scenario bundled with gsim (`models/golfer6.swing.json`).
    pub fn reference(load: &LoadOptions) -> Result<Study, StudyError> {
        Study::bundled(&models::SCENARIOS[0], load)
    }

    /// A scenario bundled with gsim (`models::SCENARIOS`); its model paths
    /// start where gsim's models were built from, as the reference's do.
    pub fn bundled(bundled: &models::BundledScenario, load: &LoadOptions) -> Result<Study, StudyError> {
        let label = format!("models/{}", bundled.file);
        let dir = PathBuf::from(models::MODELS_DIR);
        let (scenario, sources) = Scenario::parse_extending(bundled.text, &label, &dir)?;
        Study::new(scenario, sources, None, label, dir, load)
    }

    /// The scenario in `file`, checked against the models it names: every
    /// problem is a located error. A path that is no file but a bundled
    /// scenario's name (`golfer6.free-timing.swing.json`) opens that one.
    pub fn open(file: &Path, load: &LoadOptions) -> Result<Study, StudyError> {
        if !file.exists() {
            if let Some(bundled) = models::find_scenario(&file.to_string_lossy()) {
                return Study::bundled(bundled, load);
            }
        }
        let text = crate::scenario::read_scenario_text(file)?;
        let dir = file.parent().map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        let label = file.display().to_string();
        let (scenario, sources) = Scenario::parse_extending(&text, &label, &dir)?;
        Study::new(scenario, sources, Some(file.to_path_buf()), label, dir, load)
    }

    /// The scenario in `file`, or the reference one.
    pub fn open_or_reference(file: Option<&Path>, load: &LoadOptions) -> Result<Study, StudyError> {
        match file {
            Some(f) => Study::open(f, load),
            None => Study::reference(load),
        }
    }

    fn new(scenario: Scenario, sources: Vec<ScenarioSource>, file: Option<PathBuf>, label: String, dir: PathBuf, load: &LoadOptions) -> Result<Study, StudyError> {
        let study = Study { scenario: Arc::new(scenario), sources, file, label, dir, load: load.clone(), models: Mutex::new(BTreeMap::new()) };
        study.validate()?;
        Ok(study)
    }

    /// Every name and value of the scenario against the models it names.
    fn validate(&self) -> Result<(), StudyError> {
        let scenario = &self.scenario;
        let mut loaded = BTreeMap::new();
        for club in scenario.clubs.keys() {
            loaded.insert(club.clone(), self.model(scenario.model_file(club)?)?);
        }
        let replay = match &scenario.club_replay {
            Some(spec) => Some(self.model(&spec.model)?),
            None => None,
        };
        let models = ScenarioModels {
            clubs: loaded.iter().map(|(c, m)| (c.clone(), m.system.info())).collect(),
            replay: replay.as_ref().map(|m| m.system.info()),
        };
        let problems = scenario.problems(&models);
        if problems.is_empty() {
            Ok(())
        } else {
            Err(ScenarioError::Invalid(Scenario::render_problems(&problems, &self.sources)).into())
        }
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The scenario file as reports name it.
    pub fn label(&self) -> String {
        self.label.clone()
    }

    /// The name of the scenario's reading of the thesis: its own, else its
    /// file's name up to the first `.` (`golfer6` for `golfer6.swing.json`).
    pub fn reading_name(&self) -> String {
        match &self.scenario.reading {
            Some(r) => r.name.clone(),
            None => {
                let file = self.label.rsplit('/').next().unwrap_or(&self.label);
                file.split('.').next().filter(|s| !s.is_empty()).unwrap_or("scenario").to_string()
            }
        }
    }

    /// The scenario file, `None` for a bundled scenario.
    pub fn file(&self) -> Option<&Path> {
        self.file.as_deref()
    }

    /// A model the scenario names (`model`, a club's, the club replay's):
    /// the file relative to the scenario's folder if there is one, else the
    /// bundled model of that name. Opened once per study.
    pub fn model(&self, name: &str) -> Result<Arc<LoadedModel>, StudyError> {
        if let Some(m) = self.models.lock().expect("not poisoned").get(name) {
            return Ok(m.clone());
        }
        let path = self.dir.join(name);
        let loaded = if path.is_file() {
            gsim_load::open(&path, &self.load)?
        } else {
            gsim_load::open_bundled(name).map_err(|_| StudyError::ModelNotFound {
                name: name.to_string(),
                tried: path.display().to_string(),
                bundled: models::bundled().iter().map(|b| b.file).collect::<Vec<_>>().join(", "),
            })?
        };
        let loaded = Arc::new(loaded);
        self.models.lock().expect("not poisoned").insert(name.to_string(), loaded.clone());
        Ok(loaded)
    }

    /// One golfer with one club (the scenario's defaults when not given).
    pub fn setup(&self, golfer: Option<&str>, club: Option<&str>) -> Result<Setup, StudyError> {
        let scenario = &self.scenario;
        let golfer = golfer.unwrap_or(&scenario.default_golfer).to_string();
        let club = club.unwrap_or(&scenario.default_club).to_string();
        let model = self.model(scenario.model_file(&club)?)?;
        let constants = scenario.constants(model.system.info(), &golfer, &club)?;
        let initial = match &scenario.initial_state {
            None => None,
            Some(f) => {
                let path = self.dir.join(f);
                let state = sim_runtime::state::State::read(&path, model.system.info())
                    .map_err(|e| StudyError::InitialState { scenario: self.label(), message: e.to_string() })?;
                Some(state.y(model.system.info()).to_vec())
            }
        };
        Ok(Setup { scenario: self.scenario.clone(), model, constants, golfer, club, initial })
    }
}

/// One golfer with one club: the model, its constants, the scenario.
#[derive(Clone)]
pub struct Setup {
    /// The scenario.
    pub scenario: Arc<Scenario>,
    /// The model the club swings with.
    pub model: Arc<LoadedModel>,
    /// The model's constants for this golfer and club.
    pub constants: Vec<f64>,
    /// Golfer name.
    pub golfer: String,
    /// Club name.
    pub club: String,
    /// `[q, u]` every swing starts from, if the scenario gives one.
    pub initial: Option<Vec<f64>>,
}

/// One recorded, scored and measured swing.
pub struct Simulated {
    /// The score.
    pub eval: Evaluation,
    /// Every recorded step, evaluated.
    pub rows: Vec<Row>,
    /// Table 3.1.2.1's quantities and the others of chapter 3.
    pub metrics: SwingMetrics,
}

impl Setup {
    /// The equations.
    pub fn system(&self) -> &dyn System {
        &*self.model.system
    }

    /// Names and sizes of the model.
    pub fn info(&self) -> &ModelInfo {
        self.model.system.info()
    }

    /// The model prepared for this golfer's swings.
    pub fn drive(&self) -> Result<Drive<'_>, StudyError> {
        let drive = Drive::new(self.system(), &self.scenario.rules(), self.constants.clone())?;
        Ok(match &self.initial {
            Some(y) => drive.with_initial_state(y.clone())?,
            None => drive,
        })
    }

    /// The objective of this golfer's swings.
    pub fn objective(&self) -> Result<Objective<'_>, StudyError> {
        Ok(Objective::new(self.drive()?, &self.scenario)?)
    }

    /// The controls shipped for this golfer and club, completed by the
    /// scenario's default controls.
    pub fn shipped_controls(&self) -> Result<Vec<f64>, StudyError> {
        let named = self.scenario.controls_for(self.info(), &self.golfer, &self.club).map_err(|missing| StudyError::NoShippedControls {
            golfer: self.golfer.clone(),
            club: self.club.clone(),
            missing,
            controls: control_names(self.info()).join(", "),
        })?;
        self.named_controls(&named, "shipped controls")
    }

    /// Controls from a file: an object of control name to seconds, or OPT
    /// JSON (its `controls`).
    pub fn controls_from_file(&self, file: &Path) -> Result<Vec<f64>, StudyError> {
        let text = sim_runtime::files::read_text(file, sim_runtime::files::MAX_INPUT_BYTES).map_err(|e| StudyError::io("read", file, e))?;
        let v: Value = sim_runtime::files::json_from_str(&text).map_err(|e| StudyError::io("read", file, e))?;
        let obj = v.get("controls").unwrap_or(&v);
        let named: BTreeMap<String, f64> = serde_json::from_value(obj.clone())
            .map_err(|e| StudyError::io("read", file, format!("controls must be an object of name to seconds: {e}")))?;
        let origin = file.display().to_string();
        let controls = self.named_controls(&named, &origin)?;
        let space = self.scenario.search_space(self.info()).map_err(|source| StudyError::Controls { origin: "the scenario".into(), source })?;
        space.check_within(&controls).map_err(|source| StudyError::Controls { origin, source })?;
        Ok(controls)
    }

    fn named_controls(&self, named: &BTreeMap<String, f64>, origin: &str) -> Result<Vec<f64>, StudyError> {
        control_vector(self.info(), named).map_err(|source| StudyError::Controls { origin: origin.to_string(), source })
    }

    /// Controls as a JSON object of name to seconds.
    pub fn controls_json(&self, controls: &[f64]) -> Value {
        let m: Map<String, Value> = control_names(self.info()).into_iter().zip(controls).map(|(n, v)| (n, json!(v))).collect();
        Value::Object(m)
    }

    /// Simulates one swing with `controls`, recording it, and measures it.
    pub fn simulate(&self, controls: &[f64], method: Method) -> Result<Simulated, StudyError> {
        let objective = self.objective()?;
        let eval = objective
            .evaluate(controls, &DriveOptions { method, record: true })
            .map_err(|source| StudyError::Swing { golfer: self.golfer.clone(), club: self.club.clone(), source })?;
        let windows = objective.windows(controls)?;
        let rows = rows(objective.drive(), &windows, &eval.result);
        let metrics = measure(objective.drive(), &self.scenario, &eval.result, &rows).map_err(|e| StudyError::Measure {
            golfer: self.golfer.clone(),
            club: self.club.clone(),
            message: format!("{e} (t_max = {} s; penalty {:.3}, objective {:.3})", self.scenario.t_max, eval.penalty, eval.objective),
        })?;
        Ok(Simulated { eval, rows, metrics })
    }

    /// SWING JSON: the metrics, the objective, what each penalty costs, the
    /// golfer and the club.
    pub fn swing_json(&self, sim: &Simulated) -> Value {
        let mut v = serde_json::to_value(&sim.metrics).expect("metrics serialize");
        let o = v.as_object_mut().expect("an object");
        let e = &sim.eval;
        o.insert("penalty".into(), json!(e.penalty));
        o.insert("objective".into(), json!(e.objective));
        let parts: Map<String, Value> = self.scenario.penalties.iter().zip(&e.parts).map(|(p, v)| (p.name.clone(), json!(v))).collect();
        o.insert("penalties".into(), Value::Object(parts));
        o.insert("golfer".into(), json!(self.golfer));
        o.insert("club".into(), json!(self.club));
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::Value;
    use sim_runtime::drive::Method;

    /// splitmix64: a fixed-seed stream for the mutations.
    struct Draws(u64);

    impl Draws {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        }
        fn below(&mut self, n: usize) -> usize {
            (self.next() % n as u64) as usize
        }
    }

    /// Every leaf of `v` (and every array and object), as a JSON pointer.
    fn places(v: &Value, at: String, out: &mut Vec<String>) {
        match v {
            Value::Object(m) => {
                for (k, x) in m {
                    places(x, format!("{at}/{}", k.replace('~', "~0").replace('/', "~1")), out);
                }
            }
            Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    places(x, format!("{at}/{i}"), out);
                }
            }
            _ => {}
        }
        if !at.is_empty() {
            out.push(at);
        }
    }

    /// A plausible wrong value for what `old` is.
    fn hostile(old: &Value, d: &mut Draws) -> Option<Value> {
        let numbers = [-1.0, 0.0, 1e300, -1e300, 1e-300, 99.0, 7.0, 0.5];
        let strings = ["", "NO_SUCH_NAME", "../../etc/passwd", "/dev/zero", "WRIST.stop", "EQNS1", "TORSO.onset"];
        Some(match (old, d.below(4)) {
            (_, 0) => return None, // removed
            (Value::Number(_), _) => numbers[d.below(numbers.len())].into(),
            (Value::String(_), 1) => Value::from(numbers[d.below(numbers.len())]),
            (Value::String(_), _) => strings[d.below(strings.len())].into(),
            (Value::Array(a), _) => Value::Array(a.iter().take(d.below(a.len() + 2)).cloned().chain(a.first().cloned()).collect()),
            (Value::Object(_), _) => Value::Object(serde_json::Map::new()),
            (_, _) => Value::Null,
        })
    }

    #[test]
    fn bundled_scenarios_open_by_name_and_a_reading_is_not_inherited() {
        let load = LoadOptions::default();
        let free = Study::open(Path::new("golfer6.free-timing.swing.json"), &load).unwrap();
        assert_eq!(free.label(), "models/golfer6.free-timing.swing.json");
        assert!(free.file().is_none());
        assert_eq!(free.reading_name(), "free-timing");
        // It is the reference with its own golfers, penalties and swings.
        let reference = Study::reference(&load).unwrap();
        assert_eq!(reference.reading_name(), "reference");
        let (f, r) = (free.scenario(), reference.scenario());
        assert_eq!(f.golfers["medium"], "golfer.medium.free_timing");
        assert_eq!((&f.metrics, &f.fixed, &f.clubs, f.t_max), (&r.metrics, &r.fixed, &r.clubs, r.t_max));
        let names = |s: &Scenario| s.penalties.iter().map(|p| p.name.clone()).collect::<Vec<_>>();
        let (fp, rp) = (names(f), names(r));
        assert_eq!(rp.iter().filter(|n| !fp.contains(n)).collect::<Vec<_>>(), ["shoulder_before_wrist", "wrist_off_before_arm_rotation"]);
        assert_ne!(f.controls, r.controls);
        // A scenario extending a bundled one by name, without a reading of
        // its own, is named after its file; a bad name is located.
        let dir = std::env::temp_dir().join(format!("gsim-readings-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mine = dir.join("mine.swing.json");
        std::fs::write(&mine, "{\"extends\": \"golfer6.free-timing.swing.json\", \"t_max\": 0.39}").unwrap();
        let study = Study::open(&mine, &load).unwrap();
        assert_eq!((study.reading_name().as_str(), study.scenario().reading.is_none()), ("mine", true));
        assert_eq!(study.scenario().golfers["slow"], "golfer.slow.free_timing");
        std::fs::write(&mine, "{\"extends\": \"golfer6.swing.json\",\n \"reading\": {\"name\": \"my reading\", \"summary\": \"\"}}").unwrap();
        let e = Study::open(&mine, &load).err().expect("a space in the name").to_string();
        assert!(e.contains("mine.swing.json:2:") && e.contains("letters, digits, `-` and `_` only, not `my reading`"), "{e}");
        std::fs::write(&mine, "{\"extends\": \"golfer7.swing.json\"}").unwrap();
        let e = Study::open(&mine, &load).err().expect("no such scenario").to_string();
        assert!(e.contains("nor a bundled scenario (golfer6.swing.json, golfer6.free-timing.swing.json)"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn hostile_scenarios_end_in_an_error_or_a_swing_never_a_panic() {
        let mut reference: Value = serde_json::from_str(models::GOLFER6_SWING).unwrap();
        let models_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models");
        reference["model"] = models_dir.join("golfer6.gmodel").display().to_string().into();
        reference["clubs"]["rigid"]["model"] = models_dir.join("golfer6-rigid.gmodel").display().to_string().into();
        reference["club_replay"]["model"] = models_dir.join("club4.gmodel").display().to_string().into();
        let mut all = Vec::new();
        places(&reference, String::new(), &mut all);
        let dir = std::env::temp_dir().join(format!("gsim-hostile-scenarios-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let cases: usize = std::env::var("GSIM_SCENARIO_FUZZ_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(100);
        let mut d = Draws(2026);
        let (mut refused, mut swung) = (0, 0);
        for case in 0..cases {
            let mut s = reference.clone();
            let mut edits = Vec::new();
            for _ in 0..1 + d.below(3) {
                let at = all[d.below(all.len())].clone();
                let Some(old) = s.pointer(&at).cloned() else { continue };
                let (parent, key) = at.rsplit_once('/').unwrap();
                match hostile(&old, &mut d) {
                    Some(new) => *s.pointer_mut(&at).unwrap() = new,
                    None => match s.pointer_mut(if parent.is_empty() { "" } else { parent }) {
                        Some(Value::Object(m)) => {
                            m.remove(key);
                        }
                        Some(Value::Array(a)) => {
                            let _ = key.parse::<usize>().ok().filter(|&i| i < a.len()).map(|i| a.remove(i));
                        }
                        _ => {}
                    },
                }
                edits.push(at);
            }
            let mut text = serde_json::to_string_pretty(&s).unwrap();
            if d.below(8) == 0 {
                text = text.replacen("\"t_max\":", "\"t_max\": 1,\n  \"t_max\":", 1);
                edits.push("a repeated t_max".into());
            }
            let file = dir.join(format!("case{case}.swing.json"));
            std::fs::write(&file, &text).unwrap();
            let t0 = std::time::Instant::now();
            let outcome = std::panic::catch_unwind(|| {
                let study = Study::open(&file, &LoadOptions::default())?;
                let setup = study.setup(None, None)?;
                let controls = setup.shipped_controls()?;
                setup.simulate(&controls, Method::DEFAULT).map(|_| ())
            });
            let result = outcome.unwrap_or_else(|_| panic!("case {case} panicked; edits {edits:?}"));
            assert!(t0.elapsed().as_secs() < 60, "case {case} took {:?}; edits {edits:?}", t0.elapsed());
            match result {
                Ok(()) => swung += 1,
                Err(StudyError::Scenario(ScenarioError::Invalid(located))) => {
                    refused += 1;
                    let label = file.display().to_string();
                    assert!(located.lines().all(|l| l.starts_with(&format!("{label}:")) || l.starts_with("error: ")), "case {case}: {located}");
                }
                Err(e) => {
                    refused += 1;
                    assert!(!e.to_string().is_empty(), "case {case}");
                }
            }
        }
        eprintln!("hostile scenarios: {refused} refused, {swung} swung");
        // Both outcomes occur: the mutations reach the checks and past them.
        assert!(refused > 0 && (swung > 0 || cases < 10), "refused {refused}, swung {swung}");
    }
}
