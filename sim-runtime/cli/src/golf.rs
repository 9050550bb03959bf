//! `gsim swing`, `optimize`, `calibrate` and `reproduce`: shells over
//! `gsim-golf` that print what it computes (summaries, JSON, progress).

use crate::{BackendArg, Reported, ScenarioArg, Search, Who};
use gsim_golf::search::{SearchConfig, opt_json, prepare_run_dir, search, write_outputs};
use gsim_golf::{Setup, Simulated, StudyError};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{Map, Value, json};
use sim_runtime::controls::control_names;
use sim_runtime::drive::Method;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Writes `value` as pretty JSON into `dir/name`.
fn write_json(dir: &Path, name: &str, value: &Value) -> Result<(), Reported> {
    let path = dir.join(name);
    sim_runtime::files::write_atomic(&path, (serde_json::to_string_pretty(value).expect("serializes") + "\n").as_bytes())
        .map_err(|e| Reported::from(StudyError::io("write", &path, e)))
}

/// Runs `gsim swing`.
pub(crate) fn swing(who: &Who, controls_file: Option<&Path>, out: Option<&Path>, json: bool, thesis: bool) -> Result<(), Reported> {
    let s = who.setup()?;
    let controls = match controls_file {
        Some(f) => s.controls_from_file(f)?,
        None => s.shipped_controls()?,
    };
    let method = if thesis { Method::THESIS } else { Method::DEFAULT };
    let sim = s.simulate(&controls, method)?;
    let sj = s.swing_json(&sim);
    if let Some(dir) = out {
        std::fs::create_dir_all(dir).map_err(|e| Reported::from(StudyError::io("create", dir, e)))?;
        let info = s.info();
        sim_runtime::record::write_csv(&dir.join("swing.csv"), info, &sim.rows).map_err(|e| Reported(format!("error: {e}")))?;
        gsim_golf::report::write_plots(dir, info, &s.scenario, &sim.rows).map_err(|e| Reported(format!("error: {e}")))?;
        write_json(dir, "swing.json", &sj)?;
        write_json(dir, "controls.json", &json!({ "controls": s.controls_json(&controls) }))?;
    }
    if json {
        outln!("{}", serde_json::to_string_pretty(&sj).expect("serializes"));
    } else {
        print_summary(&s, &sim, out)?;
    }
    Ok(())
}

fn print_summary(s: &Setup, sim: &Simulated, out: Option<&Path>) -> Result<(), Reported> {
    let (m, e) = (&sim.metrics, &sim.eval);
    outln!("golfer {} with club {}: impact at {:.4} s ({})", s.golfer, s.club, m.impact_time, s.model.backend.name());
    outln!("  clubhead speed      {:8.2} m/s   (objective {:.2}, penalty {:.3})", m.clubhead_speed, e.objective, e.penalty);
    for (p, v) in s.scenario.penalties.iter().zip(&e.parts).filter(|(_, v)| **v != 0.0) {
        outln!("    penalty {:20} {v:.3}", p.name);
    }
    // A value to `digits`, or a dash for a metric the scenario does not measure.
    let f = |v: Option<f64>, digits: usize| v.map_or_else(|| "—".to_string(), |v| format!("{v:.digits$}"));
    if m.kick_velocity.is_some() {
        outln!("  kick velocity       {:>8} m/s   (max {})", f(m.kick_velocity, 2), f(m.max_kick_velocity, 2));
    }
    if m.lead_cm.is_some() {
        outln!("  lead                {:>8} cm    (max {}, max lag {})", f(m.lead_cm, 2), f(m.max_lead_cm, 2), f(m.max_lag_cm, 2));
    }
    if m.toe_down_cm.is_some() {
        outln!(
            "  toe-up/down         {:>8} cm    (max toe-down {}; max toe-up {} at {} s)",
            f(m.toe_down_cm, 2),
            f(m.max_toe_down_cm, 2),
            f(m.max_toe_up_cm, 2),
            f(m.time_to_max_toe_up, 3)
        );
    }
    if m.dynamic_loft_deg.is_some() || m.dynamic_close_deg.is_some() {
        outln!("  dynamic loft        {:>8} deg   dynamic close {} deg", f(m.dynamic_loft_deg, 2), f(m.dynamic_close_deg, 2));
    }
    if m.face_elevation_deg.is_some() || m.miss_distance_cm.is_some() {
        outln!(
            "  face                {:>8} deg elevation, {} deg closed; miss {} cm",
            f(m.face_elevation_deg, 2),
            f(m.face_deviation_deg, 2),
            f(m.miss_distance_cm, 2)
        );
    }
    if m.swing_plane_deg.is_some() {
        outln!("  swing plane         {:>8} deg at impact (max {} at {} s)", f(m.swing_plane_deg, 1), f(m.max_swing_plane_deg, 1), f(m.time_to_max_swing_plane, 3));
    }
    if m.radial_force.is_some() {
        outln!("  radial grip force   {:>8} N at impact (max {} at {} s)", f(m.radial_force, 1), f(m.max_radial_force, 1), f(m.time_to_max_radial_force, 3));
    }
    let phases: Vec<String> = m.phases.iter().map(|(v, t)| format!("{v}@{t:.3}")).collect();
    outln!("  variants            {}", phases.join(" -> "));
    let energy = m.energy_check.map_or_else(String::new, |e| format!(", energy check {e:.1e}"));
    outln!("  integration         {} steps, {} rhs evaluations{energy}", m.steps, m.rhs_evals);
    if !s.info().constraints.is_empty() {
        outln!("  constraints         largest residual {:.1e} over the swing", m.constraint_residual);
    }
    if let Some(d) = out {
        outln!("  wrote {}/swing.csv, swing.json, controls.json and plots", d.display());
    }
    Ok(())
}

/// A progress bar on stderr for a search with a budget.
fn bar() -> ProgressBar {
    let b = ProgressBar::new(0);
    b.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} evaluations, best {msg} ({eta} left)")
            .expect("valid template")
            .progress_chars("=> "),
    );
    b
}

/// Where `gsim optimize` writes, and whether it continues or replaces what is there.
pub(crate) struct OptimizeOutput<'a> {
    /// `--out`.
    pub(crate) dir: Option<&'a Path>,
    /// `--resume`.
    pub(crate) resume: bool,
    /// `--force`.
    pub(crate) force: bool,
}

/// Prepares `--out` before any search (see [`prepare_run_dir`]).
fn prepare_out(out: &OptimizeOutput<'_>) -> Result<Option<sim_runtime::files::FolderLock>, Reported> {
    match out.dir {
        Some(dir) => Ok(Some(prepare_run_dir(dir, out.resume, out.force)?)),
        None if out.resume => Err(Reported("error: --resume needs --out DIR, the folder of the run to resume".into())),
        None => Ok(None),
    }
}

/// The first Ctrl-C raises the flag (the search ends after the generation in
/// hand, its checkpoint written); a second one ends the process at once.
fn interrupt_on_sigint() -> Option<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    let installed = ctrlc::set_handler(move || {
        if f.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        errln!("\ninterrupted: finishing the generation in hand and writing the checkpoint (Ctrl-C again to stop at once)");
    });
    installed.ok().map(|()| flag)
}

/// The command line that continues an interrupted run.
fn resume_command() -> String {
    resume_command_of(std::env::args())
}

/// [`resume_command`] of the arguments `args`.
pub(crate) fn resume_command_of(args: impl Iterator<Item = String>) -> String {
    let mut args: Vec<String> = args.filter(|a| a != "--force").collect();
    if !args.iter().any(|a| a == "--resume") {
        args.push("--resume".into());
    }
    if let Some(first) = args.first_mut() {
        *first = "gsim".into();
    }
    args.join(" ")
}

/// Runs `gsim optimize`.
pub(crate) fn optimize(who: &Who, search_args: &Search, out: &OptimizeOutput<'_>, start: Option<&Path>, json: bool) -> Result<(), Reported> {
    let t0 = Instant::now();
    let s = who.setup()?;
    let mut config: SearchConfig = search_args.config();
    if start.is_some() && config.method != gsim_golf::search::SearchMethod::Cmaes {
        return Err(Reported("error: --start works with --method cmaes (the thesis's GA draws its initial genes)".into()));
    }
    if start.is_some() && out.resume {
        return Err(Reported("error: --start and --resume exclude each other: a resumed run continues from its checkpoint".into()));
    }
    if let Some(file) = start {
        config.start = Some(s.controls_from_file(file)?);
    }
    let _lock = prepare_out(out)?;
    config.checkpoint = out.dir.map(|d| d.join("checkpoint.json"));
    config.resume = out.resume;
    config.interrupt = interrupt_on_sigint();
    let b = bar();
    let mut progress = |p: &sim_runtime::optimize::Progress| {
        if let Some(n) = p.max_evaluations {
            b.set_length(n);
        }
        b.set_position(p.evaluations);
        if let Some(best) = p.best {
            b.set_message(format!("{best:.3}"));
        }
    };
    let found = search(&s, &config, Some(&mut progress))?;
    b.finish_and_clear();
    if found.report.stop_reason == sim_runtime::optimize::StopReason::Interrupted {
        let r = &found.report;
        let best = r.best.as_ref().map_or_else(String::new, |b| format!("; best objective so far {:.3}", b.objective));
        match out.dir {
            Some(dir) => errln!(
                "interrupted after generation {} ({} evaluations{best}); checkpoint {}\ncontinue with: {}",
                r.generations,
                r.evaluations,
                dir.join("checkpoint.json").display(),
                resume_command()
            ),
            None => errln!("interrupted after generation {} ({} evaluations{best}); without --out there is no checkpoint to resume", r.generations, r.evaluations),
        }
        return Err(Reported(crate::INTERRUPTED.into()));
    }
    let wall_s = t0.elapsed().as_secs_f64();
    let opt = opt_json(&s, config.method, &found, wall_s);
    if let Some(dir) = out.dir {
        write_outputs(dir, &opt, &found.report)?;
    }
    if json {
        outln!("{}", serde_json::to_string_pretty(&opt).expect("serializes"));
    } else {
        outln!(
            "golfer {} with club {}: objective {:.3} (clubhead speed {:.3} m/s) after {} evaluations in {:.1} s ({}, seed {}, {})",
            s.golfer,
            s.club,
            found.objective,
            found.speed,
            found.evaluations,
            wall_s,
            config.method.name(),
            found.seed,
            s.model.backend.name()
        );
        for (n, v) in control_names(s.info()).iter().zip(&found.controls) {
            outln!("  {n:20} {v:.5} s");
        }
        if let Some(dir) = out.dir {
            outln!("  wrote {}/controls.json, history.csv, history.png/svg; checkpoint {}", dir.display(), dir.join("checkpoint.json").display());
        }
    }
    Ok(())
}

/// Runs `gsim calibrate`.
pub(crate) fn calibrate(scenario: &ScenarioArg, search_args: &Search, from_shipped: bool, json: bool) -> Result<(), Reported> {
    let study = scenario.study()?;
    let sc = search_args.config();
    let config = gsim_golf::calibrate::CalibrateConfig { method: sc.method, seed: sc.seed, budget: sc.budget, from_shipped };
    let results = gsim_golf::calibrate::calibrate(&study, &config, &mut |line| errln!("{line}"))?;
    if json {
        let mut m = Map::new();
        for r in &results {
            m.insert(
                r.golfer.clone(),
                json!({ "constant": r.constant, "value": r.value, "clubhead_speed": r.speed, "target": r.target, "optimisations": r.optimisations }),
            );
        }
        outln!("{}", serde_json::to_string_pretty(&Value::Object(m)).expect("serializes"));
    } else {
        let from = if from_shipped { " --from-shipped" } else { "" };
        let budget = sc.budget.map_or_else(String::new, |b| format!(" --budget {b}"));
        outln!("% Calibrated by `gsim calibrate --method {} --seed {}{budget}{from}`:", sc.method.name(), sc.seed);
        for r in &results {
            outln!("parameters {}: {} = {}", r.parameter_set, r.constant, r.value);
        }
    }
    Ok(())
}

/// Runs `gsim reproduce`.
pub(crate) fn reproduce(scenarios: &[PathBuf], backend: BackendArg, search_args: &Search, quick: bool, out: &Path) -> Result<(), Reported> {
    let load = backend.load_options();
    let studies = if scenarios.is_empty() {
        gsim_golf::reproduce::thesis_readings(&load)?
    } else {
        scenarios.iter().map(|f| gsim_golf::Study::open(f, &load)).collect::<Result<Vec<_>, _>>()?
    };
    let config = gsim_golf::reproduce::ReproduceConfig { quick, out: out.to_path_buf(), search: search_args.config() };
    let report = gsim_golf::reproduce::reproduce(&studies, &config, &mut |line| errln!("{line}"))?;
    outln!("wrote {}, its CSV files and plots", report.display());
    Ok(())
}
