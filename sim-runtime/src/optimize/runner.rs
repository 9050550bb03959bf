//! The [`Runner`] drives an ask/tell [`Optimizer`] against an objective:
//! parallel evaluation, best-so-far tracking, limits, progress reporting and
//! checkpoint/resume.
//!
//! Like egg's `Runner`, it is configured with limits and returns a [`Report`]
//! with a [`StopReason`]. Every generation it asks the optimiser for a batch,
//! evaluates the batch in parallel with rayon (results are collected in index
//! order, so nothing depends on the number of threads), maps failures to the
//! worst score, tells the optimiser, updates the best so far and the history,
//! writes the checkpoint (if configured), calls the progress callback and
//! checks the limits.
//!
//! A checkpoint holds the complete state: the optimiser (including its
//! seed), the best so far, the history, the counters and the limits.
//! [`Runner::resume`] continues from it; because all randomness is derived
//! from (seed, generation, ...), a run killed at any point and resumed loses
//! at most the generation in progress and ends with exactly the result of an
//! uninterrupted run.
//!
//! Resuming trusts nothing in the file: every field of the runner's own
//! state and of the optimiser ([`Optimizer::validate`]) is checked before
//! the state is used, and a run identity ([`Runner::with_identity`],
//! [`Runner::resume_checked`]) records what was being optimised, so that a
//! checkpoint is not continued by a run with other options. The errors say
//! which of these failed ([`OptimizeError`]), so that a caller can give a
//! hint that fits.

use std::io;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use super::{Direction, MAX_POPULATION, Optimizer, check_vector, exact};

/// What an objective may return. `None`, `Err(_)` and non-finite values all
/// mean "this evaluation failed" and are scored as the worst possible value.
pub trait ObjectiveValue {
    /// The objective value, or `None` for a failed evaluation.
    fn into_objective_value(self) -> Option<f64>;
}

impl ObjectiveValue for f64 {
    fn into_objective_value(self) -> Option<f64> {
        Some(self).filter(|v| v.is_finite())
    }
}

impl ObjectiveValue for Option<f64> {
    fn into_objective_value(self) -> Option<f64> {
        self.filter(|v| v.is_finite())
    }
}

impl<E> ObjectiveValue for Result<f64, E> {
    fn into_objective_value(self) -> Option<f64> {
        self.ok().filter(|v| v.is_finite())
    }
}

/// When a run stops. `None` means no limit of that kind.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Limits {
    /// Stop after this many generations.
    pub max_generations: Option<u64>,
    /// Budget of objective evaluations. Generations are never split: the run
    /// stops before a generation whose batch would exceed the budget, so the
    /// report never shows more evaluations than this.
    pub max_evaluations: Option<u64>,
    /// Stop as soon as the best objective is at least this good (≥ when
    /// maximising, ≤ when minimising).
    #[serde(with = "exact")]
    pub target: Option<f64>,
}

/// Why a run stopped.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum StopReason {
    /// [`Limits::max_generations`] reached.
    MaxGenerations,
    /// The next generation would exceed [`Limits::max_evaluations`].
    MaxEvaluations,
    /// [`Limits::target`] reached.
    TargetReached,
    /// The optimiser finished by itself ([`Optimizer::finished`]).
    Finished(String),
    /// The interrupt flag was raised ([`Runner::with_interrupt`]); the
    /// checkpoint of the last completed generation is on disk.
    Interrupted,
}

/// The best candidate found so far.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Best {
    /// The controls.
    #[serde(with = "exact")]
    pub x: Vec<f64>,
    /// Their objective value (in the objective's own units and sign).
    #[serde(with = "exact")]
    pub objective: f64,
    /// The generation (1-based) in which it was evaluated.
    pub generation: u64,
    /// Its evaluation number (1-based, over the whole run).
    pub evaluation: u64,
}

/// One entry of the per-generation history.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GenerationRecord {
    /// Generation number (1-based).
    pub generation: u64,
    /// Evaluations so far, this generation included.
    pub evaluations: u64,
    /// Failed evaluations in this generation.
    pub failures: u64,
    /// Best objective of this generation (`None` if all failed).
    #[serde(with = "exact")]
    pub best: Option<f64>,
    /// Best objective so far, this generation included.
    #[serde(with = "exact")]
    pub best_so_far: Option<f64>,
}

/// What the progress callback is told after each generation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Generations completed.
    pub generation: u64,
    /// Evaluations so far.
    pub evaluations: u64,
    /// Failed evaluations so far.
    pub failures: u64,
    /// Best objective of the generation just completed.
    pub generation_best: Option<f64>,
    /// Best objective so far.
    pub best: Option<f64>,
    /// The evaluation budget of the run, if it has one.
    pub max_evaluations: Option<u64>,
}

/// The outcome of [`Runner::run`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Why the run stopped.
    pub stop_reason: StopReason,
    /// The best candidate (`None` if every evaluation failed).
    pub best: Option<Best>,
    /// Generations completed.
    pub generations: u64,
    /// Objective evaluations.
    pub evaluations: u64,
    /// Failed evaluations (`None`, `Err`, non-finite or panicked).
    pub failures: u64,
    /// One record per generation.
    pub history: Vec<GenerationRecord>,
}

/// Errors of [`Runner::run`], [`Runner::resume`] and
/// [`Runner::resume_checked`]: all about the checkpoint (failed evaluations
/// are never errors). The variants tell the causes apart, in the order
/// resuming meets them, so that a caller can give the fitting hint:
///
/// * [`Io`](OptimizeError::Io): the file could not be read (missing, no
///   permission) or written. Nothing about its content is known.
/// * [`Json`](OptimizeError::Json): it is a checkpoint of a supported
///   version but does not parse as one of *this optimiser type* (e.g. a
///   GA checkpoint resumed as CMA-ES), or it is not JSON at all, or not a
///   checkpoint at all.
/// * [`Format`](OptimizeError::Format): a checkpoint of another format or
///   version.
/// * [`Invalid`](OptimizeError::Invalid): it parses, but a field is
///   inconsistent (edited or damaged); the message names the field.
/// * [`Mismatch`](OptimizeError::Mismatch): a sound checkpoint, but of
///   another run (its identity differs from the expected one).
#[derive(Debug, thiserror::Error)]
pub enum OptimizeError {
    /// Reading or writing the checkpoint failed.
    #[error("checkpoint {}: {source}", path.display())]
    Io {
        /// The checkpoint path.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: io::Error,
    },
    /// The checkpoint is not valid JSON for this optimiser (or could not be
    /// serialised).
    #[error("checkpoint {}: {source}", path.display())]
    Json {
        /// The checkpoint path.
        path: PathBuf,
        /// The parse error.
        #[source]
        source: serde_json::Error,
    },
    /// The file is not a checkpoint of a supported format version.
    #[error("checkpoint {}: {message}", path.display())]
    Format {
        /// The checkpoint path.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The checkpoint parses but its state is inconsistent: a field no run
    /// could have written (a short vector, a NaN step size, counters that
    /// disagree, ...).
    #[error("checkpoint {}: {message}", path.display())]
    Invalid {
        /// The checkpoint path.
        path: PathBuf,
        /// `field: what is wrong`, the field by its path in the JSON
        /// (`optimizer.strategy.sigma`, `state.best.objective`).
        message: String,
    },
    /// The checkpoint is sound but records another run than the one being
    /// resumed ([`Runner::resume_checked`]).
    #[error("checkpoint {}: written by another run: {}", path.display(), differences.join("; "))]
    Mismatch {
        /// The checkpoint path.
        path: PathBuf,
        /// One line per differing identity key, e.g. `seed: the
        /// checkpoint has 4, this run 5`.
        differences: Vec<String>,
    },
}

const CHECKPOINT_FORMAT: &str = "gsim-optimize-checkpoint";
const CHECKPOINT_VERSION: u32 = 1;

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct RunState {
    generation: u64,
    evaluations: u64,
    failures: u64,
    best: Option<Best>,
    history: Vec<GenerationRecord>,
}

impl RunState {
    /// Checks that the counters, the history and the best are what
    /// [`Runner::record`] would have made of some sequence of generations
    /// of an optimiser of `dimension` variables.
    fn validate(&self, dimension: usize, direction: Direction) -> Result<(), String> {
        if self.failures > self.evaluations {
            return Err(format!(
                "state.failures: {} exceeds state.evaluations {}",
                self.failures, self.evaluations
            ));
        }
        if self.history.len() as u64 != self.generation {
            return Err(format!(
                "state.history: has {} records, expected one per generation (state.generation {})",
                self.history.len(),
                self.generation
            ));
        }
        let mut evaluations = 0u64;
        let mut failures = 0u64;
        let mut running: Option<f64> = None;
        for (i, r) in self.history.iter().enumerate() {
            let f = format!("state.history[{i}]");
            if r.generation != i as u64 + 1 {
                return Err(format!(
                    "{f}.generation: {} in the record of generation {}",
                    r.generation,
                    i + 1
                ));
            }
            // A generation evaluates between 1 and MAX_POPULATION candidates.
            let batch = match r.evaluations.checked_sub(evaluations) {
                Some(b) if (1..=MAX_POPULATION as u64).contains(&b) => b,
                _ => {
                    return Err(format!(
                        "{f}.evaluations: {} after {evaluations} is not a generation of 1 to {MAX_POPULATION} evaluations",
                        r.evaluations
                    ));
                }
            };
            if r.failures > batch {
                return Err(format!(
                    "{f}.failures: {} exceeds the generation's {batch} evaluations",
                    r.failures
                ));
            }
            match r.best {
                Some(b) if !b.is_finite() => {
                    return Err(format!("{f}.best: {b:?} is not finite"));
                }
                Some(_) if r.failures == batch => {
                    return Err(format!("{f}.best: set although every evaluation failed"));
                }
                None if r.failures < batch => {
                    return Err(format!(
                        "{f}.best: missing although {} evaluations succeeded",
                        batch - r.failures
                    ));
                }
                _ => {}
            }
            if let Some(b) = r.best
                && running.is_none_or(|x| direction.is_better(b, x))
            {
                running = Some(b);
            }
            if r.best_so_far != running {
                return Err(format!(
                    "{f}.best_so_far: {:?} but the best of the generations so far is {running:?}",
                    r.best_so_far
                ));
            }
            evaluations = r.evaluations;
            failures += r.failures;
        }
        if evaluations != self.evaluations {
            return Err(format!(
                "state.evaluations: {} but the history counts {evaluations}",
                self.evaluations
            ));
        }
        if failures != self.failures {
            return Err(format!(
                "state.failures: {} but the history counts {failures}",
                self.failures
            ));
        }
        match (&self.best, running) {
            (None, None) => Ok(()),
            (Some(_), None) => Err("state.best: set although no evaluation succeeded".into()),
            (None, Some(_)) => Err("state.best: missing although the history has a best".into()),
            (Some(b), Some(r)) => {
                check_vector("state.best.x", &b.x, dimension)
                    .map_err(|e| format!("{e} (the optimiser's dimension)"))?;
                if !b.objective.is_finite() {
                    return Err(format!(
                        "state.best.objective: {:?} is not finite",
                        b.objective
                    ));
                }
                if b.objective != r {
                    return Err(format!(
                        "state.best.objective: {:?} but the best of the history is {r:?}",
                        b.objective
                    ));
                }
                if !(1..=self.generation).contains(&b.generation) {
                    return Err(format!(
                        "state.best.generation: {} is outside 1..={}",
                        b.generation, self.generation
                    ));
                }
                let g = (b.generation - 1) as usize;
                if self.history[g].best != Some(b.objective) {
                    return Err(format!(
                        "state.best.generation: generation {} did not find the best objective",
                        b.generation
                    ));
                }
                let first = if g == 0 { 1 } else { self.history[g - 1].evaluations + 1 };
                if !(first..=self.history[g].evaluations).contains(&b.evaluation) {
                    return Err(format!(
                        "state.best.evaluation: {} is not one of generation {}'s ({first} to {})",
                        b.evaluation, b.generation, self.history[g].evaluations
                    ));
                }
                Ok(())
            }
        }
    }
}

impl Limits {
    /// A target that is not finite would stop every run at once (NaN) or
    /// never; no ordinary run sets one.
    fn validate(&self) -> Result<(), String> {
        match self.target {
            Some(t) if !t.is_finite() => Err(format!("limits.target: {t:?} is not finite")),
            _ => Ok(()),
        }
    }
}

/// What a checkpoint records of the run that wrote it, compared key by key
/// (nested objects by dotted paths, anything else as a whole).
fn identity_differences(stored: &serde_json::Value, expected: &serde_json::Value) -> Vec<String> {
    use serde_json::Value;
    // The stored identity went through JSON text, and serde_json's float
    // parser is correctly rounded only with its `float_roundtrip` feature;
    // the expected one goes through the same text, so that a float compares
    // equal to itself whichever features the build has.
    let expected: Value =
        serde_json::from_str(&expected.to_string()).unwrap_or_else(|_| expected.clone());
    fn diff(path: &str, stored: &Value, expected: &Value, out: &mut Vec<String>) {
        match (stored, expected) {
            (Value::Object(a), Value::Object(b)) => {
                let keys = b.keys().chain(a.keys().filter(|k| !b.contains_key(*k)));
                for key in keys {
                    let p = if path.is_empty() {
                        key.clone()
                    } else {
                        format!("{path}.{key}")
                    };
                    match (a.get(key), b.get(key)) {
                        (Some(x), Some(y)) => diff(&p, x, y, out),
                        (Some(x), None) => {
                            out.push(format!("{p}: the checkpoint has {x}, this run has none"));
                        }
                        (None, Some(y)) => {
                            out.push(format!("{p}: the checkpoint has none, this run {y}"));
                        }
                        (None, None) => {}
                    }
                }
            }
            _ if stored == expected => {}
            _ => {
                let p = if path.is_empty() { "identity" } else { path };
                out.push(format!("{p}: the checkpoint has {stored}, this run {expected}"));
            }
        }
    }
    let mut out = Vec::new();
    match (stored, &expected) {
        (Value::Null, Value::Null) => {}
        (Value::Null, _) => out.push(
            "identity: the checkpoint records no run identity (written without one), this run expects one"
                .into(),
        ),
        (_, Value::Null) => out.push(format!(
            "identity: the checkpoint records {stored}, this run expects none"
        )),
        _ => diff("", stored, &expected, &mut out),
    }
    out
}

/// The part of a checkpoint read first, so that a file of another format
/// or version is told apart from a state that does not parse.
#[derive(Deserialize)]
struct Header {
    format: String,
    version: u32,
}

#[derive(Serialize)]
struct CheckpointRef<'a, O> {
    format: &'a str,
    version: u32,
    direction: Direction,
    limits: &'a Limits,
    state: &'a RunState,
    optimizer: &'a O,
    identity: &'a serde_json::Value,
}

/// A checkpoint as read back; `format` and `version` were checked from the
/// [`Header`] already.
#[derive(Deserialize)]
struct Checkpoint<O> {
    direction: Direction,
    limits: Limits,
    state: RunState,
    optimizer: O,
    /// Absent from checkpoints written before identities were recorded.
    #[serde(default)]
    identity: serde_json::Value,
}

type ProgressFn<'a> = Box<dyn FnMut(&Progress) + 'a>;

/// Drives an [`Optimizer`]: see the module documentation.
///
/// ```
/// use sim_runtime::optimize::{GaConfig, GeneticAlgorithm, Runner, StopReason};
///
/// let mut config = GaConfig::thesis(4);
/// config.max_generations = 30;
/// let ga = GeneticAlgorithm::new(config, 42).unwrap();
/// let report = Runner::new(ga)
///     .with_progress(|p| eprintln!("gen {} best {:?}", p.generation, p.best))
///     .run(|x: &[f64]| Some(10.0 - x.iter().map(|v| (v - 0.1).powi(2)).sum::<f64>()))
///     .unwrap();
/// assert!(matches!(report.stop_reason, StopReason::Finished(_)));
/// assert_eq!(report.evaluations, 30 * 200);
/// ```
pub struct Runner<'a, O> {
    optimizer: O,
    direction: Direction,
    limits: Limits,
    state: RunState,
    checkpoint: Option<PathBuf>,
    progress: Option<ProgressFn<'a>>,
    interrupt: Option<Arc<AtomicBool>>,
    catch_panics: bool,
    identity: serde_json::Value,
}

impl<'a, O: Optimizer> Runner<'a, O> {
    /// A runner that maximises, with no limits, no checkpoint and no
    /// progress callback. Without limits it runs until the optimiser
    /// [finishes](Optimizer::finished) by itself.
    pub fn new(optimizer: O) -> Self {
        Runner {
            optimizer,
            direction: Direction::Maximize,
            limits: Limits::default(),
            state: RunState::default(),
            checkpoint: None,
            progress: None,
            interrupt: None,
            catch_panics: true,
            identity: serde_json::Value::Null,
        }
    }

    /// Maximise (the default) or minimise. Do not change the direction of a
    /// resumed run.
    pub fn with_direction(mut self, direction: Direction) -> Self {
        self.direction = direction;
        self
    }

    /// Replaces all limits. A resumed run keeps the limits stored in its
    /// checkpoint unless they are replaced here (which changes the result).
    pub fn with_limits(mut self, limits: Limits) -> Self {
        self.limits = limits;
        self
    }

    /// Sets [`Limits::max_generations`].
    pub fn with_max_generations(mut self, generations: u64) -> Self {
        self.limits.max_generations = Some(generations);
        self
    }

    /// Sets [`Limits::max_evaluations`].
    pub fn with_max_evaluations(mut self, evaluations: u64) -> Self {
        self.limits.max_evaluations = Some(evaluations);
        self
    }

    /// Sets [`Limits::target`].
    pub fn with_target(mut self, target: f64) -> Self {
        self.limits.target = Some(target);
        self
    }

    /// Writes the complete state to `path` after every generation,
    /// atomically: to a temporary file in the same directory, fsync, rename
    /// over `path`, fsync of the directory.
    pub fn with_checkpoint(mut self, path: impl Into<PathBuf>) -> Self {
        self.checkpoint = Some(path.into());
        self
    }

    /// Calls `progress` after every generation (after the checkpoint is
    /// written), e.g. to drive a progress bar.
    pub fn with_progress(mut self, progress: impl FnMut(&Progress) + 'a) -> Self {
        self.progress = Some(Box::new(progress));
        self
    }

    /// Stops the run with [`StopReason::Interrupted`] after the generation
    /// in progress when `flag` becomes true (e.g. from a Ctrl-C handler).
    /// The flag is not reset by the runner.
    pub fn with_interrupt(mut self, flag: Arc<AtomicBool>) -> Self {
        self.interrupt = Some(flag);
        self
    }

    /// Whether a panic in the objective counts as a failed evaluation (the
    /// default, `true`; needs `panic = "unwind"`) or propagates.
    pub fn with_catch_panics(mut self, catch: bool) -> Self {
        self.catch_panics = catch;
        self
    }

    /// Records what this run optimises (normally a JSON object: method,
    /// model, scenario, control names, bounds, seed, ...) in every
    /// checkpoint, so that [`resume_checked`](Runner::resume_checked) can
    /// refuse to continue it as another run. Replaces the identity a
    /// resumed checkpoint had.
    pub fn with_identity(mut self, identity: serde_json::Value) -> Self {
        self.identity = identity;
        self
    }

    /// The run identity (`null` if none was set or the checkpoint recorded
    /// none).
    pub fn identity(&self) -> &serde_json::Value {
        &self.identity
    }

    /// Continues the run saved in the checkpoint at `path`: optimiser state,
    /// best so far, history, counters, direction, limits and identity. The
    /// runner keeps checkpointing to the same path; the progress callback,
    /// interrupt flag and panic policy are not saved and must be set again.
    ///
    /// Every field is checked ([`Optimizer::validate`] and the runner's own
    /// counters, history and best), but not what the checkpoint was made
    /// for: prefer [`resume_checked`](Runner::resume_checked), or compare
    /// `optimizer().dimension()` with the objective's.
    ///
    /// # Errors
    ///
    /// [`OptimizeError::Io`] if the file cannot be read,
    /// [`OptimizeError::Format`] if it is a checkpoint of another format
    /// version, [`OptimizeError::Json`] if it is not a checkpoint of this
    /// optimiser type, [`OptimizeError::Invalid`] if a field is
    /// inconsistent.
    pub fn resume(path: impl AsRef<Path>) -> Result<Self, OptimizeError>
    where
        O: DeserializeOwned,
    {
        let path = path.as_ref().to_path_buf();
        // A bounded regular file: a FIFO or a device must not hang or
        // exhaust the resume.
        let text = crate::files::read_text(&path, crate::files::MAX_INPUT_BYTES).map_err(|e| OptimizeError::Io {
            path: path.clone(),
            source: match e {
                crate::files::ReadError::Io(io) => io,
                other => io::Error::other(other.to_string()),
            },
        })?;
        let json = |source| OptimizeError::Json {
            path: path.clone(),
            source,
        };
        let header: Header = serde_json::from_str(&text).map_err(json)?;
        if header.format != CHECKPOINT_FORMAT || header.version != CHECKPOINT_VERSION {
            return Err(OptimizeError::Format {
                path,
                message: format!(
                    "format {:?} version {} (expected {CHECKPOINT_FORMAT:?} version {CHECKPOINT_VERSION})",
                    header.format, header.version
                ),
            });
        }
        let cp: Checkpoint<O> = serde_json::from_str(&text).map_err(json)?;
        let invalid = |message: String| OptimizeError::Invalid {
            path: path.clone(),
            message,
        };
        // The optimiser first: its dimension is then trustworthy for the
        // runner's own state.
        cp.optimizer
            .validate()
            .map_err(|m| invalid(format!("optimizer.{m}")))?;
        cp.limits.validate().map_err(invalid)?;
        cp.state
            .validate(cp.optimizer.dimension(), cp.direction)
            .map_err(invalid)?;
        Ok(Runner {
            optimizer: cp.optimizer,
            direction: cp.direction,
            limits: cp.limits,
            state: cp.state,
            checkpoint: Some(path),
            progress: None,
            interrupt: None,
            catch_panics: true,
            identity: cp.identity,
        })
    }

    /// [`resume`](Runner::resume), then checks that the checkpoint records
    /// the run identity `expected` (see
    /// [`with_identity`](Runner::with_identity)): objects key by key, nested
    /// objects by dotted paths. A checkpoint without an identity does not
    /// match a non-null `expected`.
    ///
    /// # Errors
    ///
    /// Those of [`resume`](Runner::resume), then
    /// [`OptimizeError::Mismatch`] listing every difference.
    pub fn resume_checked(
        path: impl AsRef<Path>,
        expected: &serde_json::Value,
    ) -> Result<Self, OptimizeError>
    where
        O: DeserializeOwned,
    {
        Self::resume(path)?.check_identity(expected)
    }

    /// This runner, if it records the run identity `expected` (compared as
    /// in [`resume_checked`](Runner::resume_checked)); for a caller that
    /// reads the stored identity before deciding what to expect.
    ///
    /// # Errors
    ///
    /// [`OptimizeError::Mismatch`] listing every difference.
    pub fn check_identity(self, expected: &serde_json::Value) -> Result<Self, OptimizeError> {
        let differences = identity_differences(&self.identity, expected);
        if differences.is_empty() {
            Ok(self)
        } else {
            Err(OptimizeError::Mismatch {
                path: self.checkpoint.clone().unwrap_or_default(),
                differences,
            })
        }
    }

    /// The optimiser in its current state.
    pub fn optimizer(&self) -> &O {
        &self.optimizer
    }

    /// Consumes the runner, returning the optimiser.
    pub fn into_optimizer(self) -> O {
        self.optimizer
    }

    /// The limits in force.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Generations completed so far.
    pub fn generation(&self) -> u64 {
        self.state.generation
    }

    /// Evaluations so far.
    pub fn evaluations(&self) -> u64 {
        self.state.evaluations
    }

    /// The best candidate so far.
    pub fn best(&self) -> Option<&Best> {
        self.state.best.as_ref()
    }

    /// Runs generations until a limit is reached, the optimiser finishes or
    /// the interrupt flag is raised. Can be called again (e.g. after raising
    /// a limit) to continue.
    ///
    /// `objective` is called on each candidate, from several threads at once.
    ///
    /// # Errors
    ///
    /// Only if writing the checkpoint fails; the runner then holds the state
    /// of the completed generation and `run` may be called again.
    pub fn run<F, R>(&mut self, objective: F) -> Result<Report, OptimizeError>
    where
        O: Serialize,
        F: Fn(&[f64]) -> R + Sync,
        R: ObjectiveValue,
    {
        loop {
            if let Some(reason) = self.stop_before_generation() {
                return Ok(self.report(reason));
            }
            let candidates = self.optimizer.ask();
            if candidates.is_empty() {
                return Ok(self.report(StopReason::Finished(
                    "the optimiser proposed no candidates".into(),
                )));
            }
            if let Some(max) = self.limits.max_evaluations
                && self.state.evaluations + candidates.len() as u64 > max
            {
                return Ok(self.report(StopReason::MaxEvaluations));
            }
            let catch = self.catch_panics;
            let values: Vec<Option<f64>> = candidates
                .par_iter()
                .map(|x| evaluate(&objective, x, catch))
                .collect();
            let scores: Vec<f64> = values
                .iter()
                .map(|v| v.map_or(f64::NEG_INFINITY, |f| self.direction.score(f)))
                .collect();
            self.optimizer.tell(&candidates, &scores);
            let generation_best = self.record(&candidates, &values);
            self.write_checkpoint()?;
            if let Some(progress) = self.progress.as_mut() {
                progress(&Progress {
                    generation: self.state.generation,
                    evaluations: self.state.evaluations,
                    failures: self.state.failures,
                    generation_best,
                    best: self.state.best.as_ref().map(|b| b.objective),
                    max_evaluations: self.limits.max_evaluations,
                });
            }
            if self
                .interrupt
                .as_ref()
                .is_some_and(|f| f.load(Ordering::SeqCst))
            {
                return Ok(self.report(StopReason::Interrupted));
            }
        }
    }

    /// The stop decision, a function of the saved state only (so that a
    /// resumed run stops where the uninterrupted one would).
    fn stop_before_generation(&self) -> Option<StopReason> {
        if let (Some(target), Some(best)) = (self.limits.target, &self.state.best)
            && !self.direction.is_better(target, best.objective)
        {
            return Some(StopReason::TargetReached);
        }
        if let Some(reason) = self.optimizer.finished() {
            return Some(StopReason::Finished(reason));
        }
        if self
            .limits
            .max_generations
            .is_some_and(|g| self.state.generation >= g)
        {
            return Some(StopReason::MaxGenerations);
        }
        if self
            .limits
            .max_evaluations
            .is_some_and(|e| self.state.evaluations >= e)
        {
            return Some(StopReason::MaxEvaluations);
        }
        None
    }

    /// Updates counters, best so far and history; returns the generation's
    /// best objective.
    fn record(&mut self, candidates: &[Vec<f64>], values: &[Option<f64>]) -> Option<f64> {
        let state = &mut self.state;
        state.generation += 1;
        let mut best_index: Option<usize> = None;
        let mut failures = 0;
        for (i, v) in values.iter().enumerate() {
            match v {
                None => failures += 1,
                Some(f) => {
                    if best_index.is_none_or(|b| self.direction.is_better(*f, values[b].unwrap())) {
                        best_index = Some(i);
                    }
                }
            }
        }
        let generation_best = best_index.map(|i| values[i].unwrap());
        if let Some(i) = best_index {
            let f = values[i].unwrap();
            if state
                .best
                .as_ref()
                .is_none_or(|b| self.direction.is_better(f, b.objective))
            {
                state.best = Some(Best {
                    x: candidates[i].clone(),
                    objective: f,
                    generation: state.generation,
                    evaluation: state.evaluations + i as u64 + 1,
                });
            }
        }
        state.evaluations += values.len() as u64;
        state.failures += failures;
        state.history.push(GenerationRecord {
            generation: state.generation,
            evaluations: state.evaluations,
            failures,
            best: generation_best,
            best_so_far: state.best.as_ref().map(|b| b.objective),
        });
        generation_best
    }

    fn write_checkpoint(&self) -> Result<(), OptimizeError>
    where
        O: Serialize,
    {
        let Some(path) = &self.checkpoint else {
            return Ok(());
        };
        let cp = CheckpointRef {
            format: CHECKPOINT_FORMAT,
            version: CHECKPOINT_VERSION,
            direction: self.direction,
            limits: &self.limits,
            state: &self.state,
            optimizer: &self.optimizer,
            identity: &self.identity,
        };
        let bytes = serde_json::to_vec(&cp).map_err(|source| OptimizeError::Json {
            path: path.clone(),
            source,
        })?;
        crate::files::write_atomic(path, &bytes).map_err(|source| OptimizeError::Io {
            path: path.clone(),
            source,
        })
    }

    fn report(&self, stop_reason: StopReason) -> Report {
        Report {
            stop_reason,
            best: self.state.best.clone(),
            generations: self.state.generation,
            evaluations: self.state.evaluations,
            failures: self.state.failures,
            history: self.state.history.clone(),
        }
    }
}

fn evaluate<F, R>(objective: &F, x: &[f64], catch: bool) -> Option<f64>
where
    F: Fn(&[f64]) -> R + Sync,
    R: ObjectiveValue,
{
    if catch {
        catch_unwind(AssertUnwindSafe(|| objective(x).into_objective_value())).unwrap_or(None)
    } else {
        objective(x).into_objective_value()
    }
}

/// Test helpers shared by the optimisers' checkpoint tests: edit a real
/// checkpoint as JSON, resume it, and check the outcome.
#[cfg(test)]
pub(crate) mod testing {
    use super::*;
    use std::fs;
    use crate::optimize::random::stream;
    use rand::RngExt;
    use serde_json::Value;

    /// A fresh directory under the system's temporary one.
    pub(crate) fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("gsim-{name}-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// The checkpoint at `path` as JSON.
    pub(crate) fn load(path: &Path) -> Value {
        serde_json::from_str(&fs::read_to_string(path).unwrap()).unwrap()
    }

    /// Writes `json` to `path` and resumes it, asserting that resuming
    /// does not panic.
    pub(crate) fn resume_json<O>(json: &Value, path: &Path) -> Result<Runner<'static, O>, OptimizeError>
    where
        O: Optimizer + DeserializeOwned,
    {
        fs::write(path, serde_json::to_vec(json).unwrap()).unwrap();
        catch_unwind(AssertUnwindSafe(|| Runner::<O>::resume(path)))
            .unwrap_or_else(|_| panic!("resuming {} panicked", path.display()))
    }

    /// Edits a copy of the checkpoint `original` with `edit`, resumes it and
    /// asserts that it is accepted: the twin of [`assert_invalid`] for edits
    /// at a check's limit.
    pub(crate) fn assert_valid<O>(original: &Value, dir: &Path, edit: impl FnOnce(&mut Value))
    where
        O: Optimizer + DeserializeOwned,
    {
        let mut json = original.clone();
        edit(&mut json);
        if let Err(e) = resume_json::<O>(&json, &dir.join("edited.json")) {
            panic!("a valid checkpoint was refused: {e}");
        }
    }

    /// Edits a copy of the checkpoint `original` with `edit`, resumes it and
    /// asserts an [`OptimizeError::Invalid`] whose message starts with
    /// `field` (and names the file).
    pub(crate) fn assert_invalid<O>(original: &Value, dir: &Path, field: &str, edit: impl FnOnce(&mut Value))
    where
        O: Optimizer + DeserializeOwned,
    {
        let mut json = original.clone();
        edit(&mut json);
        let path = dir.join("tampered.json");
        match resume_json::<O>(&json, &path) {
            Err(e @ OptimizeError::Invalid { .. }) => {
                let OptimizeError::Invalid { message, .. } = &e else { unreachable!() };
                assert!(message.starts_with(field), "expected an error about {field}, got: {e}");
                assert!(e.to_string().contains("tampered.json"), "{e}");
            }
            Err(e) => panic!("expected an Invalid error about {field}, got: {e}"),
            Ok(_) => panic!("the checkpoint with a bad {field} was accepted"),
        }
    }

    /// JSON pointers to every number, float string and array in `v`.
    fn leaves(v: &Value, at: String, numbers: &mut Vec<String>, arrays: &mut Vec<String>) {
        match v {
            Value::Number(_) => numbers.push(at),
            Value::String(s) if s.parse::<f64>().is_ok() => numbers.push(at),
            Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    leaves(x, format!("{at}/{i}"), numbers, arrays);
                }
                arrays.push(at);
            }
            Value::Object(m) => {
                for (k, x) in m {
                    leaves(x, format!("{at}/{k}"), numbers, arrays);
                }
            }
            _ => {}
        }
    }

    /// The property test of resuming: `cases` random single edits of the
    /// checkpoint `original` (a number or float string negated, zeroed,
    /// made 1e300, huge, NaN or infinite; an array element dropped or
    /// duplicated). Each must either be refused with an error, or resume
    /// into a runner whose next generation runs without panicking, asks
    /// only for candidates of its dimension, and writes a checkpoint that
    /// resumes again. `GSIM_CHECKPOINT_FUZZ_CASES` raises the count.
    pub(crate) fn fuzz<O>(original: &Value, dir: &Path, cases: usize, seed: u64)
    where
        O: Optimizer + Serialize + DeserializeOwned,
    {
        let cases = std::env::var("GSIM_CHECKPOINT_FUZZ_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(cases);
        let (mut numbers, mut arrays) = (Vec::new(), Vec::new());
        leaves(original, String::new(), &mut numbers, &mut arrays);
        let path = dir.join("fuzz.json");
        let (mut refused, mut ran) = (0, 0);
        for case in 0..cases as u64 {
            let mut rng = stream(seed, case, 0, 0);
            let mut json = original.clone();
            let what = if rng.random_range(0..4) == 0 {
                let at = &arrays[rng.random_range(0..arrays.len())];
                let Value::Array(a) = json.pointer_mut(at).unwrap() else { unreachable!() };
                if a.is_empty() {
                    continue;
                }
                let i = rng.random_range(0..a.len());
                if rng.random::<bool>() {
                    a.remove(i);
                    format!("{at}: dropped element {i}")
                } else {
                    let x = a[i].clone();
                    a.insert(i, x);
                    format!("{at}: duplicated element {i}")
                }
            } else {
                let at = &numbers[rng.random_range(0..numbers.len())];
                let leaf = json.pointer_mut(at).unwrap();
                let new = match (rng.random_range(0..7), &*leaf) {
                    (0, Value::Number(n)) => match n.as_i64() {
                        Some(i) => Value::from(-i),
                        None => Value::from(-n.as_f64().unwrap()),
                    },
                    (0, Value::String(s)) => Value::from(format!("{:?}", -s.parse::<f64>().unwrap())),
                    (1, Value::Number(_)) => Value::from(0),
                    (1, Value::String(_)) => Value::from("0.0"),
                    (2, Value::Number(_)) => Value::from(1e300),
                    (2, Value::String(_)) => Value::from("1e300"),
                    (3, _) => Value::from(u64::MAX),
                    (4, _) => Value::from(1_000_000_000_000u64),
                    (5, _) => Value::from("NaN"),
                    _ => Value::from("inf"),
                };
                let what = format!("{at}: {leaf} -> {new}");
                *leaf = new;
                what
            };
            let Ok(runner) = resume_json::<O>(&json, &path) else {
                refused += 1;
                continue;
            };
            ran += 1;
            let dimension = runner.optimizer().dimension();
            let next = runner.generation() + 1;
            let outcome = catch_unwind(AssertUnwindSafe(|| {
                let mut runner = runner
                    .with_catch_panics(false)
                    .with_limits(Limits {
                        max_generations: Some(next),
                        ..Limits::default()
                    });
                runner.run(|x: &[f64]| {
                    assert_eq!(x.len(), dimension, "a candidate of the wrong dimension");
                    x.iter().map(|v| -v * v).sum::<f64>()
                })
            }));
            match outcome {
                Err(_) => panic!("case {case} ({what}) was accepted and then panicked"),
                Ok(Err(e)) => panic!("case {case} ({what}): {e}"),
                Ok(Ok(_)) => {}
            }
            if let Err(e) = catch_unwind(AssertUnwindSafe(|| Runner::<O>::resume(&path)))
                .unwrap_or_else(|_| panic!("case {case} ({what}): resuming its next generation panicked"))
            {
                panic!("case {case} ({what}): its next generation does not resume: {e}");
            }
        }
        eprintln!("{cases} edits: {refused} refused, {ran} resumed and ran");
        assert!(refused > 0 && ran > 0, "{refused} refused, {ran} ran");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;
    use crate::optimize::random::stream;
    use rand::RngExt;

    /// A deterministic toy optimiser: random search around the best point,
    /// with a fixed batch size, finishing after `stop_after` generations.
    #[derive(Serialize, Deserialize)]
    struct Toy {
        seed: u64,
        generation: u64,
        batch: usize,
        stop_after: u64,
        #[serde(with = "exact")]
        centre: Vec<f64>,
        #[serde(with = "exact")]
        best_score: f64,
    }

    impl Optimizer for Toy {
        fn dimension(&self) -> usize {
            self.centre.len()
        }
        fn ask(&self) -> Vec<Vec<f64>> {
            (0..self.batch)
                .map(|k| {
                    let mut r = stream(self.seed, self.generation, 0, k as u64);
                    self.centre
                        .iter()
                        .map(|c| c + r.random_range(-0.5..0.5))
                        .collect()
                })
                .collect()
        }
        fn tell(&mut self, candidates: &[Vec<f64>], scores: &[f64]) {
            for (x, &s) in candidates.iter().zip(scores) {
                if s > self.best_score {
                    self.best_score = s;
                    self.centre = x.clone();
                }
            }
            self.generation += 1;
        }
        fn finished(&self) -> Option<String> {
            (self.generation >= self.stop_after).then(|| "done".to_string())
        }
        fn validate(&self) -> Result<(), String> {
            if !(1..=MAX_POPULATION).contains(&self.batch) {
                return Err(format!("batch: {} is out of range", self.batch));
            }
            crate::optimize::check_finite("centre", &self.centre)
        }
    }

    fn toy(stop_after: u64) -> Toy {
        Toy {
            seed: 5,
            generation: 0,
            batch: 10,
            stop_after,
            centre: vec![3.0, -2.0],
            best_score: f64::NEG_INFINITY,
        }
    }

    fn sphere(x: &[f64]) -> f64 {
        x.iter().map(|v| v * v).sum()
    }

    #[test]
    fn limits_and_stop_reasons() {
        let r = Runner::new(toy(1000))
            .with_max_generations(7)
            .run(|x: &[f64]| -sphere(x))
            .unwrap();
        assert_eq!(r.stop_reason, StopReason::MaxGenerations);
        assert_eq!((r.generations, r.evaluations, r.history.len()), (7, 70, 7));

        // Budget not a multiple of the batch: the last partial batch is not run.
        let r = Runner::new(toy(1000))
            .with_max_evaluations(95)
            .run(|x: &[f64]| -sphere(x))
            .unwrap();
        assert_eq!(r.stop_reason, StopReason::MaxEvaluations);
        assert_eq!(r.evaluations, 90);

        let r = Runner::new(toy(4)).run(|x: &[f64]| -sphere(x)).unwrap();
        assert_eq!(r.stop_reason, StopReason::Finished("done".into()));
        assert_eq!(r.generations, 4);

        let r = Runner::new(toy(1000))
            .with_direction(Direction::Minimize)
            .with_target(5.0)
            .run(sphere)
            .unwrap();
        assert_eq!(r.stop_reason, StopReason::TargetReached);
        assert!(r.best.unwrap().objective <= 5.0);
    }

    #[test]
    fn best_history_and_directions_agree() {
        let max = Runner::new(toy(30)).run(|x: &[f64]| -sphere(x)).unwrap();
        let min = Runner::new(toy(30))
            .with_direction(Direction::Minimize)
            .run(sphere)
            .unwrap();
        let (bmax, bmin) = (max.best.unwrap(), min.best.unwrap());
        assert_eq!(bmax.x, bmin.x);
        assert_eq!(bmax.objective, -bmin.objective);
        assert_eq!(
            (bmax.generation, bmax.evaluation),
            (bmin.generation, bmin.evaluation)
        );
        // best_so_far is monotone and ends at the best.
        let h = &min.history;
        assert!(
            h.windows(2)
                .all(|w| w[1].best_so_far.unwrap() <= w[0].best_so_far.unwrap())
        );
        assert_eq!(h.last().unwrap().best_so_far, Some(bmin.objective));
        assert_eq!(sphere(&bmin.x), bmin.objective);
    }

    #[test]
    fn failures_are_worst_and_counted() {
        // Fails (in every supported way) on half of the domain.
        let objective = |x: &[f64]| -> Result<f64, String> {
            if x[0] > 3.2 {
                Err("sim blew up".into())
            } else if x[0] > 3.0 {
                Ok(f64::NAN)
            } else if x[1] > -1.8 {
                panic!("objective panicked (expected in this test)")
            } else {
                Ok(-sphere(x))
            }
        };
        let r = Runner::new(toy(40)).run(objective).unwrap();
        assert_eq!(r.generations, 40);
        assert!(r.failures > 0 && r.failures < r.evaluations);
        assert_eq!(
            r.failures,
            r.history.iter().map(|g| g.failures).sum::<u64>()
        );
        let best = r.best.unwrap();
        assert!(best.x[0] <= 3.0 && best.x[1] <= -1.8);

        let all_fail = Runner::new(toy(3)).run(|_: &[f64]| None).unwrap();
        assert_eq!(all_fail.failures, 30);
        assert!(all_fail.best.is_none());
        assert!(all_fail.history.iter().all(|g| g.best.is_none()));
    }

    #[test]
    fn progress_and_interrupt() {
        let flag = Arc::new(AtomicBool::new(false));
        let mut seen = Vec::new();
        let r = {
            let flag2 = flag.clone();
            let mut runner = Runner::new(toy(100))
                .with_interrupt(flag.clone())
                .with_progress(|p: &Progress| {
                    seen.push((p.generation, p.evaluations, p.best));
                    if p.generation == 5 {
                        flag2.store(true, Ordering::SeqCst);
                    }
                });
            runner.run(|x: &[f64]| -sphere(x)).unwrap()
        };
        assert_eq!(r.stop_reason, StopReason::Interrupted);
        assert_eq!(r.generations, 5);
        assert_eq!(seen.len(), 5);
        assert_eq!(seen[4].1, 50);
        assert_eq!(seen[4].2, r.best.map(|b| b.objective));
    }

    #[test]
    fn checkpoint_resume_and_errors() {
        let dir = std::env::temp_dir().join(format!("gsim-runner-test-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("toy.json");
        let full = Runner::new(toy(25)).run(|x: &[f64]| -sphere(x)).unwrap();
        let part = Runner::new(toy(25))
            .with_checkpoint(&path)
            .with_max_generations(9)
            .run(|x: &[f64]| -sphere(x))
            .unwrap();
        assert_eq!(part.generations, 9);
        let mut resumed = Runner::<Toy>::resume(&path)
            .unwrap()
            .with_limits(Limits::default());
        assert_eq!(resumed.generation(), 9);
        let rest = resumed.run(|x: &[f64]| -sphere(x)).unwrap();
        assert_eq!(rest, full);
        // No temporary files left behind.
        let names: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("toy.json")]);

        fs::write(&path, "{\"format\": 1}").unwrap();
        assert!(matches!(
            Runner::<Toy>::resume(&path),
            Err(OptimizeError::Json { .. })
        ));
        assert!(matches!(
            Runner::<Toy>::resume(dir.join("missing.json")),
            Err(OptimizeError::Io { .. })
        ));
        let bad = Runner::new(toy(3)).with_checkpoint(dir.join("no-such-dir").join("x.json"));
        assert!(matches!(bad.run_once(), Err(OptimizeError::Io { .. })));
        fs::remove_dir_all(&dir).unwrap();
    }

    /// Fails on about a third of the candidates.
    fn toy_objective(x: &[f64]) -> Option<f64> {
        ((x[0] * 1000.0) as i64 % 3 != 0).then(|| -sphere(x))
    }

    /// A checkpoint of 9 generations of the toy, with `identity`.
    fn toy_checkpoint(dir: &Path, name: &str, identity: serde_json::Value) -> PathBuf {
        let path = dir.join(name);
        Runner::new(toy(25))
            .with_checkpoint(&path)
            .with_identity(identity)
            .with_max_generations(9)
            .run(toy_objective)
            .unwrap();
        path
    }

    fn identity() -> serde_json::Value {
        serde_json::json!({
            "method": "ga",
            "function": "sphere",
            "instance": "small",
            "seed": 5,
            "controls": ["a", "b"],
            "bounds": {"lower": [0.0, 0.1], "upper": [0.3, 0.7]},
        })
    }

    #[test]
    fn error_variants_tell_the_causes_apart() {
        let dir = testing::temp_dir("runner-variants");
        let path = toy_checkpoint(&dir, "toy.json", serde_json::Value::Null);
        let original = testing::load(&path);
        let err = Runner::<Toy>::resume(dir.join("missing.json")).err().unwrap();
        assert!(matches!(err, OptimizeError::Io { .. }), "{err}");
        fs::write(&path, "not json").unwrap();
        assert!(matches!(Runner::<Toy>::resume(&path), Err(OptimizeError::Json { .. })));
        for (key, value) in [("version", serde_json::json!(2)), ("format", serde_json::json!("other"))] {
            let mut json = original.clone();
            json[key] = value;
            let err = testing::resume_json::<Toy>(&json, &path).err().unwrap();
            assert!(matches!(err, OptimizeError::Format { .. }), "{err}");
        }
        // A field of another optimiser type: the state does not parse.
        let mut json = original.clone();
        json["optimizer"]["batch"] = serde_json::json!("ten");
        let err = testing::resume_json::<Toy>(&json, &path).err().unwrap();
        assert!(matches!(err, OptimizeError::Json { .. }), "{err}");
        // Checkpoints written before identities existed still load.
        let mut json = original.clone();
        json.as_object_mut().unwrap().remove("identity").unwrap();
        let runner = testing::resume_json::<Toy>(&json, &path).unwrap();
        assert!(runner.identity().is_null());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn tampered_runner_state_is_located() {
        use serde_json::json;
        let dir = testing::temp_dir("runner-tamper");
        let path = toy_checkpoint(&dir, "toy.json", serde_json::Value::Null);
        let original = testing::load(&path);
        assert!(original["state"]["failures"].as_u64().unwrap() > 0, "the test wants failures");
        let check = |field: &str, edit: &dyn Fn(&mut serde_json::Value)| {
            testing::assert_invalid::<Toy>(&original, &dir, field, |j| edit(j));
        };
        check("state.best.objective", &|j| j["state"]["best"]["objective"] = json!("1e300"));
        check("state.best.objective", &|j| j["state"]["best"]["objective"] = json!("NaN"));
        check("state.best.x", &|j| {
            j["state"]["best"]["x"].as_array_mut().unwrap().push(json!("0.5"));
        });
        check("state.best.x[1]", &|j| j["state"]["best"]["x"][1] = json!("inf"));
        check("state.best.generation", &|j| j["state"]["best"]["generation"] = json!(10));
        check("state.best.evaluation", &|j| j["state"]["best"]["evaluation"] = json!(0));
        check("state.best", &|j| j["state"]["best"] = json!(null));
        check("state.failures", &|j| {
            j["state"]["failures"] = json!(j["state"]["evaluations"].as_u64().unwrap() + 1);
        });
        check("state.failures", &|j| j["state"]["failures"] = json!(0));
        check("state.evaluations", &|j| j["state"]["evaluations"] = json!(1000));
        check("state.history", &|j| j["state"]["generation"] = json!(8));
        check("state.history", &|j| {
            j["state"]["history"].as_array_mut().unwrap().pop();
        });
        check("state.history[3].generation", &|j| j["state"]["history"][3]["generation"] = json!(7));
        check("state.history[3].evaluations", &|j| j["state"]["history"][3]["evaluations"] = json!(1_000_000_000_000u64));
        check("state.history[3].failures", &|j| j["state"]["history"][3]["failures"] = json!(11));
        check("state.history[3].best_so_far", &|j| j["state"]["history"][3]["best_so_far"] = json!("1e300"));
        check("state.history[3].best", &|j| j["state"]["history"][3]["best"] = json!("NaN"));
        check("limits.target", &|j| j["limits"]["target"] = json!("NaN"));
        check("optimizer.centre[0]", &|j| j["optimizer"]["centre"][0] = json!("NaN"));
        check("optimizer.batch", &|j| j["optimizer"]["batch"] = json!(1_000_000_000_000u64));
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn identity_is_recorded_and_checked() {
        let dir = testing::temp_dir("runner-identity");
        let objective = toy_objective;
        let full = Runner::new(toy(25)).run(objective).unwrap();
        let path = toy_checkpoint(&dir, "toy.json", identity());

        // The same identity resumes, and ends exactly as the uninterrupted run.
        let mut resumed = Runner::<Toy>::resume_checked(&path, &identity())
            .unwrap()
            .with_limits(Limits::default());
        assert_eq!(resumed.identity(), &identity());
        assert_eq!(resumed.run(objective).unwrap(), full);
        // It keeps recording it.
        assert_eq!(testing::load(&path)["identity"], identity());

        // Every differing key is listed, and keys missing on either side.
        let path = toy_checkpoint(&dir, "toy.json", identity());
        let mut other = identity();
        other["function"] = "ellipsoid".into();
        other["bounds"]["upper"][1] = 0.8.into();
        other.as_object_mut().unwrap().remove("instance");
        other["scenario"] = "wind".into();
        let Err(OptimizeError::Mismatch { mut differences, .. }) = Runner::<Toy>::resume_checked(&path, &other) else {
            panic!("a different identity was accepted");
        };
        // (The order of the keys depends on serde_json's `preserve_order`.)
        differences.sort();
        assert_eq!(
            differences,
            vec![
                r#"bounds.upper: the checkpoint has [0.3,0.7], this run [0.3,0.8]"#.to_string(),
                r#"function: the checkpoint has "sphere", this run "ellipsoid""#.to_string(),
                r#"instance: the checkpoint has "small", this run has none"#.to_string(),
                r#"scenario: the checkpoint has none, this run "wind""#.to_string(),
            ]
        );
        let message = Runner::<Toy>::resume_checked(&path, &other).err().unwrap().to_string();
        assert!(message.contains("toy.json") && message.contains("function: the checkpoint has \"sphere\""), "{message}");

        // A checkpoint without an identity says so.
        let bare = toy_checkpoint(&dir, "bare.json", serde_json::Value::Null);
        let Err(OptimizeError::Mismatch { differences, .. }) = Runner::<Toy>::resume_checked(&bare, &identity()) else {
            panic!("a checkpoint without identity was accepted");
        };
        assert_eq!(differences.len(), 1);
        assert!(differences[0].contains("records no run identity"), "{differences:?}");
        assert!(Runner::<Toy>::resume_checked(&bare, &serde_json::Value::Null).is_ok());

        // Floats that serde_json's parser reads back one ulp off (without
        // its `float_roundtrip` feature) still match; with the feature, any
        // float does.
        let mut z = 1u64;
        let off = (0..10_000)
            .map(|_| {
                z = crate::optimize::random::splitmix64(z);
                (z >> 11) as f64 / (1u64 << 53) as f64
            })
            .find(|&x| {
                serde_json::from_str::<f64>(&serde_json::to_string(&x).unwrap()).unwrap() != x
            })
            .unwrap_or(0.1 + 0.2);
        let exact = serde_json::json!({"bound": off});
        let path = toy_checkpoint(&dir, "float.json", exact.clone());
        assert!(Runner::<Toy>::resume_checked(&path, &exact).is_ok(), "{off:?}");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn random_edits_of_a_checkpoint_never_panic() {
        let dir = testing::temp_dir("runner-fuzz");
        let path = toy_checkpoint(&dir, "toy.json", identity());
        testing::fuzz::<Toy>(&testing::load(&path), &dir, 300, 1);
        fs::remove_dir_all(&dir).unwrap();
    }

    impl Runner<'_, Toy> {
        fn run_once(mut self) -> Result<Report, OptimizeError> {
            self.run(|x: &[f64]| -sphere(x))
        }
    }
}
