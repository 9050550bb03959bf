//! `gsim optimize`: searches the muscle controls of one golfer and club for
//! the largest objective (clubhead speed minus penalties) with the thesis's
//! genetic algorithm or CMA-ES; progress on stderr, checkpoint and results in
//! `--out DIR`, OPT JSON with `--json`.

use crate::Reported;
use crate::swing::{Setup, controls, setup};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::{Map, Value, json};
use sim_runtime::objective::Objective;
use sim_runtime::optimize::{Bounds, Cmaes, CmaesConfig, GaConfig, GeneticAlgorithm, Optimizer, Report, RestartRegime, Runner};
use sim_runtime::scenario::{SearchSpace, control_names};
use sim_runtime::swing::{Swing, SwingOptions};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The search methods.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum SearchMethod {
    /// The thesis's genetic algorithm (Appendix D): 200 × 2000.
    Ga,
    /// CMA-ES with bounds and BIPOP restarts.
    Cmaes,
}

impl SearchMethod {
    pub(crate) fn name(self) -> &'static str {
        match self {
            SearchMethod::Ga => "ga",
            SearchMethod::Cmaes => "cmaes",
        }
    }

    /// Evaluations when `--budget` is not given: the thesis's full protocol
    /// for the GA; for CMA-ES enough restarts to settle on golfer6.
    fn default_budget(self) -> u64 {
        match self {
            SearchMethod::Ga => 200 * 2000,
            SearchMethod::Cmaes => 20_000,
        }
    }
}

/// Initial CMA-ES step, as a fraction of each control's range, of a search
/// started at given controls: small enough to stay in their basin.
const START_SIGMA: f64 = 0.05;

/// What `optimize` was asked to do.
pub(crate) struct Request<'a> {
    pub(crate) who: crate::swing::Pick<'a>,
    pub(crate) method: SearchMethod,
    pub(crate) seed: u64,
    pub(crate) budget: Option<u64>,
    pub(crate) out: Option<&'a Path>,
    pub(crate) resume: bool,
    /// Controls to start CMA-ES from (a control object or OPT JSON).
    pub(crate) start: Option<&'a Path>,
    pub(crate) json: bool,
}

/// The best controls found and what they score.
pub(crate) struct Found {
    pub(crate) controls: Vec<f64>,
    pub(crate) objective: f64,
    pub(crate) speed: f64,
    pub(crate) evaluations: u64,
    pub(crate) seed: u64,
    pub(crate) report: Report,
}

/// Runs `gsim optimize`.
pub(crate) fn run(r: &Request<'_>) -> Result<(), Reported> {
    let start = Instant::now();
    let s = setup(r.who)?;
    let checkpoint = match (r.out, r.resume) {
        (Some(dir), _) => {
            std::fs::create_dir_all(dir).map_err(|e| Reported(format!("error: cannot create {}: {e}", dir.display())))?;
            Some(dir.join("checkpoint.json"))
        }
        (None, true) => return Err(Reported("error: --resume needs --out DIR, the folder of the run to resume".into())),
        (None, false) => None,
    };
    let start_at = match (r.start, r.method, r.resume) {
        (None, _, _) => None,
        (Some(_), SearchMethod::Ga, _) => {
            return Err(Reported("error: --start works with --method cmaes (the thesis's GA draws its initial genes)".into()));
        }
        (Some(_), _, true) => return Err(Reported("error: --start and --resume exclude each other: a resumed run continues from its checkpoint".into())),
        (Some(file), SearchMethod::Cmaes, false) => Some(controls(&s, Some(file))?),
    };
    let found = search(&s, r.method, r.seed, r.budget, checkpoint.as_deref(), r.resume, start_at.as_deref(), true)?;
    let wall_s = start.elapsed().as_secs_f64();
    let info = s.system.info();
    let names = control_names(info);
    let controls: Map<String, Value> = names.iter().zip(&found.controls).map(|(n, v)| (n.clone(), json!(v))).collect();
    let opt = json!({
        "method": r.method.name(),
        "seed": found.seed,
        "evaluations": found.evaluations,
        "wall_s": wall_s,
        "objective": found.objective,
        "clubhead_speed": found.speed,
        "controls": controls,
        "golfer": s.golfer,
        "club": s.club,
    });
    if let Some(dir) = r.out {
        write_outputs(dir, &opt, &found.report)?;
    }
    if r.json {
        println!("{}", serde_json::to_string_pretty(&opt).expect("serializes"));
    } else {
        println!(
            "golfer {} with club {}: objective {:.3} (clubhead speed {:.3} m/s) after {} evaluations in {:.1} s ({}, seed {})",
            s.golfer,
            s.club,
            found.objective,
            found.speed,
            found.evaluations,
            wall_s,
            r.method.name(),
            found.seed
        );
        for (n, v) in names.iter().zip(&found.controls) {
            println!("  {n:20} {v:.5} s");
        }
        if let Some(dir) = r.out {
            println!("  wrote {}/controls.json, history.csv, history.png/svg; checkpoint {}", dir.display(), dir.join("checkpoint.json").display());
        }
    }
    Ok(())
}

/// Searches the controls of a golfer and club; `checkpoint` is written after
/// every generation, and read first with `resume`. `start` puts the first
/// CMA-ES run at those controls with a step of [`START_SIGMA`] of each
/// range, a local refinement; restarts still sample the whole box.
#[allow(clippy::too_many_arguments)]
pub(crate) fn search(
    s: &Setup,
    method: SearchMethod,
    seed: u64,
    budget: Option<u64>,
    checkpoint: Option<&Path>,
    resume: bool,
    start: Option<&[f64]>,
    progress: bool,
) -> Result<Found, Reported> {
    let info = s.system.info();
    let swing = Swing::new(s.system, &s.scenario, s.constants.clone()).map_err(|e| Reported(format!("error: {e}")))?;
    let objective = Objective::new(swing, &s.scenario).map_err(|e| Reported(format!("error: {e}")))?;
    // The optimisers see the free controls only; every simulation gets them
    // expanded with the fixed ones.
    let space = SearchSpace::new(info, &s.scenario).map_err(|e| Reported(format!("error: {e}")))?;
    let (lo, hi) = space.bounds();
    let bounds = Bounds::new(lo.to_vec(), hi.to_vec()).map_err(|e| Reported(format!("error: control bounds: {e}")))?;
    let start = start.map(|x| space.restrict(x));
    let ga = || {
        let mut c = GaConfig::thesis(space.dimension());
        // The thesis's initial genes, [0, 0.25] s, inside the bounds.
        c.init_lower = lo.iter().map(|l| l.max(0.0)).collect();
        c.init_upper = hi.iter().zip(&c.init_lower).map(|(h, l)| h.min(0.25).max(*l)).collect();
        c.bounds = Some(bounds.clone());
        GeneticAlgorithm::new(c, seed).map_err(|e| Reported(format!("error: {e}")))
    };
    let cmaes = || {
        let mut c = CmaesConfig::in_bounds(bounds.clone()).map_err(|e| Reported(format!("error: {e}")))?;
        if let Some(x0) = &start {
            c.mean = x0.iter().zip(lo.iter().zip(hi)).map(|(x, (l, h))| x.clamp(*l, *h)).collect();
            c.sigma = lo.iter().zip(hi).map(|(l, h)| START_SIGMA * (h - l)).collect();
            c.tol_x = 1e-11 * c.sigma.iter().copied().fold(0.0, f64::max);
        }
        // Clubhead speeds are worth 1e-4 m/s, not 1e-12.
        c.tol_fun = 1e-4;
        // The best swings lie in narrow basins that large populations miss
        // (IPOP alone: 3 of 8 seeds stuck 0.2 m/s low on medium/regular).
        c.restart_regime = RestartRegime::Bipop;
        Cmaes::new(c, seed).map_err(|e| Reported(format!("error: {e}")))
    };
    let score = |c: &[f64]| objective.evaluate(&space.expand(c), &SwingOptions::default()).ok().map(|e| e.objective);
    let bar = progress.then(|| {
        let b = ProgressBar::new(0);
        b.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} evaluations, best {msg} ({eta} left)")
                .expect("valid template")
                .progress_chars("=> "),
        );
        b
    });
    let report = match method {
        SearchMethod::Ga => drive(ga, checkpoint, resume, budget, method.default_budget(), &bar, &score)?,
        SearchMethod::Cmaes => drive(cmaes, checkpoint, resume, budget, method.default_budget(), &bar, &score)?,
    };
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let (report, seed) = report;
    let best = report.best.clone().ok_or_else(|| Reported("error: every simulation of the search failed".into()))?;
    let controls = space.expand(&best.x);
    let e = objective.evaluate(&controls, &SwingOptions::default()).map_err(|e| Reported(format!("error: the best controls no longer simulate: {e}")))?;
    Ok(Found { controls, objective: e.objective, speed: e.speed, evaluations: report.evaluations, seed, report })
}

/// Runs one optimiser type to its budget, from scratch or from a checkpoint.
fn drive<O>(
    fresh: impl FnOnce() -> Result<O, Reported>,
    checkpoint: Option<&Path>,
    resume: bool,
    budget: Option<u64>,
    default_budget: u64,
    bar: &Option<ProgressBar>,
    score: &(dyn Fn(&[f64]) -> Option<f64> + Sync),
) -> Result<(Report, u64), Reported>
where
    O: Optimizer + Serialize + DeserializeOwned + Seeded,
{
    let mut runner: Runner<'_, O> = if resume {
        let path: PathBuf = checkpoint.expect("resume has a checkpoint").to_path_buf();
        Runner::resume(&path).map_err(|e| {
            Reported(format!("error: cannot resume: {e} (was the run started with the same --method?)"))
        })?
    } else {
        let mut r = Runner::new(fresh()?);
        if let Some(p) = checkpoint {
            r = r.with_checkpoint(p);
        }
        r
    };
    // A resumed run keeps its budget unless given a new one.
    match (budget, resume) {
        (Some(n), _) => runner = runner.with_max_evaluations(n),
        (None, false) => runner = runner.with_max_evaluations(default_budget),
        (None, true) => {}
    }
    if let Some(b) = bar {
        b.set_length(runner.limits().max_evaluations.unwrap_or(default_budget));
        b.set_position(runner.evaluations());
        let b = b.clone();
        runner = runner.with_progress(move |p| {
            b.set_position(p.evaluations);
            if let Some(best) = p.best {
                b.set_message(format!("{best:.3}"));
            }
        });
    }
    let seed = runner.optimizer().seed();
    let report = runner.run(|c: &[f64]| score(c)).map_err(|e| Reported(format!("error: {e}")))?;
    Ok((report, seed))
}

/// Optimisers that say their seed.
pub(crate) trait Seeded {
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

fn write_outputs(dir: &Path, opt: &Value, report: &Report) -> Result<(), Reported> {
    let path = dir.join("controls.json");
    std::fs::write(&path, serde_json::to_string_pretty(opt).expect("serializes") + "\n")
        .map_err(|e| Reported(format!("error: cannot write {}: {e}", path.display())))?;
    let path = dir.join("history.csv");
    let mut text = String::from("generation,evaluations,failures,best,best_so_far\n");
    let cell = |v: Option<f64>| v.map_or_else(String::new, |v| format!("{v}"));
    for h in &report.history {
        text.push_str(&format!("{},{},{},{},{}\n", h.generation, h.evaluations, h.failures, cell(h.best), cell(h.best_so_far)));
    }
    std::fs::write(&path, text).map_err(|e| Reported(format!("error: cannot write {}: {e}", path.display())))?;
    let series = |f: fn(&sim_runtime::optimize::GenerationRecord) -> Option<f64>| -> Vec<(f64, f64)> {
        report.history.iter().filter_map(|h| f(h).filter(|v| v.is_finite()).map(|v| (h.evaluations as f64, v))).collect()
    };
    sim_runtime::report::write_line_plot(
        dir,
        "history",
        "Best objective",
        "evaluations",
        "objective (m/s)",
        vec![("best so far".into(), series(|h| h.best_so_far)), ("best of the generation".into(), series(|h| h.best))],
    )
    .map_err(|e| Reported(format!("error: {e}")))
}
