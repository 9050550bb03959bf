//! Searching a golfer's controls for the largest objective (clubhead speed
//! minus penalties): the thesis's genetic algorithm (Appendix D) or CMA-ES,
//! over the controls the scenario leaves free, with checkpoints and resume.
//!
//! The search policy lives here, not in the command line: the GA's initial
//! genes (the thesis's `[0, 0.25]` s inside the bounds), CMA-ES's settings
//! (BIPOP restarts, a tolerance worth 1e-4 m/s), and a local start at given
//! controls.

use crate::study::{Setup, StudyError};
use serde::Serialize;
use serde::de::DeserializeOwned;
use sim_runtime::drive::DriveOptions;
use sim_runtime::optimize::{
    Bounds, Cmaes, CmaesConfig, GaConfig, GeneticAlgorithm, OptimizeError, Optimizer, Progress, Report, RestartRegime, Runner, StopReason,
};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// The search methods.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SearchMethod {
    /// The thesis's genetic algorithm (Appendix D): 200 × 2000.
    Ga,
    /// CMA-ES with bounds and BIPOP restarts.
    #[default]
    Cmaes,
}

impl SearchMethod {
    /// Its name on the command line and in OPT JSON.
    pub fn name(self) -> &'static str {
        match self {
            SearchMethod::Ga => "ga",
            SearchMethod::Cmaes => "cmaes",
        }
    }

    /// Evaluations when no budget is given: the thesis's full protocol for
    /// the GA; for CMA-ES enough restarts to settle on golfer6.
    pub fn default_budget(self) -> u64 {
        match self {
            SearchMethod::Ga => 200 * 2000,
            SearchMethod::Cmaes => 20_000,
        }
    }
}

/// Initial CMA-ES step, as a fraction of each control's range, of a search
/// started at given controls: small enough to stay in their basin.
pub const START_SIGMA: f64 = 0.05;

/// How one search runs.
#[derive(Clone, Debug, Default)]
pub struct SearchConfig {
    /// Method.
    pub method: SearchMethod,
    /// Seed of every random draw: same seed, same result, whatever the thread count.
    pub seed: u64,
    /// Simulations at most (default [`SearchMethod::default_budget`]; a
    /// resumed run keeps its own unless given one).
    pub budget: Option<u64>,
    /// Written after every generation.
    pub checkpoint: Option<PathBuf>,
    /// Continue the run in `checkpoint` instead of starting afresh.
    pub resume: bool,
    /// Start CMA-ES at these (full) controls with a step of [`START_SIGMA`]
    /// of each range: a local refinement; restarts still sample the box.
    pub start: Option<Vec<f64>>,
    /// On resume, continue with the checkpoint's seed whatever `seed` says
    /// (a command line's `--resume` without `--seed`); otherwise a resume
    /// with another seed is refused.
    pub seed_from_checkpoint: bool,
    /// Raised (by a SIGINT handler) to stop after the generation in hand,
    /// its checkpoint written: the report's stop reason is then
    /// [`StopReason::Interrupted`](sim_runtime::optimize::StopReason::Interrupted).
    pub interrupt: Option<Arc<AtomicBool>>,
}

/// The best controls found and what they score (with a start, the start's
/// when the search found nothing better).
#[derive(Clone, Debug)]
pub struct Found {
    /// The whole control vector (fixed controls included).
    pub controls: Vec<f64>,
    /// Their objective.
    pub objective: f64,
    /// Their clubhead speed (m/s).
    pub speed: f64,
    /// Simulations run.
    pub evaluations: u64,
    /// The seed of the run (a resumed run's own).
    pub seed: u64,
    /// The optimiser's report (history, stop reason).
    pub report: Report,
}

/// Searches the controls of `setup`; `progress` hears after every generation.
pub fn search(setup: &Setup, config: &SearchConfig, progress: Option<&mut dyn FnMut(&Progress)>) -> Result<Found, StudyError> {
    let info = setup.info();
    let objective = setup.objective()?;
    // The optimisers see the free controls only; every simulation gets them
    // expanded with the fixed ones.
    let space = setup.scenario.search_space(info).map_err(|source| StudyError::Controls { origin: "the scenario".into(), source })?;
    let (lo, hi) = space.bounds();
    let bounds = Bounds::new(lo.to_vec(), hi.to_vec()).map_err(|e| StudyError::Search(format!("control bounds: {e}")))?;
    if config.start.is_some() && config.method == SearchMethod::Ga {
        return Err(StudyError::Search("a start works with CMA-ES (the thesis's GA draws its initial genes)".into()));
    }
    if config.start.is_some() && config.resume {
        return Err(StudyError::Search("a start and a resume exclude each other: a resumed run continues from its checkpoint".into()));
    }
    if let Some(x) = &config.start {
        space.check_start(x).map_err(|source| StudyError::Controls { origin: "the start".into(), source })?;
    }
    if config.budget == Some(0) {
        return Err(StudyError::Search("a budget of 0 simulations runs no search: give a budget of at least 1".into()));
    }
    let start = config.start.as_ref().map(|x| space.restrict(x));
    let seed = config.seed;
    let ga = || {
        let mut c = GaConfig::thesis(space.dimension());
        // The thesis's initial genes, [0, 0.25] s, inside the bounds.
        c.init_lower = lo.iter().map(|l| l.max(0.0)).collect();
        c.init_upper = hi.iter().zip(&c.init_lower).map(|(h, l)| h.min(0.25).max(*l)).collect();
        c.bounds = Some(bounds.clone());
        GeneticAlgorithm::new(c, seed).map_err(|e| StudyError::Search(e.to_string()))
    };
    let cmaes = || {
        let mut c = CmaesConfig::in_bounds(bounds.clone()).map_err(|e| StudyError::Search(e.to_string()))?;
        if let Some(x0) = &start {
            // Inside the bounds: `check_start` refused anything else.
            c.mean = x0.clone();
            c.sigma = lo.iter().zip(hi).map(|(l, h)| START_SIGMA * (h - l)).collect();
            c.tol_x = 1e-11 * c.sigma.iter().copied().fold(0.0, f64::max);
        }
        // Clubhead speeds are worth 1e-4 m/s, not 1e-12.
        c.tol_fun = 1e-4;
        // The best swings lie in narrow basins that large populations miss
        // (IPOP alone: 3 of 8 seeds stuck 0.2 m/s low on medium/regular).
        c.restart_regime = RestartRegime::Bipop;
        Cmaes::new(c, seed).map_err(|e| StudyError::Search(e.to_string()))
    };
    let score = |c: &[f64]| objective.evaluate(&space.expand(c), &DriveOptions::default()).ok().map(|e| e.objective);
    let identity = run_identity(setup, config, &space);
    let (report, seed) = match config.method {
        SearchMethod::Ga => run(ga, config, &identity, &score, progress)?,
        SearchMethod::Cmaes => run(cmaes, config, &identity, &score, progress)?,
    };
    if report.evaluations == 0 {
        return Err(StudyError::Search(match report.stop_reason {
            StopReason::MaxEvaluations => format!(
                "the budget ({} simulations) does not cover one generation of the search: give a larger budget",
                config.budget.map_or_else(|| "the resumed run's".to_string(), |b| b.to_string())
            ),
            StopReason::Interrupted => "interrupted before any simulation ended".to_string(),
            ref other => format!("the search stopped before any simulation ({other:?})"),
        }));
    }
    let best = report.best.clone().ok_or_else(|| StudyError::Search(format!("every simulation of the search failed ({} of {})", report.failures, report.evaluations)))?;
    let mut controls = space.expand(&best.x);
    let mut e = objective
        .evaluate(&controls, &DriveOptions::default())
        .map_err(|e| StudyError::Search(format!("the best controls no longer simulate: {e}")))?;
    // A refinement never ends below where it started: the start competes
    // with what the search found (re-evaluated, like the best, uncounted).
    if let Some(x0) = &start {
        let from = space.expand(x0);
        if let Ok(e0) = objective.evaluate(&from, &DriveOptions::default()) {
            if e0.objective > e.objective {
                (controls, e) = (from, e0);
            }
        }
    }
    Ok(Found { controls, objective: e.objective, speed: e.speed, evaluations: report.evaluations, seed, report })
}

/// What a search optimises, recorded in its checkpoints so that a resume
/// with other options (another golfer, club, method, seed, an edited model
/// or scenario) is refused instead of continuing a different search.
fn run_identity(setup: &Setup, config: &SearchConfig, space: &sim_runtime::controls::SearchSpace) -> serde_json::Value {
    let names = sim_runtime::controls::control_names(setup.info());
    let (lo, hi) = space.bounds();
    let free: Vec<&String> = names.iter().filter(|n| space.is_free(n)).collect();
    let scenario = serde_json::to_string(&*setup.scenario).expect("a scenario serializes");
    let initial = setup.initial.as_ref().map(|y| y.iter().map(|v| format!("{v:e}")).collect::<Vec<_>>().join(","));
    serde_json::json!({
        "method": config.method.name(),
        "seed": config.seed,
        "golfer": setup.golfer,
        "club": setup.club,
        "model_hash": format!("{:016x}", setup.model.source_hash),
        "scenario_hash": format!("{:016x}", fnv1a(scenario.as_bytes())),
        "initial_state_hash": initial.map(|s| format!("{:016x}", fnv1a(s.as_bytes()))),
        "free_controls": free,
        "lower": lo,
        "upper": hi,
    })
}

/// FNV-1a, 64 bits: a hash that, unlike std's, is the same on every build.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// Runs one optimiser type to its budget, from scratch or from a checkpoint.
fn run<O>(
    fresh: impl FnOnce() -> Result<O, StudyError>,
    config: &SearchConfig,
    identity: &serde_json::Value,
    score: &(dyn Fn(&[f64]) -> Option<f64> + Sync),
    progress: Option<&mut dyn FnMut(&Progress)>,
) -> Result<(Report, u64), StudyError>
where
    O: Optimizer + Serialize + DeserializeOwned + Seeded,
{
    let mut runner: Runner<'_, O> = if config.resume {
        let path: &Path = config.checkpoint.as_deref().ok_or_else(|| StudyError::Search("a resume needs the checkpoint of the run".into()))?;
        let fail = |e: OptimizeError| StudyError::Search(resume_error(&e, config.method));
        let runner = Runner::<O>::resume(path).map_err(fail)?;
        let mut expected = identity.clone();
        if config.seed_from_checkpoint
            && let (Some(seed), Some(e)) = (runner.identity().get("seed").cloned(), expected.as_object_mut())
        {
            e.insert("seed".into(), seed);
        }
        runner.check_identity(&expected).map_err(fail)?
    } else {
        let mut r = Runner::new(fresh()?).with_identity(identity.clone());
        if let Some(p) = &config.checkpoint {
            r = r.with_checkpoint(p);
        }
        r
    };
    // A resumed run keeps its budget unless given a new one.
    match (config.budget, config.resume) {
        (Some(n), _) => runner = runner.with_max_evaluations(n),
        (None, false) => runner = runner.with_max_evaluations(config.method.default_budget()),
        (None, true) => {}
    }
    if let Some(p) = progress {
        runner = runner.with_progress(p);
    }
    if let Some(flag) = &config.interrupt {
        runner = runner.with_interrupt(flag.clone());
    }
    let seed = runner.optimizer().seed();
    let report = runner.run(|c: &[f64]| score(c)).map_err(|e| StudyError::Search(e.to_string()))?;
    Ok((report, seed))
}

/// Why a run cannot be resumed, with the hint that fits the failure.
fn resume_error(e: &OptimizeError, method: SearchMethod) -> String {
    let hint = match e {
        OptimizeError::Json { .. } => format!(
            " (it is not a checkpoint of a {} search: was the run started with another --method?)",
            method.name()
        ),
        OptimizeError::Mismatch { .. } => " (resume with the options the run was started with, or start afresh with --force)".to_string(),
        OptimizeError::Invalid { .. } | OptimizeError::Format { .. } => " (the file was edited or damaged; start afresh with --force)".to_string(),
        OptimizeError::Io { .. } => String::new(),
    };
    format!("cannot resume: {e}{hint}")
}

/// Optimisers that say their seed.
trait Seeded {
    fn seed(&self) -> u64;
}

impl Seeded for GeneticAlgorithm {
    fn seed(&self) -> u64 {
        GeneticAlgorithm::seed(self)
    }
}

impl Seeded for Cmaes {
    fn seed(&self) -> u64 {
        Cmaes::seed(self)
    }
}

/// OPT JSON (CONTRACT.md) of a finished search.
pub fn opt_json(setup: &Setup, method: SearchMethod, found: &Found, wall_s: f64) -> serde_json::Value {
    serde_json::json!({
        "method": method.name(),
        "seed": found.seed,
        "evaluations": found.evaluations,
        "wall_s": wall_s,
        "objective": found.objective,
        "clubhead_speed": found.speed,
        "controls": setup.controls_json(&found.controls),
        "golfer": setup.golfer,
        "club": setup.club,
    })
}

/// The files a search writes into its folder.
pub const RUN_OUTPUTS: [&str; 5] = ["checkpoint.json", "controls.json", "history.csv", "history.png", "history.svg"];

/// Prepares the folder of a search before it starts: the folder exists,
/// this process alone holds it (the lock lives as long as the returned
/// value), every output can be written there, and it holds no earlier run's
/// results unless they are continued (`resume`: its checkpoint must exist)
/// or replaced (`force`).
pub fn prepare_run_dir(dir: &Path, resume: bool, force: bool) -> Result<sim_runtime::files::FolderLock, StudyError> {
    std::fs::create_dir_all(dir).map_err(|e| StudyError::io("create", dir, e))?;
    let lock = sim_runtime::files::FolderLock::acquire(dir).map_err(StudyError::Search)?;
    let checkpoint = dir.join("checkpoint.json");
    if resume {
        if !checkpoint.exists() {
            return Err(StudyError::Search(format!(
                "nothing to resume: {} does not exist (a run started with --out {} writes it after its first generation)",
                checkpoint.display(),
                dir.display()
            )));
        }
    } else if !force {
        let earlier: Vec<&str> = RUN_OUTPUTS.iter().copied().filter(|n| dir.join(n).exists()).collect();
        if !earlier.is_empty() {
            return Err(StudyError::Search(format!(
                "{} holds an earlier run ({}): continue it with --resume, replace it with --force, or choose another --out",
                dir.display(),
                earlier.join(", ")
            )));
        }
    }
    sim_runtime::files::check_writable(dir, &RUN_OUTPUTS).map_err(|e| StudyError::io("write into", dir, e))?;
    Ok(lock)
}

/// Writes a search's results into `dir`: `controls.json` (OPT JSON), the
/// history (`history.csv`) and its plot (`history.png`, `history.svg`).
pub fn write_outputs(dir: &Path, opt: &serde_json::Value, report: &Report) -> Result<(), StudyError> {
    let path = dir.join("controls.json");
    sim_runtime::files::write_atomic(&path, (serde_json::to_string_pretty(opt).expect("serializes") + "\n").as_bytes())
        .map_err(|e| StudyError::io("write", &path, e))?;
    let path = dir.join("history.csv");
    let mut text = String::from("generation,evaluations,failures,best,best_so_far\n");
    let cell = |v: Option<f64>| v.map_or_else(String::new, |v| format!("{v}"));
    for h in &report.history {
        text.push_str(&format!("{},{},{},{},{}\n", h.generation, h.evaluations, h.failures, cell(h.best), cell(h.best_so_far)));
    }
    sim_runtime::files::write_atomic(&path, text.as_bytes()).map_err(|e| StudyError::io("write", &path, e))?;
    let series = |f: fn(&sim_runtime::optimize::GenerationRecord) -> Option<f64>| -> Vec<(f64, f64)> {
        report.history.iter().filter_map(|h| f(h).filter(|v| v.is_finite()).map(|v| (h.evaluations as f64, v))).collect()
    };
    crate::report::write_line_plot(
        dir,
        "history",
        "Best objective",
        "evaluations",
        "objective (m/s)",
        vec![("best so far".into(), series(|h| h.best_so_far)), ("best of the generation".into(), series(|h| h.best))],
    )
    .map_err(|e| StudyError::io("write", dir, e))
}
