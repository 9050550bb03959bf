//! `gsim swing`, `optimize`, `calibrate` and `reproduce`: shells over
//! `gsim-golf` that print what it computes (summaries, JSON, progress).

use crate::{Reported, ScenarioArg, Search, Who};
use gsim_golf::search::{SearchConfig, opt_json, search, write_outputs};
use gsim_golf::{Setup, Simulated, StudyError};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{Map, Value, json};
use sim_runtime::controls::control_names;
use sim_runtime::drive::Method;
use std::path::Path;
use std::time::Instant;

/// Writes `value` as pretty JSON into `dir/name`.
fn write_json(dir: &Path, name: &str, value: &Value) -> Result<(), Reported> {
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_string_pretty(value).expect("serializes") + "\n")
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
        println!("{}", serde_json::to_string_pretty(&sj).expect("serializes"));
    } else {
        print_summary(&s, &sim, out);
    }
    Ok(())
}

fn print_summary(s: &Setup, sim: &Simulated, out: Option<&Path>) {
    let (m, e) = (&sim.metrics, &sim.eval);
    println!("golfer {} with club {}: impact at {:.4} s ({})", s.golfer, s.club, m.impact_time, s.model.backend.name());
    println!("  clubhead speed      {:8.2} m/s   (objective {:.2}, penalty {:.3})", m.clubhead_speed, e.objective, e.penalty);
    for (p, v) in s.scenario.penalties.iter().zip(&e.parts).filter(|(_, v)| **v != 0.0) {
        println!("    penalty {:20} {v:.3}", p.name);
    }
    // A value to `digits`, or a dash for a metric the scenario does not measure.
    let f = |v: Option<f64>, digits: usize| v.map_or_else(|| "—".to_string(), |v| format!("{v:.digits$}"));
    if m.kick_velocity.is_some() {
        println!("  kick velocity       {:>8} m/s   (max {})", f(m.kick_velocity, 2), f(m.max_kick_velocity, 2));
    }
    if m.lead_cm.is_some() {
        println!("  lead                {:>8} cm    (max {}, max lag {})", f(m.lead_cm, 2), f(m.max_lead_cm, 2), f(m.max_lag_cm, 2));
    }
    if m.toe_down_cm.is_some() {
        println!(
            "  toe-up/down         {:>8} cm    (max toe-down {}; max toe-up {} at {} s)",
            f(m.toe_down_cm, 2),
            f(m.max_toe_down_cm, 2),
            f(m.max_toe_up_cm, 2),
            f(m.time_to_max_toe_up, 3)
        );
    }
    if m.dynamic_loft_deg.is_some() || m.dynamic_close_deg.is_some() {
        println!("  dynamic loft        {:>8} deg   dynamic close {} deg", f(m.dynamic_loft_deg, 2), f(m.dynamic_close_deg, 2));
    }
    if m.face_elevation_deg.is_some() || m.miss_distance_cm.is_some() {
        println!(
            "  face                {:>8} deg elevation, {} deg closed; miss {} cm",
            f(m.face_elevation_deg, 2),
            f(m.face_deviation_deg, 2),
            f(m.miss_distance_cm, 2)
        );
    }
    if m.swing_plane_deg.is_some() {
        println!("  swing plane         {:>8} deg at impact (max {} at {} s)", f(m.swing_plane_deg, 1), f(m.max_swing_plane_deg, 1), f(m.time_to_max_swing_plane, 3));
    }
    if m.radial_force.is_some() {
        println!("  radial grip force   {:>8} N at impact (max {} at {} s)", f(m.radial_force, 1), f(m.max_radial_force, 1), f(m.time_to_max_radial_force, 3));
    }
    let phases: Vec<String> = m.phases.iter().map(|(v, t)| format!("{v}@{t:.3}")).collect();
    println!("  variants            {}", phases.join(" -> "));
    let energy = m.energy_check.map_or_else(String::new, |e| format!(", energy check {e:.1e}"));
    println!("  integration         {} steps, {} rhs evaluations{energy}", m.steps, m.rhs_evals);
    if !s.info().constraints.is_empty() {
        println!("  constraints         largest residual {:.1e} over the swing", m.constraint_residual);
    }
    if let Some(d) = out {
        println!("  wrote {}/swing.csv, swing.json, controls.json and plots", d.display());
    }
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

/// Runs `gsim optimize`.
pub(crate) fn optimize(who: &Who, search_args: &Search, out: Option<&Path>, resume: bool, start: Option<&Path>, json: bool) -> Result<(), Reported> {
    let t0 = Instant::now();
    let s = who.setup()?;
    let mut config: SearchConfig = search_args.config();
    match (out, resume) {
        (Some(dir), _) => {
            std::fs::create_dir_all(dir).map_err(|e| Reported::from(StudyError::io("create", dir, e)))?;
            config.checkpoint = Some(dir.join("checkpoint.json"));
        }
        (None, true) => return Err(Reported("error: --resume needs --out DIR, the folder of the run to resume".into())),
        (None, false) => {}
    }
    config.resume = resume;
    if let Some(file) = start {
        if config.method != gsim_golf::search::SearchMethod::Cmaes {
            return Err(Reported("error: --start works with --method cmaes (the thesis's GA draws its initial genes)".into()));
        }
        if resume {
            return Err(Reported("error: --start and --resume exclude each other: a resumed run continues from its checkpoint".into()));
        }
        config.start = Some(s.controls_from_file(file)?);
    }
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
    let wall_s = t0.elapsed().as_secs_f64();
    let opt = opt_json(&s, config.method, &found, wall_s);
    if let Some(dir) = out {
        write_outputs(dir, &opt, &found.report)?;
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&opt).expect("serializes"));
    } else {
        println!(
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
            println!("  {n:20} {v:.5} s");
        }
        if let Some(dir) = out {
            println!("  wrote {}/controls.json, history.csv, history.png/svg; checkpoint {}", dir.display(), dir.join("checkpoint.json").display());
        }
    }
    Ok(())
}

/// Runs `gsim calibrate`.
pub(crate) fn calibrate(scenario: &ScenarioArg, search_args: &Search, from_shipped: bool, json: bool) -> Result<(), Reported> {
    let study = scenario.study()?;
    let sc = search_args.config();
    let config = gsim_golf::calibrate::CalibrateConfig { method: sc.method, seed: sc.seed, budget: sc.budget, from_shipped };
    let results = gsim_golf::calibrate::calibrate(&study, &config, &mut |line| eprintln!("{line}"))?;
    if json {
        let mut m = Map::new();
        for r in &results {
            m.insert(
                r.golfer.clone(),
                json!({ "constant": r.constant, "value": r.value, "clubhead_speed": r.speed, "target": r.target, "optimisations": r.optimisations }),
            );
        }
        println!("{}", serde_json::to_string_pretty(&Value::Object(m)).expect("serializes"));
    } else {
        let from = if from_shipped { " --from-shipped" } else { "" };
        let budget = sc.budget.map_or_else(String::new, |b| format!(" --budget {b}"));
        println!("% Calibrated by `gsim calibrate --method {} --seed {}{budget}{from}`:", sc.method.name(), sc.seed);
        for r in &results {
            println!("parameters {}: {} = {}", r.parameter_set, r.constant, r.value);
        }
    }
    Ok(())
}

/// Runs `gsim reproduce`.
pub(crate) fn reproduce(scenario: &ScenarioArg, search_args: &Search, quick: bool, out: &Path) -> Result<(), Reported> {
    let study = scenario.study()?;
    let config = gsim_golf::reproduce::ReproduceConfig { quick, out: out.to_path_buf(), search: search_args.config() };
    let report = gsim_golf::reproduce::reproduce(&study, &config, &mut |line| eprintln!("{line}"))?;
    println!("wrote {}, its CSV files and plots", report.display());
    Ok(())
}
