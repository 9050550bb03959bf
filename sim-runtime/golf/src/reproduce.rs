//! The experiments of the thesis's chapter 3 (`gsim reproduce`), written as a
//! report (`REPORT.md`), one CSV per experiment and plots, each number beside
//! the thesis's.
//!
//! - Table 3.1.2.1: the nine optimised swings (three golfers, three flexible
//!   clubs) and their shaft-bending measures;
//! - Table 3.2.1.1: the rigid club against each golfer's fastest flexible one;
//! - §3.1.3 (Figs 3.1.3.1–3): each golfer's Club-Regular swing replayed with
//!   the shaft stiffness from 50 to 150 % of Club-Regular's;
//! - §3.2.2 (Figs 3.2.2.1–2): the clubhead's centre of mass normal, in line
//!   with the shaft and reversed, on Golfer-Medium's Club-Regular swing;
//! - §3.1.1, §3.2.3, §3.3.1.3: that swing's timing, radial grip force and
//!   swing plane;
//! - §3.2.3 (Figs 3.2.3.1–2): the club alone driven by that swing's grip
//!   loads, with the radial force removed and isolated;
//! - and, ours, how close the clubhead can come to the ball at all, pose by
//!   pose, at the torso angle of each impact.
//!
//! `quick` uses the shipped controls (seconds); without it every swing is
//! optimised afresh with [`search`]'s policy and seed (minutes).

mod compare;

use crate::metrics::SwingMetrics;
use compare::{conclusions, side_by_side};
use crate::replay::{ClubReplay, GripLoads, ReplayRow};
use crate::report::write_line_plot;
use crate::search::{SearchConfig, search};
use crate::study::{Setup, Simulated, Study, StudyError};
use serde_json::{Map, Value};
use sim_runtime::controls::control_names;
use rayon::prelude::*;
use sim_runtime::drive::{DriveOptions, Method};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The thesis's golfers and flexible clubs, in its tables' order, and the
/// rigid club of Table 3.2.1.1: names of the reference scenario.
const GOLFERS: [&str; 3] = ["slow", "medium", "fast"];
const CLUBS: [&str; 3] = ["flexible", "regular", "stiff"];
const RIGID: &str = "rigid";
/// The club whose stiffness §3.1.3 scales, and the pairing of §§3.1.1, 3.2.2–3.3.1.3.
const REGULAR: &str = "regular";
const MEDIUM: &str = "medium";

/// Table 3.1.2.1: SWING JSON key, row label, and the thesis's values in the
/// order slow flexible/regular/stiff, medium ..., fast ....
const TABLE_3_1_2_1: [(&str, &str, [f64; 9]); 12] = [
    ("clubhead_speed", "Clubhead speed (m/s)", [38.02, 38.05, 37.98, 44.96, 44.98, 45.04, 52.94, 52.96, 52.94]),
    ("kick_velocity", "Kick velocity (m/s)", [5.04, 4.84, 4.89, 7.14, 6.95, 6.88, 10.51, 9.65, 9.55]),
    ("max_kick_velocity", "Max kick velocity (m/s)", [5.07, 4.88, 4.91, 7.19, 6.98, 6.89, 10.52, 9.68, 9.56]),
    ("lead_cm", "Lead (cm)", [5.83, 5.78, 5.74, 6.57, 6.25, 6.03, 7.20, 6.87, 6.66]),
    ("max_lead_cm", "Max lead (cm)", [5.83, 5.78, 5.74, 6.57, 6.25, 6.03, 7.20, 6.87, 6.66]),
    ("toe_down_cm", "Toe-down (cm)", [-1.98, -1.95, -1.79, -2.25, -2.26, -2.11, -2.49, -2.54, -2.42]),
    ("max_toe_down_cm", "Max toe-down (cm)", [-1.98, -1.96, -1.80, -2.25, -2.27, -2.12, -2.50, -2.55, -2.45]),
    ("dynamic_loft_deg", "Dynamic loft (deg)", [4.68, 4.62, 4.42, 5.47, 5.20, 4.82, 6.27, 5.97, 5.54]),
    ("dynamic_close_deg", "Dynamic close (deg)", [4.19, 4.15, 4.01, 4.75, 4.49, 4.23, 5.17, 4.97, 4.65]),
    ("max_lag_cm", "Max lag (cm)", [-3.00, -2.82, -2.70, -3.67, -3.62, -3.43, -4.79, -4.40, -4.28]),
    ("max_toe_up_cm", "Max toe-up (cm)", [8.37, 8.60, 7.19, 8.72, 10.2, 9.59, 10.69, 10.09, 9.74]),
    ("time_to_max_toe_up", "Time to max toe-up (s)", [0.159, 0.145, 0.146, 0.096, 0.137, 0.129, 0.096, 0.094, 0.133]),
];

/// Table 3.2.1.1 per golfer: rigid-club speed, the fastest flexible club and
/// its speed (the thesis prints 52.96 for Golfer-Fast's flexible club, which
/// Table 3.1.2.1 gives to its regular one).
const TABLE_3_2_1_1: [(f64, &str, f64); 3] = [(37.90, "regular", 38.05), (43.51, "stiff", 45.04), (51.09, "flexible", 52.96)];

/// §3.1.3: stiffness range in percent of Club-Regular's, and what the thesis
/// found for Golfer-Medium (46.10 m/s at 50 %, 44.98 m/s at 100 %, the best
/// objective at 100 % for every golfer).
const STIFFNESS_PERCENT: std::ops::RangeInclusive<u32> = 50..=150;
const THESIS_SWEEP_MEDIUM: (f64, f64) = (46.10, 44.98);

/// §3.2.2: the offsets of the last club segment's centre of mass from the
/// shaft (`P_P5_FO> = L11*F1> - L13*F2> - L14*F3>`): L13 along the thesis's
/// x (toe-up/toe-down), L14 along its y (lead/lag); and the deflections at
/// impact the thesis reports for normal, in-line and reversed (cm).
const COM_TOE: (&str, [f64; 3]) = ("L13", [-2.26, 0.69, 3.60]);
const COM_LEAD: (&str, [f64; 3]) = ("L14", [6.25, 3.97, 1.21]);
const COM_CONDITIONS: [(&str, f64); 3] = [("normal", 1.0), ("in-line", 0.0), ("reversed", -1.0)];

/// §3.2.3: the thesis's lead and toe at impact (cm) with all grip loads,
/// without the radial force and with it alone.
const THESIS_GRIP_LOADS: [(f64, f64); 3] = [(6.25, -2.26), (4.72, -1.02), (1.22, -1.33)];
/// How the swing whose loads are replayed is recorded: DOPRI5, whose steps
/// the shaft dampers keep to tens of microseconds, so that the loads
/// interpolated between them drive the club as in the swing.
const REPLAY_RECORDING: Method = Method::DormandPrince { rtol: 1e-9, atol: 1e-11 };
/// Tolerances of the replays.
const REPLAY_RTOL: f64 = 1e-9;
const REPLAY_ATOL: f64 = 1e-11;
/// Sampling of the replays' CSV and plots (s).
const REPLAY_SAMPLE: f64 = 2e-4;

/// The pose of the reach analysis: the torso angle, the arm's angle in its
/// plane, its rotation about its long axis, the wrist; and the clubhead to
/// ball distance.
const POSE: [&str; 4] = ["QA3", "QB3", "QB1", "QC3"];
const BALL_DISTANCE: &str = "BALLDIST";
/// Closer than this, the clubhead reaches the ball's centre (m).
const REACHED: f64 = 1e-3;

/// The bundled scenarios that are readings of the thesis, the reference
/// first: what `gsim reproduce` compares by default.
pub const THESIS_READINGS: [&str; 2] = ["golfer6.swing.json", "golfer6.free-timing.swing.json"];

/// The studies of [`THESIS_READINGS`].
pub fn thesis_readings(load: &gsim_load::LoadOptions) -> Result<Vec<Study>, StudyError> {
    THESIS_READINGS
        .iter()
        .map(|name| {
            let bundled = models::find_scenario(name).ok_or_else(|| err(format!("`{name}` is not bundled")))?;
            Study::bundled(bundled, load)
        })
        .collect()
}

/// What `reproduce` is asked to do.
#[derive(Clone, Debug, Default)]
pub struct ReproduceConfig {
    /// Use the shipped controls instead of optimising every swing afresh.
    pub quick: bool,
    /// Folder of the report.
    pub out: PathBuf,
    /// How swings are optimised when not `quick` (checkpoint, resume and
    /// start are not used).
    pub search: SearchConfig,
}

/// One golfer with one club: its setup, controls and recorded swing (or
/// why there is none: a new model's unoptimised controls may miss impact).
struct Pairing {
    setup: Setup,
    controls: Vec<f64>,
    sim: Result<Simulated, String>,
}

impl Pairing {
    /// A metric of the swing, NaN without one.
    fn metric(&self, key: &str) -> f64 {
        self.sim.as_ref().map_or(f64::NAN, |s| metric(&s.metrics, key))
    }
}

/// A metric by its SWING JSON key (the tables name rows by them); NaN when
/// the scenario gives it no outputs.
fn metric(m: &SwingMetrics, key: &str) -> f64 {
    serde_json::to_value(m).expect("metrics serialize")[key].as_f64().unwrap_or(f64::NAN)
}

/// A table cell: the value to `digits`, or a dash for a metric not measured.
fn cell(v: f64, digits: usize) -> String {
    if v.is_nan() { "—".to_string() } else { format!("{v:.digits$}") }
}

/// [`cell`] of an optional metric.
fn opt(v: Option<f64>, digits: usize) -> String {
    cell(v.unwrap_or(f64::NAN), digits)
}

/// Every pairing, simulated.
struct Swings(Vec<Pairing>);

impl Swings {
    fn get(&self, golfer: &str, club: &str) -> &Pairing {
        self.0.iter().find(|p| p.setup.golfer == golfer && p.setup.club == club).expect("every pairing is simulated")
    }

    /// The golfer's fastest flexible club's swing (Table 3.2.1.1).
    fn fastest_flexible(&self, golfer: &str) -> &Pairing {
        CLUBS.iter().map(|c| self.get(golfer, c)).max_by(|a, b| a.metric("clubhead_speed").total_cmp(&b.metric("clubhead_speed"))).expect("three clubs")
    }
}

fn err(e: impl std::fmt::Display) -> StudyError {
    StudyError::Experiment(e.to_string())
}

/// Runs the experiments for every reading (a study each, the first the one
/// reported in full) and writes `REPORT.md` into `config.out`: the readings
/// side by side, the §4.7 conclusions judged for each, then the first
/// reading's experiments; its CSV files and plots are written beside the
/// report, every other reading's into a folder named after it (with a
/// `REPORT.md` of its own). `log` hears what is being optimised.
/// Experiments whose quantities a model lacks are reported as not
/// applicable, so any model that keeps the reference model's names (golfer6
/// plus a trail arm, say) gets the experiments that apply. Returns the
/// report's path.
pub fn reproduce(studies: &[Study], config: &ReproduceConfig, log: &mut dyn FnMut(&str)) -> Result<PathBuf, StudyError> {
    let out = config.out.as_path();
    if studies.is_empty() {
        return Err(err("`reproduce` needs at least one scenario"));
    }
    let names: Vec<String> = studies.iter().map(Study::reading_name).collect();
    if let Some(dup) = names.iter().enumerate().find_map(|(i, n)| names[..i].contains(n).then_some(n)) {
        return Err(err(format!("two scenarios are the reading `{dup}`: give each its own `reading.name`")));
    }
    // Every scenario is checked before the first minutes of optimisation.
    for study in studies {
        check_golfers_and_clubs(study)?;
    }
    std::fs::create_dir_all(out).map_err(|e| StudyError::io("create", out, e))?;
    let mut readings = Vec::new();
    for (i, study) in studies.iter().enumerate() {
        let dir = if i == 0 { out.to_path_buf() } else { out.join(&names[i]) };
        std::fs::create_dir_all(&dir).map_err(|e| StudyError::io("create", &dir, e))?;
        if studies.len() > 1 {
            log(&format!("reading `{}` ({})", names[i], study.label()));
        }
        readings.push(reading(study, &names[i], config, &dir, log)?);
    }
    for r in &readings[1..] {
        let text = format!("# The thesis's chapter 3, reproduced: the reading `{}`\n\n{}{}", r.name, r.preamble, r.sections);
        write(&out.join(&r.name), "REPORT.md", &text)?;
    }
    let mut report = String::new();
    writeln!(report, "# The thesis's chapter 3, reproduced\n").unwrap();
    let how = if config.quick {
        "the shipped controls of each scenario (`gsim reproduce --quick`)".to_string()
    } else {
        let budget = config.search.budget.map_or_else(String::new, |b| format!(" --budget {b}"));
        format!(
            "controls optimised here for every golfer and club (`gsim reproduce --method {} --seed {}{budget}`)",
            config.search.method.name(),
            config.search.seed
        )
    };
    writeln!(report, "Swings: {how}. Every number is ours, with the thesis's in brackets.\n").unwrap();
    writeln!(report, "{}", if readings.len() > 1 { "The readings of the thesis compared:\n" } else { "The reading of the thesis:\n" }).unwrap();
    for (i, r) in readings.iter().enumerate() {
        let whole = if i == 0 { "reported in full below".to_string() } else { format!("in full in `{}/REPORT.md`", r.name) };
        writeln!(report, "{}. `{}` (`{}`; {whole}): {}", i + 1, r.name, r.label, if r.summary.is_empty() { "no summary given" } else { &r.summary }).unwrap();
    }
    writeln!(report).unwrap();
    side_by_side(&mut report, &readings);
    conclusions(&mut report, &readings);
    writeln!(report, "# The reading `{}` in full\n\n{}{}", readings[0].name, readings[0].preamble, readings[0].sections).unwrap();
    write(out, "REPORT.md", &report)?;
    Ok(out.join("REPORT.md"))
}

/// The experiments need the thesis's golfers and flexible clubs.
fn check_golfers_and_clubs(study: &Study) -> Result<(), StudyError> {
    let scenario = study.scenario();
    for (what, names, have) in [("golfers", &GOLFERS, scenario.golfers.keys().cloned().collect::<Vec<_>>()), ("clubs", &CLUBS, scenario.clubs.keys().cloned().collect())] {
        if let Some(missing) = names.iter().find(|n| !have.iter().any(|h| h == *n)) {
            return Err(err(format!(
                "{}: the chapter-3 experiments need the reference scenario's {what} {} (the scenario has {}; `{missing}` is missing)",
                study.label(),
                names.join(", "),
                have.join(", ")
            )));
        }
    }
    Ok(())
}

/// One reading's swings, experiments and report sections.
struct ReadingResults {
    /// Its name (and folder).
    name: String,
    /// The scenario as reports name it.
    label: String,
    /// What the reading assumes.
    summary: String,
    /// The model, the fixed controls: what precedes the sections.
    preamble: String,
    /// Its experiments, as report sections.
    sections: String,
    swings: Swings,
    sweep: Option<Vec<SweepResult>>,
    com: Option<ComResult>,
    radial: Option<RadialResult>,
}

/// Optimises (or takes the shipped controls of) every golfer with every
/// club of one scenario, runs the experiments, and writes their CSV files
/// and plots into `dir`.
fn reading(study: &Study, name: &str, config: &ReproduceConfig, dir: &Path, log: &mut dyn FnMut(&str)) -> Result<ReadingResults, StudyError> {
    let scenario = study.scenario();
    let with_rigid = scenario.clubs.contains_key(RIGID);
    let mut pairings = Vec::new();
    for golfer in GOLFERS {
        for club in CLUBS.iter().chain(with_rigid.then_some(&RIGID)) {
            let s = study.setup(Some(golfer), Some(club))?;
            let controls = if config.quick {
                s.shipped_controls()?
            } else {
                log(&format!("optimising golfer {golfer} with club {club} ({}, seed {})", config.search.method.name(), config.search.seed));
                let search_config = SearchConfig { checkpoint: None, resume: false, start: None, ..config.search.clone() };
                search(&s, &search_config, None)?.controls
            };
            pairings.push((s, controls));
        }
    }
    // The recorded swings are independent: in parallel, kept in order.
    let swings = Swings(
        pairings
            .into_par_iter()
            .map(|(setup, controls)| {
                let sim = setup.simulate(&controls, Method::DEFAULT).map_err(|e| e.to_string());
                Pairing { setup, controls, sim }
            })
            .collect(),
    );

    let mut preamble = String::new();
    let model = swings.0[0].setup.info().name.clone();
    writeln!(preamble, "Model `{model}` ({}), scenario `{}`. Each section has its CSV beside this report.\n", swings.0[0].setup.model.backend.name(), study.label()).unwrap();
    let fixed: Vec<String> = scenario.fixed.iter().map(|(k, v)| format!("{k} = {v} s")).collect();
    if !fixed.is_empty() {
        writeln!(preamble, "Fixed controls (§3.1.1): {}; the others are searched.\n", fixed.join(", ")).unwrap();
    }
    let timing_terms: Vec<String> = scenario
        .penalties
        .iter()
        .filter(|p| matches!(p.kind, crate::scenario::PenaltyKind::Timing { .. }))
        .map(|p| format!("`{}`", p.name))
        .collect();
    if !timing_terms.is_empty() {
        writeln!(preamble, "Timing penalties (the order of the controls): {}.\n", timing_terms.join(", ")).unwrap();
    }

    let mut report = String::new();
    table_3_1_2_1(&mut report, dir, &swings)?;
    if with_rigid {
        table_3_2_1_1(&mut report, dir, &swings)?;
    } else {
        not_applicable(&mut report, "Table 3.2.1.1: rigid club against the fastest flexible club", &format!("the scenario has no `{RIGID}` club"));
    }
    timing_constraints(&mut report, dir, &swings)?;
    let sweep = stiffness_sweep(&mut report, dir, &swings)?;
    let com = com_position(&mut report, dir, swings.get(MEDIUM, REGULAR))?;
    timing(&mut report, swings.get(MEDIUM, REGULAR));
    let radial = radial_force(&mut report, dir, study, swings.get(MEDIUM, REGULAR))?;
    ball_reach(&mut report, dir, &swings)?;
    writeln!(report, "## Not reproduced\n").unwrap();
    writeln!(report, "- §3.3's live golfers (high-speed video).\n").unwrap();

    let mut all = Map::new();
    for p in &swings.0 {
        all.insert(format!("{}/{}", p.setup.golfer, p.setup.club), p.setup.controls_json(&p.controls));
    }
    write(dir, "controls.json", &(serde_json::to_string_pretty(&Value::Object(all)).expect("serializes") + "\n"))?;
    Ok(ReadingResults {
        name: name.to_string(),
        label: study.label(),
        summary: scenario.reading.as_ref().map_or_else(String::new, |r| r.summary.clone()),
        preamble,
        sections: report,
        swings,
        sweep,
        com,
        radial,
    })
}

/// A section whose experiment the model cannot run.
fn not_applicable(report: &mut String, title: &str, why: &str) {
    writeln!(report, "## {title}\n\nNot applicable to this model: {why}.\n").unwrap();
}

fn write(dir: &Path, name: &str, text: &str) -> Result<(), StudyError> {
    let path = dir.join(name);
    sim_runtime::files::write_atomic(&path, text.as_bytes()).map_err(|e| StudyError::io("write", &path, e))
}

fn table_3_1_2_1(report: &mut String, out: &Path, swings: &Swings) -> Result<(), StudyError> {
    writeln!(report, "## Table 3.1.2.1: shaft bending of the nine optimised swings\n").unwrap();
    let combos: Vec<(&str, &str)> = GOLFERS.iter().flat_map(|g| CLUBS.iter().map(move |c| (*g, *c))).collect();
    writeln!(report, "| quantity | {} |", combos.iter().map(|(g, c)| format!("{g}/{c}")).collect::<Vec<_>>().join(" | ")).unwrap();
    writeln!(report, "| --- |{}", " --- |".repeat(combos.len())).unwrap();
    let mut csv = String::from("quantity,golfer,club,ours,thesis\n");
    for (key, label, thesis) in TABLE_3_1_2_1 {
        let cells: Vec<String> = combos
            .iter()
            .zip(thesis)
            .map(|((g, c), t)| {
                let ours = swings.get(g, c).metric(key);
                writeln!(csv, "{key},{g},{c},{ours},{t}").unwrap();
                format!("{} ({t:.2})", cell(ours, 2))
            })
            .collect();
        writeln!(report, "| {label} | {} |", cells.join(" | ")).unwrap();
    }
    for (key, label) in [("impact_time", "Impact time (s)"), ("miss_distance_cm", "Miss distance (cm)")] {
        let cells: Vec<String> = combos
            .iter()
            .map(|(g, c)| {
                let ours = swings.get(g, c).metric(key);
                writeln!(csv, "{key},{g},{c},{ours},").unwrap();
                cell(ours, 3)
            })
            .collect();
        writeln!(report, "| {label} | {} |", cells.join(" | ")).unwrap();
    }
    writeln!(report).unwrap();
    for (i, g) in GOLFERS.iter().enumerate() {
        let ours: Vec<f64> = CLUBS.iter().map(|c| swings.get(g, c).metric("clubhead_speed")).collect();
        let theirs = &TABLE_3_1_2_1[0].2[3 * i..3 * i + 3];
        writeln!(report, "- Golfer-{g}: clubhead speeds across the flexible clubs differ by {} m/s ({:.2}).", cell(spread(&ours), 3), spread(theirs)).unwrap();
    }
    for p in &swings.0 {
        if let Err(e) = &p.sim {
            writeln!(report, "- Golfer-{} with Club-{}: no swing to measure ({e}).", p.setup.golfer, p.setup.club).unwrap();
        }
    }
    writeln!(report, "\nCSV: `table_3_1_2_1.csv`.\n").unwrap();
    write(out, "table_3_1_2_1.csv", &csv)
}

/// A timing combination this close to its bound (s) is active: the
/// optimum presses on the constraint.
const ACTIVE: f64 = 1e-4;

/// The scenario's timing penalties at every swing: each combination's
/// value (s) against its bound, and whether the optimum sits on it.
fn timing_constraints(report: &mut String, out: &Path, swings: &Swings) -> Result<(), StudyError> {
    let objective = swings.0[0].setup.objective()?;
    let names: Vec<(String, f64, f64)> = objective.timing_values(&swings.0[0].controls, None).map_err(err)?.iter().map(|(p, _)| (p.name.clone(), p.low, p.high)).collect();
    if names.is_empty() {
        return Ok(());
    }
    writeln!(report, "## Timing constraints at the optimum (§3.1.1)
").unwrap();
    writeln!(
        report,
        "Each timing penalty's combination of control times (s) in every swing, and its allowed band; **active**: within {} ms of a bound.
",
        ACTIVE * 1e3
    )
    .unwrap();
    let bands: Vec<String> = names.iter().map(|(n, lo, hi)| format!("`{n}` ({})", band(*lo, *hi))).collect();
    writeln!(report, "| golfer/club | {} |", bands.join(" | ")).unwrap();
    writeln!(report, "| --- |{}", " --- |".repeat(names.len())).unwrap();
    let mut csv = String::from("golfer,club,penalty,value_s,low_s,high_s,active\n");
    for p in &swings.0 {
        let impact = p.sim.as_ref().ok().and_then(|s| s.eval.result.stop.as_ref()).map(|i| i.t);
        let objective = p.setup.objective()?;
        let values = objective.timing_values(&p.controls, impact).map_err(err)?;
        let cells: Vec<String> = values
            .iter()
            .map(|(pen, v)| {
                let active = v.is_some_and(|v| (v - pen.low).abs() <= ACTIVE || (v - pen.high).abs() <= ACTIVE);
                let value = v.unwrap_or(f64::NAN);
                writeln!(csv, "{},{},{},{value},{},{},{active}", p.setup.golfer, p.setup.club, pen.name, pen.low, pen.high).unwrap();
                format!("{}{}", cell(value, 4), if active { " **active**" } else { "" })
            })
            .collect();
        writeln!(report, "| {}/{} | {} |", p.setup.golfer, p.setup.club, cells.join(" | ")).unwrap();
    }
    writeln!(report, "\nCSV: `timing_constraints.csv`.\n").unwrap();
    write(out, "timing_constraints.csv", &csv)
}

/// An allowed band `[low, high]` in words.
fn band(low: f64, high: f64) -> String {
    match (low.is_finite(), high.is_finite()) {
        (true, true) => format!("{low} to {high}"),
        (false, true) => format!("≤ {high}"),
        (true, false) => format!("≥ {low}"),
        (false, false) => "any".to_string(),
    }
}

/// Largest minus smallest; NaN when any value is (a swing that failed).
fn spread(v: &[f64]) -> f64 {
    if v.iter().any(|x| x.is_nan()) {
        return f64::NAN;
    }
    v.iter().copied().fold(f64::NEG_INFINITY, f64::max) - v.iter().copied().fold(f64::INFINITY, f64::min)
}

fn table_3_2_1_1(report: &mut String, out: &Path, swings: &Swings) -> Result<(), StudyError> {
    writeln!(report, "## Table 3.2.1.1: rigid club against the fastest flexible club\n").unwrap();
    writeln!(report, "| golfer | rigid (m/s) | fastest flexible club | its speed (m/s) | difference (m/s) | its kick velocity (m/s) |").unwrap();
    writeln!(report, "| --- | --- | --- | --- | --- | --- |").unwrap();
    let mut csv = String::from("golfer,rigid,fastest_club,fastest,difference,kick_velocity,thesis_rigid,thesis_club,thesis_fastest\n");
    for (g, (t_rigid, t_club, t_best)) in GOLFERS.iter().zip(TABLE_3_2_1_1) {
        let rigid = swings.get(g, RIGID).metric("clubhead_speed");
        let best = swings.fastest_flexible(g);
        let (club, speed, kick) = (&best.setup.club, best.metric("clubhead_speed"), best.metric("kick_velocity"));
        writeln!(
            report,
            "| {g} | {rigid:.2} ({t_rigid:.2}) | {club} ({t_club}) | {speed:.2} ({t_best:.2}) | {:.2} ({:.2}) | {kick:.2} |",
            speed - rigid,
            t_best - t_rigid
        )
        .unwrap();
        writeln!(csv, "{g},{rigid},{club},{speed},{},{kick},{t_rigid},{t_club},{t_best}", speed - rigid).unwrap();
    }
    writeln!(report, "\nCSV: `table_3_2_1_1.csv`.\n").unwrap();
    write(out, "table_3_2_1_1.csv", &csv)
}

/// §3.1.3: each golfer's Club-Regular controls with every stiffness constant
/// of Club-Regular's parameter set scaled together.
fn stiffness_sweep(report: &mut String, out: &Path, swings: &Swings) -> Result<Option<Vec<SweepResult>>, StudyError> {
    let title = "§3.1.3: one swing, shaft stiffness from 50 to 150 % of Club-Regular's";
    let s = &swings.get(MEDIUM, REGULAR).setup;
    if s.scenario.club_parameter_set(s.info(), REGULAR)?.values.is_empty() {
        not_applicable(report, title, &format!("club `{REGULAR}`'s parameter set sets no constant to scale"));
        return Ok(None);
    }
    let mut results = Vec::new();
    writeln!(report, "## §3.1.3: one swing, shaft stiffness from 50 to 150 % of Club-Regular's\n").unwrap();
    writeln!(report, "Each golfer's Club-Regular swing replayed with every stiffness scaled (Figs 3.1.3.1–3).\n").unwrap();
    writeln!(report, "| golfer | speed at 50 % (m/s) | at 100 % | at 150 % | stiffness of the best objective (%) |").unwrap();
    writeln!(report, "| --- | --- | --- | --- | --- |").unwrap();
    let mut csv = String::from("golfer,stiffness_percent,clubhead_speed,objective\n");
    for g in GOLFERS {
        let p = swings.get(g, REGULAR);
        let s = &p.setup;
        let info = s.info();
        let set = s.scenario.club_parameter_set(info, REGULAR)?;
        let mut speed = Vec::new();
        let mut objective = Vec::new();
        // Every stiffness is an independent swing: in parallel, collected in order.
        let swings: Vec<Option<(u32, f64, f64)>> = STIFFNESS_PERCENT
            .collect::<Vec<_>>()
            .into_par_iter()
            .map(|pct| -> Result<Option<(u32, f64, f64)>, StudyError> {
                let mut scaled = s.clone();
                for &(k, v) in &set.values {
                    scaled.constants[k] = v * f64::from(pct) / 100.0;
                }
                // A stiffness whose swing fails to integrate, or never reaches
                // the ball (its speed is 0 by definition), has no point on the curve.
                let e = scaled.objective()?.evaluate(&p.controls, &DriveOptions::default()).ok();
                Ok(e.filter(|e| e.result.stop.is_some()).map(|e| (pct, e.speed, e.objective)))
            })
            .collect::<Result<_, _>>()?;
        for (pct, v, o) in swings.into_iter().flatten() {
            let x = f64::from(pct);
            speed.push((x, v));
            objective.push((x, o));
            writeln!(csv, "{g},{pct},{v},{o}").unwrap();
        }
        let at_value = |pct: f64| speed.iter().find(|p| p.0 == pct).map_or(f64::NAN, |p| p.1);
        let best_pct = objective.iter().max_by(|a, b| a.1.total_cmp(&b.1)).map_or(f64::NAN, |p| p.0);
        results.push(SweepResult { speed: [at_value(50.0), at_value(100.0), at_value(150.0)], best_percent: best_pct });
        let at = |pct: f64| cell(at_value(pct), 2);
        let best = cell(best_pct, 0);
        let (t50, t100) = if g == MEDIUM { (format!(" ({:.2})", THESIS_SWEEP_MEDIUM.0), format!(" ({:.2})", THESIS_SWEEP_MEDIUM.1)) } else { (String::new(), String::new()) };
        writeln!(report, "| {g} | {}{t50} | {}{t100} | {} | {best} (100) |", at(50.0), at(100.0), at(150.0)).unwrap();
        write_line_plot(
            out,
            &format!("stiffness_sweep_{g}"),
            &format!("Golfer-{g}, Club-Regular swing: clubhead speed against shaft stiffness"),
            "stiffness (% of Club-Regular)",
            "m/s",
            vec![("clubhead speed".into(), speed), ("clubhead speed - penalties".into(), objective)],
        )
        .map_err(err)?;
    }
    writeln!(report, "\nCSV: `stiffness_sweep.csv`; plots `stiffness_sweep_GOLFER.png` (and `.svg`).\n").unwrap();
    write(out, "stiffness_sweep.csv", &csv)?;
    Ok(Some(results))
}

/// One golfer's §3.1.3 sweep: clubhead speed at 50, 100 and 150 % of
/// Club-Regular's stiffness (NaN where the swing failed), and the stiffness
/// of the best objective (%).
struct SweepResult {
    speed: [f64; 3],
    best_percent: f64,
}

/// §3.2.2: Golfer-Medium's Club-Regular swing with the last club segment's
/// centre of mass normal, in line with the shaft and reversed, one axis at a time.
fn com_position(report: &mut String, out: &Path, p: &Pairing) -> Result<Option<ComResult>, StudyError> {
    let info = p.setup.info();
    let metrics = &p.setup.scenario.metrics;
    let mut missing: Vec<String> = [COM_TOE.0, COM_LEAD.0].into_iter().filter(|c| info.constant(c).is_none()).map(|c| format!("constant `{c}`")).collect();
    let (Some(droop), Some(lead)) = (metrics.droop.as_deref(), metrics.lead.as_deref()) else {
        not_applicable(report, "§3.2.2: the clubhead's centre of mass moved", "the scenario's metrics name no lead or toe output");
        return Ok(None);
    };
    missing.extend([droop, lead].into_iter().filter(|o| info.output(o).is_none()).map(|o| format!("output `{o}`")));
    if !missing.is_empty() {
        not_applicable(report, "§3.2.2: the clubhead's centre of mass moved", &format!("the model has no {}", missing.join(", ")));
        return Ok(None);
    }
    writeln!(report, "## §3.2.2: the clubhead's centre of mass moved (Golfer-{MEDIUM}, Club-{REGULAR})\n").unwrap();
    writeln!(report, "| offset moved | deflection at impact (cm) | normal | in-line | reversed |").unwrap();
    writeln!(report, "| --- | --- | --- | --- | --- |").unwrap();
    let mut csv = String::from("constant,condition,value_m,lead_cm,toe_down_cm,thesis_cm\n");
    let mut result = ComResult { toe: [f64::NAN; 3], lead: [f64::NAN; 3] };
    for ((constant, thesis), (key, label, output)) in [COM_TOE, COM_LEAD].into_iter().zip([
        ("toe_down_cm", "toe-up (+) / toe-down (-)", droop),
        ("lead_cm", "lead (+) / lag (-)", lead),
    ]) {
        let k = info.constant(constant).ok_or_else(|| err(format!("model `{}` has no constant `{constant}`", info.name)))?;
        let o = info.output(output).ok_or_else(|| err(format!("model `{}` has no output `{output}`", info.name)))?;
        let mut cells = Vec::new();
        let mut series = Vec::new();
        for (i, ((condition, factor), t)) in COM_CONDITIONS.into_iter().zip(thesis).enumerate() {
            let mut s = p.setup.clone();
            s.constants[k] *= factor;
            let sim = s.simulate(&p.controls, Method::DEFAULT)?;
            let ours = metric(&sim.metrics, key);
            if constant == COM_TOE.0 {
                result.toe[i] = ours;
            } else {
                result.lead[i] = ours;
            }
            cells.push(format!("{} ({t:.2})", cell(ours, 2)));
            let (l, d) = (metric(&sim.metrics, "lead_cm"), metric(&sim.metrics, "toe_down_cm"));
            writeln!(csv, "{constant},{condition},{},{l},{d},{t}", s.constants[k]).unwrap();
            series.push((condition.to_string(), sim.rows.iter().map(|r| (r.t, 100.0 * r.outputs[o])).collect()));
        }
        writeln!(report, "| {constant} | {label} | {} |", cells.join(" | ")).unwrap();
        write_line_plot(out, &format!("com_{constant}"), &format!("Centre of mass moved by {constant}: {output}"), "t (s)", "cm", series).map_err(err)?;
    }
    writeln!(report, "\nCSV: `com_position.csv`; plots `com_L13.png`, `com_L14.png` (and `.svg`).\n").unwrap();
    write(out, "com_position.csv", &csv)?;
    Ok(Some(result))
}

/// §3.2.2's deflections at impact (cm), normal, in-line, reversed: toe-up
/// (+) / toe-down (-) with the toe offset moved, lead with the lead offset moved.
struct ComResult {
    toe: [f64; 3],
    lead: [f64; 3],
}

/// §3.1.1, §3.2.3, §3.3.1.3 for Golfer-Medium with Club-Regular.
fn timing(report: &mut String, p: &Pairing) {
    let m = match &p.sim {
        Ok(s) => &s.metrics,
        Err(e) => return not_applicable(report, &format!("§3.1.1, §3.2.3, §3.3.1.3: Golfer-{MEDIUM} with Club-{REGULAR}"), &format!("that swing has no result: {e}")),
    };
    let info = p.setup.info();
    writeln!(report, "## §3.1.1, §3.2.3, §3.3.1.3: Golfer-{MEDIUM} with Club-{REGULAR}\n").unwrap();
    let controls: Vec<String> = control_names(info).iter().zip(&p.controls).map(|(n, v)| format!("{n} {v:.4}")).collect();
    writeln!(report, "- Controls (s): {}.", controls.join(", ")).unwrap();
    let phases: Vec<String> = m.phases.iter().map(|(v, t)| format!("{v} at {t:.3} s")).collect();
    writeln!(report, "- Variants: {} (thesis, Fig. 3.1.1.2: shoulder moves at about 0.10 s, wrist 0.12 s, arm rotation 0.20 s).", phases.join(", ")).unwrap();
    writeln!(report, "- Impact at {:.3} s.", m.impact_time).unwrap();
    writeln!(
        report,
        "- Swing plane {}° at impact (130.1°), largest {}° at {} s (165°).",
        opt(m.swing_plane_deg, 1),
        opt(m.max_swing_plane_deg, 1),
        opt(m.time_to_max_swing_plane, 3)
    )
    .unwrap();
    writeln!(
        report,
        "- Radial grip force {} N at impact (413 N), peak {} N {} s before impact (456 N, 0.01 s before).\n",
        opt(m.radial_force, 0),
        opt(m.max_radial_force, 0),
        opt(m.time_to_max_radial_force.map(|t| m.impact_time - t), 3)
    )
    .unwrap();
}

/// §3.2.3 (Figs 3.2.3.1–2): the club alone, driven by the grip loads of
/// Golfer-Medium's Club-Regular swing — all of them, all but the radial
/// force, the radial force alone — as the scenario's club replay says.
fn radial_force(report: &mut String, out: &Path, study: &Study, p: &Pairing) -> Result<Option<RadialResult>, StudyError> {
    writeln!(report, "## §3.2.3: the radial grip force removed and isolated (Golfer-{MEDIUM}, Club-{REGULAR})\n").unwrap();
    let scenario = &p.setup.scenario;
    let Some(spec) = &scenario.club_replay else {
        writeln!(report, "The scenario names no club model to replay the grip loads with (`club_replay`).\n").unwrap();
        return Ok(None);
    };
    let club_model = study.model(&spec.model)?;
    let club = &*club_model.system;
    let constants = scenario.club_constants(club.info(), &p.setup.club)?;
    let sim = p.setup.simulate(&p.controls, REPLAY_RECORDING)?;
    let replay = ClubReplay::new(club, constants, spec, p.setup.info(), &sim.rows).map_err(err)?;
    let info = club.info();
    let metrics = &scenario.metrics;
    let output = |name: &str| info.output(name).ok_or_else(|| err(format!("the club model `{}` has no output `{name}`", info.name)));
    let (Some(lead_name), Some(droop_name)) = (metrics.lead.as_deref(), metrics.droop.as_deref()) else {
        writeln!(report, "The scenario's metrics name no lead or toe output to measure the replay by.\n").unwrap();
        return Ok(None);
    };
    let (lead, toe, speed) = (output(lead_name)?, output(droop_name)?, output(&metrics.speed)?);
    writeln!(
        report,
        "`{}` alone, started where the swing's club starts and driven by the loads the golfer applied at the grip (`club_replay` in the scenario; \
        the radial force is `{}`, along the shaft).\n",
        spec.model, spec.radial
    )
    .unwrap();
    let radial = replay.radial();
    let at_impact = |loads: GripLoads<'_>, label: &str| -> Result<Vec<ReplayRow>, StudyError> {
        replay.run(loads, REPLAY_RTOL, REPLAY_ATOL).map_err(|e| err(format!("the club replay ({label}) failed: {e}")))
    };
    let cells = |r: &ReplayRow| (100.0 * r.outputs[lead], 100.0 * r.outputs[toe], r.outputs[speed]);
    writeln!(report, "| grip loads | lead at impact (cm) | toe-up (+) / toe-down (-) at impact (cm) | clubhead speed at impact (m/s) |").unwrap();
    writeln!(report, "| --- | --- | --- | --- |").unwrap();
    let mut csv = String::from("loads,t_s,lead_cm,toe_down_cm,clubhead_speed\n");
    let (mut leads, mut toes) = (Vec::new(), Vec::new());
    // Every load in turn (ours, to see which one bends the shaft); the
    // radial force's two runs are also the thesis's conditions, so they
    // keep their whole series.
    let mut decomposition = String::from("load,lead_without_cm,lead_alone_cm,toe_without_cm,toe_alone_cm\n");
    let mut per_load = String::new();
    let mut radial_runs = Vec::new();
    for name in replay.loads() {
        let (without, alone) = (at_impact(GripLoads::Without(name), name)?, at_impact(GripLoads::Only(name), name)?);
        let (w, a) = (cells(without.last().expect("recorded")), cells(alone.last().expect("recorded")));
        let from = spec.loads.get(name).map_or(String::new(), |f| format!(" (`{f}`)"));
        writeln!(per_load, "| `{name}`{from} | {:.2} | {:.2} | {:.2} | {:.2} |", w.0, a.0, w.1, a.1).unwrap();
        writeln!(decomposition, "{name},{},{},{},{}", w.0, a.0, w.1, a.1).unwrap();
        if name == radial {
            radial_runs = vec![without, alone];
        }
    }
    let conditions = ["all (the swing again)", "radial force removed", "radial force alone"];
    let runs = std::iter::once(at_impact(GripLoads::Recorded, conditions[0])?).chain(radial_runs);
    let mut result = RadialResult { impact: [(f64::NAN, f64::NAN); 3], late: [(f64::NAN, f64::NAN); 3] };
    for (i, ((rows, label), (thesis_lead, thesis_toe))) in runs.zip(conditions).zip(THESIS_GRIP_LOADS).enumerate() {
        let last = rows.last().expect("a replay records its start and end");
        let (l, t, v) = cells(last);
        // Where the first 90 % of the downswing ends (§4.7's conclusion 2).
        let late = rows.iter().find(|r| r.t >= LATE_FRACTION * last.t).unwrap_or(last);
        let (ll, lt, _) = cells(late);
        result.impact[i] = (l, t);
        result.late[i] = (ll, lt);
        writeln!(report, "| {label} | {l:.2} ({thesis_lead:.2}) | {t:.2} ({thesis_toe:.2}) | {v:.2} |").unwrap();
        // The replay takes tens of thousands of steps; a sample every
        // REPLAY_SAMPLE seconds (and the impact) draws the same curves.
        let mut next = f64::NEG_INFINITY;
        let sampled: Vec<&ReplayRow> = rows
            .iter()
            .enumerate()
            .filter(|&(i, r)| {
                let keep = r.t >= next || i + 1 == rows.len();
                if keep {
                    next = r.t + REPLAY_SAMPLE;
                }
                keep
            })
            .map(|(_, r)| r)
            .collect();
        for r in &sampled {
            let (l, t, v) = cells(r);
            writeln!(csv, "{label},{},{l},{t},{v}", r.t).unwrap();
        }
        leads.push((label.to_string(), sampled.iter().map(|r| (r.t, cells(r).0)).collect()));
        toes.push((label.to_string(), sampled.iter().map(|r| (r.t, cells(r).1)).collect()));
    }
    writeln!(report, "\nEvery grip load in turn (ours), at impact:\n").unwrap();
    writeln!(report, "| load | lead without it (cm) | lead with it alone (cm) | toe without it (cm) | toe with it alone (cm) |").unwrap();
    writeln!(report, "| --- | --- | --- | --- | --- |").unwrap();
    report.push_str(&per_load);
    let swing_lead = p.setup.info().output(lead_name).map_or(f64::NAN, |k| 100.0 * sim.rows.last().expect("recorded").outputs[k]);
    writeln!(
        report,
        "\nThe swing itself: lead {swing_lead:.4} cm at impact ({} recorded steps, DOPRI5). CSV: `radial_force.csv`, `grip_loads.csv`; plots \
        `radial_force_lead.png`, `radial_force_toe.png` (and `.svg`).\n",
        sim.rows.len()
    )
    .unwrap();
    write_line_plot(out, "radial_force_lead", "Lead (+) / lag (-) under the grip loads", "t (s)", "cm", leads).map_err(err)?;
    write_line_plot(out, "radial_force_toe", "Toe-up (+) / toe-down (-) under the grip loads", "t (s)", "cm", toes).map_err(err)?;
    write(out, "grip_loads.csv", &decomposition)?;
    write(out, "radial_force.csv", &csv)?;
    Ok(Some(result))
}

/// §3.2.3's club replays, all loads, radial force removed, radial force
/// alone: (lead, toe) in cm at impact and at [`LATE_FRACTION`] of it.
struct RadialResult {
    impact: [(f64, f64); 3],
    late: [(f64, f64); 3],
}

/// The end of "the first 90 % of the downswing" (§4.7, conclusion 2), as a
/// fraction of the impact time.
const LATE_FRACTION: f64 = 0.9;

/// Where the ball can be reached: at the torso angle of each impact, the
/// closest the clubhead comes to the ball over every arm and wrist angle with
/// the shaft straight; and the largest torso angle at which it reaches it.
fn ball_reach(report: &mut String, out: &Path, swings: &Swings) -> Result<(), StudyError> {
    let p = swings.get(MEDIUM, REGULAR);
    let reach = match Reach::new(&p.setup) {
        Ok(r) => r,
        Err(e) => {
            not_applicable(report, "Reaching the ball (ours)", &e.to_string());
            return Ok(());
        }
    };
    writeln!(report, "## Reaching the ball (ours)\n").unwrap();
    writeln!(
        report,
        "The closest the clubhead can come to the ball with the shaft straight, over every arm angle (QB3), arm rotation (QB1) and wrist angle (QC3), \
         at the torso angle (QA3) of each swing's impact; the miss is the swing's own distance across the target line.\n"
    )
    .unwrap();
    writeln!(report, "| golfer/club | QA3 at impact (deg) | closest possible (cm) | miss at impact (cm) |").unwrap();
    writeln!(report, "| --- | --- | --- | --- |").unwrap();
    let mut csv = String::from("golfer,club,qa3_at_impact_deg,closest_possible_cm,miss_cm\n");
    let qa3 = reach.pose[0];
    for q in &swings.0 {
        let Some(impact) = q.sim.as_ref().ok().and_then(|s| s.eval.result.stop.as_ref()) else { continue };
        let angle = impact.y[qa3];
        let closest = reach.closest(angle).0;
        let miss = q.metric("miss_distance_cm");
        writeln!(report, "| {}/{} | {:.1} | {:.1} | {miss:.1} |", q.setup.golfer, q.setup.club, angle.to_degrees(), 100.0 * closest).unwrap();
        writeln!(csv, "{},{},{},{},{miss}", q.setup.golfer, q.setup.club, angle.to_degrees(), 100.0 * closest).unwrap();
    }
    let start = p.setup.info().initial_q[qa3];
    match reach.last_reaching_angle(start) {
        Some((limit, pose)) => writeln!(
            report,
            "\nFrom the start (QA3 = {:.0}°) forward, the clubhead can reach the ball up to QA3 = {:.1}°, in the pose QB3 {:.0}°, \
             QB1 {:.0}°, QC3 {:.0}°; past it, as the torso turns the shoulder away, no pose of arm and wrist reaches it.\n",
            start.to_degrees(),
            limit.to_degrees(),
            pose[1].to_degrees(),
            pose[2].to_degrees(),
            pose[3].to_degrees()
        ),
        None => writeln!(report, "\nAt the start (QA3 = {:.0}°) no pose of arm and wrist reaches the ball already.\n", start.to_degrees()),
    }
    .unwrap();
    writeln!(report, "CSV: `ball_reach.csv`.\n").unwrap();
    write(out, "ball_reach.csv", &csv)
}

/// Clubhead-to-ball distance as a function of the pose, shaft straight.
struct Reach<'a> {
    system: &'a dyn gsim_system::System,
    x: Vec<f64>,
    /// Coordinate indices of [`POSE`].
    pose: [usize; 4],
    distance: usize,
}

impl<'a> Reach<'a> {
    fn new(s: &'a Setup) -> Result<Reach<'a>, StudyError> {
        let info = s.info();
        if !info.constraints.is_empty() {
            // Free angles on a grid would break the loop the model closes.
            return Err(err(format!("model `{}` has constraints; the pose search varies four angles freely and would open them", info.name)));
        }
        let mut pose = [0; 4];
        for (i, name) in POSE.iter().enumerate() {
            pose[i] = info.coordinates.iter().position(|c| c == name).ok_or_else(|| err(format!("model `{}` has no coordinate `{name}`", info.name)))?;
        }
        let distance = info.kinematic_output(BALL_DISTANCE).ok_or_else(|| err(format!("model `{}` has no output `{BALL_DISTANCE}`", info.name)))?;
        let mut x = vec![0.0; info.n_inputs()];
        let c0 = info.constants_offset();
        x[c0..c0 + s.constants.len()].copy_from_slice(&s.constants);
        Ok(Reach { system: s.system(), x, pose, distance })
    }

    fn distance(&self, x: &mut [f64], scratch: &mut gsim_system::Scratch, kin: &mut [f64], angles: &[f64; 4]) -> f64 {
        for (i, &a) in self.pose.iter().zip(angles) {
            x[1 + i] = a;
        }
        self.system.kinematic(x, scratch, kin);
        kin[self.distance]
    }

    /// The smallest distance at torso angle `qa3`, and the pose: a grid of the
    /// other three angles every 10°, then a compass search from the best few.
    fn closest(&self, qa3: f64) -> (f64, [f64; 4]) {
        let mut x = self.x.clone();
        let mut scratch = gsim_system::Scratch::for_system(self.system);
        let mut kin = vec![0.0; self.system.info().kinematic_outputs.len()];
        let mut grid = Vec::new();
        let deg = |d: i32| f64::from(d).to_radians();
        for b3 in (0..360).step_by(10) {
            for b1 in (-180..180).step_by(10) {
                for c3 in (-180..180).step_by(10) {
                    let a = [qa3, deg(b3), deg(b1), deg(c3)];
                    grid.push((self.distance(&mut x, &mut scratch, &mut kin, &a), a));
                }
            }
        }
        grid.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut best = grid[0];
        for &(mut d, mut a) in grid.iter().take(8) {
            let mut step = deg(5);
            while step > 1e-9 {
                let mut moved = false;
                for i in 1..4 {
                    for sign in [1.0, -1.0] {
                        let mut b = a;
                        b[i] += sign * step;
                        let db = self.distance(&mut x, &mut scratch, &mut kin, &b);
                        if db < d {
                            (d, a, moved) = (db, b, true);
                        }
                    }
                }
                if !moved {
                    step /= 2.0;
                }
            }
            if d < best.0 {
                best = (d, a);
            }
        }
        best
    }

    /// The largest torso angle past `start` (within a half turn) at which the
    /// ball can be reached, by bisection, and the reaching pose; `None` when
    /// it is out of reach at `start` already.
    fn last_reaching_angle(&self, start: f64) -> Option<(f64, [f64; 4])> {
        let (mut lo, mut hi) = (start, start + std::f64::consts::PI);
        let (d, mut pose) = self.closest(lo);
        if d > REACHED {
            return None;
        }
        let (d, far) = self.closest(hi);
        if d <= REACHED {
            return Some((hi, far));
        }
        while hi - lo > 1e-4 {
            let mid = 0.5 * (lo + hi);
            let (d, a) = self.closest(mid);
            if d <= REACHED {
                (lo, pose) = (mid, a);
            } else {
                hi = mid;
            }
        }
        Some((lo, pose))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reach_of_medium() -> Setup {
        Study::reference(&gsim_load::LoadOptions::default()).and_then(|s| s.setup(Some(MEDIUM), Some(REGULAR))).expect("the bundled scenario")
    }

    #[test]
    fn the_ball_is_within_reach_at_the_start_and_out_of_it_at_a_square_torso() {
        let s = reach_of_medium();
        let reach = Reach::new(&s).unwrap();
        let (d, pose) = reach.closest(270f64.to_radians());
        assert!(d <= REACHED, "{d}");
        // The distance reported is the pose's.
        let mut x = reach.x.clone();
        let mut scratch = gsim_system::Scratch::for_system(reach.system);
        let mut kin = vec![0.0; reach.system.info().kinematic_outputs.len()];
        assert_eq!(reach.distance(&mut x, &mut scratch, &mut kin, &pose), d);
        // With the shoulders square to the target line the club is too short.
        let (d, _) = reach.closest(0.0);
        assert!(d > 0.05, "{d}");
    }

    #[test]
    fn the_last_reaching_torso_angle_separates_reach_from_none() {
        let s = reach_of_medium();
        let reach = Reach::new(&s).unwrap();
        let (limit, pose) = reach.last_reaching_angle(270f64.to_radians()).expect("within reach at the start");
        assert!(limit > 300f64.to_radians() && limit < 350f64.to_radians(), "{}", limit.to_degrees());
        // The last reaching pose is the squaring rotation of §4.3: the arm
        // turned about its long axis by about a quarter turn, the wrist still cocked.
        assert!((pose[2].to_degrees().abs() - 90.0).abs() < 20.0 && pose[3].to_degrees().abs() > 20.0, "{pose:?}");
        assert!(reach.closest(pose[0]).0 <= REACHED);
        assert!(reach.closest(limit + 1e-2).0 > REACHED);
        // Started where the ball is out of reach, there is no such angle.
        assert!(reach.last_reaching_angle(0.0).is_none());
    }
}
