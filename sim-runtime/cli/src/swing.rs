//! `gsim swing`: one downswing of the reference model with shipped or given
//! controls; summary, SWING JSON, and with `--out` the time series and plots.

use crate::Reported;
use serde_json::{Map, Value, json};
use sim_runtime::metrics::{Row, SwingMetrics, measure, rows};
use sim_runtime::objective::{Evaluation, Objective};
use sim_runtime::scenario::{Scenario, control_names, control_vector};
use sim_runtime::swing::{Method, Swing, SwingOptions};
use std::collections::BTreeMap;
use std::path::Path;

/// Everything `swing` and `optimize` share: the scenario, the model and the
/// constants of one golfer and club.
#[derive(Clone)]
pub(crate) struct Setup {
    pub(crate) scenario: Scenario,
    pub(crate) system: &'static dyn gsim_system::System,
    pub(crate) constants: Vec<f64>,
    pub(crate) golfer: String,
    pub(crate) club: String,
}

/// A scenario (the bundled one unless a file is named), a golfer and a club.
#[derive(Clone, Copy, Default)]
pub(crate) struct Pick<'a> {
    pub(crate) scenario: Option<&'a Path>,
    pub(crate) golfer: Option<&'a str>,
    pub(crate) club: Option<&'a str>,
}

/// The scenario with a golfer and club.
pub(crate) fn setup(pick: Pick<'_>) -> Result<Setup, Reported> {
    let scenario: Scenario = match pick.scenario {
        None => serde_json::from_str(models::GOLFER6_SWING).map_err(|e| Reported(format!("error: models/golfer6.swing.json: {e}")))?,
        Some(p) => Scenario::read(p).map_err(|e| Reported(format!("error: {e}")))?,
    };
    let golfer = pick.golfer.unwrap_or(&scenario.default_golfer).to_string();
    let club = pick.club.unwrap_or(&scenario.default_club).to_string();
    let file = scenario.model_file(&club).map_err(|e| Reported(format!("error: {e}")))?;
    let bundled = models::find(Path::new(file)).ok_or_else(|| Reported(format!("error: the scenario's model `{file}` is not bundled")))?;
    let system = bundled.system;
    let constants = scenario.constants(system.info(), &golfer, &club).map_err(|e| Reported(format!("error: {e}")))?;
    Ok(Setup { scenario, system, constants, golfer, club })
}

/// Controls from a file (a control object, or OPT JSON with a `controls` key)
/// or the shipped ones.
pub(crate) fn controls(s: &Setup, file: Option<&Path>) -> Result<Vec<f64>, Reported> {
    let info = s.system.info();
    let named: BTreeMap<String, f64> = match file {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| Reported(format!("error: cannot read {}: {e}", p.display())))?;
            let v: Value = serde_json::from_str(&text).map_err(|e| Reported(format!("error: {}: {e}", p.display())))?;
            let obj = v.get("controls").unwrap_or(&v);
            serde_json::from_value(obj.clone())
                .map_err(|e| Reported(format!("error: {}: controls must be an object of name to seconds: {e}", p.display())))?
        }
        None => s.scenario.shipped_controls(&s.golfer, &s.club).cloned().ok_or_else(|| {
            Reported(format!(
                "error: no shipped controls for golfer `{}` with club `{}`; give --controls FILE (controls: {})",
                s.golfer,
                s.club,
                control_names(info).join(", ")
            ))
        })?,
    };
    let where_ = file.map_or_else(|| "shipped controls".to_string(), |p| p.display().to_string());
    control_vector(info, &named).map_err(|e| Reported(format!("error: {where_}: {e}")))
}

/// SWING JSON: the metrics, the objective, and what each penalty costs.
pub(crate) fn swing_json(m: &SwingMetrics, e: &Evaluation, scenario: &Scenario, golfer: &str, club: &str) -> Value {
    let mut v = serde_json::to_value(m).expect("metrics serialize");
    let o = v.as_object_mut().expect("an object");
    o.insert("penalty".into(), json!(e.penalty));
    o.insert("objective".into(), json!(e.objective));
    let parts: Map<String, Value> = scenario.penalties.iter().zip(&e.parts).map(|(p, v)| (p.name.clone(), json!(v))).collect();
    o.insert("penalties".into(), Value::Object(parts));
    o.insert("golfer".into(), json!(golfer));
    o.insert("club".into(), json!(club));
    v
}

/// One recorded, scored and measured swing.
pub(crate) struct Simulated {
    /// The score.
    pub(crate) eval: Evaluation,
    /// Every recorded step, evaluated.
    pub(crate) rows: Vec<Row>,
    /// Table 3.1.2.1's quantities and the others of chapter 3.
    pub(crate) metrics: SwingMetrics,
}

/// Simulates one swing of `s` with `controls`, recording it, and measures it.
pub(crate) fn simulate(s: &Setup, controls: &[f64], method: Method) -> Result<Simulated, Reported> {
    let swing = Swing::new(s.system, &s.scenario, s.constants.clone()).map_err(|e| Reported(format!("error: {e}")))?;
    let objective = Objective::new(swing, &s.scenario).map_err(|e| Reported(format!("error: {e}")))?;
    let eval = objective
        .evaluate(controls, &SwingOptions { method, record: true })
        .map_err(|e| Reported(format!("error: the swing of golfer `{}` with club `{}` failed: {e}", s.golfer, s.club)))?;
    let windows = objective.windows(controls).map_err(|e| Reported(format!("error: {e}")))?;
    let rows = rows(objective.swing(), &windows, &eval.result);
    let metrics = measure(objective.swing(), &s.scenario, &eval.result, &rows).map_err(|e| {
        Reported(format!(
            "error: golfer `{}` with club `{}`: {e} (t_max = {} s; penalty {:.3}, objective {:.3})",
            s.golfer, s.club, s.scenario.t_max, eval.penalty, eval.objective
        ))
    })?;
    Ok(Simulated { eval, rows, metrics })
}

/// Runs `gsim swing`.
pub(crate) fn run(pick: &Pick<'_>, controls_file: Option<&Path>, out: Option<&Path>, json: bool, thesis: bool) -> Result<(), Reported> {
    let s = setup(*pick)?;
    let controls = controls(&s, controls_file)?;
    let method = if thesis { Method::THESIS } else { Method::DEFAULT };
    let Simulated { eval, rows, metrics } = simulate(&s, &controls, method)?;
    let sj = swing_json(&metrics, &eval, &s.scenario, &s.golfer, &s.club);
    if let Some(dir) = out {
        std::fs::create_dir_all(dir).map_err(|e| Reported(format!("error: cannot create {}: {e}", dir.display())))?;
        let info = s.system.info();
        sim_runtime::report::write_csv(&dir.join("swing.csv"), info, &rows).map_err(|e| Reported(format!("error: {e}")))?;
        sim_runtime::report::write_plots(dir, info, &s.scenario, &rows).map_err(|e| Reported(format!("error: {e}")))?;
        let names = control_names(info);
        let cmap: Map<String, Value> = names.iter().zip(&controls).map(|(n, v)| (n.clone(), json!(v))).collect();
        let write = |name: &str, v: &Value| {
            std::fs::write(dir.join(name), serde_json::to_string_pretty(v).expect("serializes") + "\n")
                .map_err(|e| Reported(format!("error: cannot write {}: {e}", dir.join(name).display())))
        };
        write("swing.json", &sj)?;
        write("controls.json", &json!({ "controls": cmap }))?;
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&sj).expect("serializes"));
    } else {
        print_summary(&metrics, &eval, &s, out);
    }
    Ok(())
}

fn print_summary(m: &SwingMetrics, e: &Evaluation, s: &Setup, out: Option<&Path>) {
    println!("golfer {} with club {}: impact at {:.4} s", s.golfer, s.club, m.impact_time);
    println!("  clubhead speed      {:8.2} m/s   (objective {:.2}, penalty {:.3})", m.clubhead_speed, e.objective, e.penalty);
    for (p, v) in s.scenario.penalties.iter().zip(&e.parts).filter(|(_, v)| **v != 0.0) {
        println!("    penalty {:20} {v:.3}", p.name);
    }
    println!("  kick velocity       {:8.2} m/s   (max {:.2})", m.kick_velocity, m.max_kick_velocity);
    println!("  lead                {:8.2} cm    (max {:.2}, max lag {:.2})", m.lead_cm, m.max_lead_cm, m.max_lag_cm);
    println!("  toe-up/down         {:8.2} cm    (max toe-down {:.2}; max toe-up {:.2} at {:.3} s)", m.toe_down_cm, m.max_toe_down_cm, m.max_toe_up_cm, m.time_to_max_toe_up);
    println!("  dynamic loft        {:8.2} deg   dynamic close {:.2} deg", m.dynamic_loft_deg, m.dynamic_close_deg);
    println!("  face                {:8.2} deg elevation, {:.2} deg closed; miss {:.2} cm", m.face_elevation_deg, m.face_deviation_deg, m.miss_distance_cm);
    println!("  swing plane         {:8.1} deg at impact (max {:.1} at {:.3} s)", m.swing_plane_deg, m.max_swing_plane_deg, m.time_to_max_swing_plane);
    println!("  radial grip force   {:8.1} N at impact (max {:.1} at {:.3} s)", m.radial_force, m.max_radial_force, m.time_to_max_radial_force);
    let phases: Vec<String> = m.phases.iter().map(|(v, t)| format!("{v}@{t:.3}")).collect();
    println!("  variants            {}", phases.join(" -> "));
    println!("  integration         {} steps, {} rhs evaluations, energy check {:.1e}", m.steps, m.rhs_evals, m.energy_check);
    if let Some(d) = out {
        println!("  wrote {}/swing.csv, swing.json, controls.json and plots", d.display());
    }
}
