//! End-to-end tests of the `gsim` binary: exit codes, the located error
//! format, STATE JSON handling, EVAL, SWING and OPT JSON keys (CONTRACT.md),
//! the files `swing --out` writes, and `optimize --resume`.

use crate::common::*;
use std::process::Command;

#[test]
fn a_reader_that_goes_away_ends_the_command_quietly() {
    // 1.7 MB of generated code cannot fit in a pipe's buffer: closing the
    // read end before reading makes a write fail however fast gsim is.
    let mut child = Command::new(env!("CARGO_BIN_EXE_gsim"))
        .args(["codegen", &model("golfer6.gmodel")])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("gsim runs");
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("gsim ends");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(out.status.code(), Some(141), "{err}");
}

#[test]
fn check_summarises_the_reference_model() {
    let (code, out, err) = gsim(&["check", &model("golfer6.gmodel")]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("coordinates   10: QA3 QB3 QB1 QC3 QD3 QD2 QE3 QE2 QF3 QF2"), "{out}");
    assert!(out.contains("speeds        10: U1 U2 U3 U4 U5 U6 U7 U8 U9 U10"), "{out}");
    assert!(out.contains("inputs         4: TNA TAB3 TAB1 TBC3"), "{out}");
    for v in ["EQNS1", "EQNS2", "EQNS3", "EQNS4", "EQNS5", "EQNS6"] {
        assert!(out.contains(v), "{v} missing from {out}");
    }
    for o in ["HEADSPEED", "LEAD", "DROOP", "ELEV", "DEV", "KE", "PE"] {
        assert!(out.contains(o), "{o} missing from {out}");
    }
}

#[test]
fn check_reports_every_error_located() {
    let p = scratch("bad.gmodel", "newtonian N\nframes TILT\nsimprot(N, TLT, 1, 20 deg)\nconstants K = 3 kg + 2 m\n");
    let (code, _, err) = gsim(&["check", &p]);
    assert_eq!(code, 1);
    assert!(err.contains(&format!("{p}:3:12: error: unknown frame `TLT`; did you mean `TILT`?")), "{err}");
    assert!(err.contains("3 | simprot(N, TLT, 1, 20 deg)"), "{err}");
    assert!(err.contains(&format!("{p}:4:")), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn missing_file_is_a_plain_error() {
    let (code, _, err) = gsim(&["check", "/nonexistent/x.gmodel"]);
    assert_eq!(code, 1);
    assert!(err.starts_with("error: cannot read /nonexistent/x.gmodel"), "{err}");
}

#[test]
fn eval_prints_eval_json() {
    let (code, out, err) = gsim(&["eval", &model("golfer6.gmodel"), "--variant", "EQNS5"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["variant"], "EQNS5");
    assert_eq!(v["udot"].as_object().unwrap().len(), 10);
    assert_eq!(v["qdot"].as_object().unwrap().len(), 10);
    let holding: Vec<&String> = v["holding"].as_object().unwrap().keys().collect();
    assert_eq!(holding, ["TAB3", "TBC3"]);
    // The shoulder lock: U2' = U1', the wrist: U4' = 0.
    assert_eq!(v["udot"]["U2"], v["udot"]["U1"]);
    assert_eq!(v["udot"]["U4"], 0.0);
    for o in ["HEADSPEED", "LEAD", "DROOP", "ELEV", "DEV", "KE", "PE"] {
        assert!(v["outputs"][o].is_number(), "{o}");
    }
    let (_, free, _) = gsim(&["eval", &model("golfer6.gmodel")]);
    let f: serde_json::Value = serde_json::from_str(&free).unwrap();
    assert_eq!(f["variant"], "EQNS1");
    assert!(f["holding"].as_object().unwrap().is_empty());
}

#[test]
fn eval_reads_a_state_and_rejects_what_does_not_fit() {
    let q = r#""QA3": 4.71, "QB3": 1.9, "QB1": 0.1, "QC3": -1.9, "QD3": 0.01, "QD2": 0.0, "QE3": 0.0, "QE2": 0.0, "QF3": 0.0, "QF2": 0.0"#;
    let u = r#""U1": -5, "U2": -5, "U3": 0, "U4": 0, "U5": 0, "U6": 0, "U7": 0, "U8": 0, "U9": 0, "U10": 0"#;
    let good = scratch("s.json", &format!(r#"{{"t": 0.1, "q": {{{q}}}, "u": {{{u}}}, "constants": {{"K1": 501}}, "inputs": {{"TNA": 10}}}}"#));
    let (code, out, err) = gsim(&["eval", &model("golfer6.gmodel"), "--state", &good]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    // TCD3 = -K1*QD3 - D*U5 with the overridden K1.
    assert!((v["outputs"]["TCD3"].as_f64().unwrap() + 501.0 * 0.01).abs() < 1e-12, "{out}");
    // A held input given in a locked variant.
    let (code, _, err) = gsim(&["eval", &model("golfer6.gmodel"), "--state", &good, "--variant", "EQNS5"]);
    assert_eq!(code, 0, "{err}");
    let held = scratch("h.json", &format!(r#"{{"q": {{{q}}}, "u": {{{u}}}, "inputs": {{"TAB3": 1}}}}"#));
    let (code, _, err) = gsim(&["eval", &model("golfer6.gmodel"), "--state", &held, "--variant", "EQNS5"]);
    assert_eq!(code, 1);
    assert!(err.contains("error: `TAB3` holds a lock in variant `EQNS5`"), "{err}");
    // Unknown and missing names.
    let bad = scratch("b.json", &format!(r#"{{"q": {{{q}}}, "u": {{"U1": 1}}, "constants": {{"K9": 1}}}}"#));
    let (code, _, err) = gsim(&["eval", &model("golfer6.gmodel"), "--state", &bad]);
    assert_eq!(code, 1);
    assert!(err.contains("missing speeds U2, U3"), "{err}");
    assert!(err.contains("unknown constant `K9`; did you mean `K1`?"), "{err}");
    let (code, _, err) = gsim(&["eval", &model("golfer6.gmodel"), "--variant", "EQNS7"]);
    assert_eq!(code, 1);
    assert!(err.contains("unknown variant `EQNS7`"), "{err}");
}

#[test]
fn every_command_has_help() {
    for cmd in ["check", "eval", "codegen", "swing", "optimize", "calibrate", "reproduce", "bench"].map(|c| vec![c, "--help"]).into_iter().chain([vec!["--help"]]) {
        let (code, out, _) = gsim(&cmd);
        assert_eq!(code, 0);
        assert!(out.contains("Usage"), "{out}");
    }
}

#[test]
fn swing_prints_swing_json_and_writes_its_reports() {
    let dir = scratch_dir("swing");
    let d = dir.display().to_string();
    let (code, out, err) = gsim(&["swing", "--json", "--out", &d]);
    assert_eq!(code, 0, "{err}");
    let v = json(&out);
    for k in [
        "clubhead_speed", "kick_velocity", "max_kick_velocity", "lead_cm", "max_lead_cm", "toe_down_cm", "max_toe_down_cm",
        "dynamic_loft_deg", "dynamic_close_deg", "max_lag_cm", "max_toe_up_cm", "time_to_max_toe_up", "impact_time", "penalty",
        "objective", "golfer", "club",
    ] {
        assert!(v.get(k).is_some(), "SWING JSON lacks `{k}`: {out}");
    }
    assert_eq!(v["golfer"], "medium");
    assert_eq!(v["club"], "regular");
    for f in ["swing.csv", "swing.json", "controls.json"]
        .into_iter()
        .map(String::from)
        .chain(["torques", "coordinates", "deflections", "kick_velocity", "radial_force", "stick_swing_plane", "stick_behind"].iter().flat_map(|p| [format!("{p}.png"), format!("{p}.svg")]))
    {
        let len = std::fs::metadata(dir.join(&f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 100, "{f} missing or empty");
    }
    let csv = std::fs::read_to_string(dir.join("swing.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with("t [s],variant,QA3 [rad],"), "{header}");
    assert!(header.contains("TAB3 [N*m]") || header.contains("TAB3 [N m]") || header.contains("TAB3 ["), "{header}");
    // The controls written replay the same swing.
    let (code, again, err) = gsim(&["swing", "--json", "--controls", &dir.join("controls.json").display().to_string()]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(json(&again)["clubhead_speed"], v["clubhead_speed"]);
}

#[test]
fn swing_rejects_unknown_golfers_and_bad_controls() {
    let (code, _, err) = gsim(&["swing", "--golfer", "pro"]);
    assert_eq!(code, 1);
    assert!(err.contains("unknown golfer `pro` (choose fast, medium, slow)"), "{err}");
    let p = scratch("controls.json", r#"{"TORSO.onset": 0.0}"#);
    let (code, _, err) = gsim(&["swing", "--controls", &p]);
    assert_eq!(code, 1);
    assert!(err.contains("missing control `TORSO.duration`"), "{err}");
}

#[test]
fn optimize_resumed_from_a_checkpoint_ends_as_an_uninterrupted_run() {
    let whole = scratch_dir("opt-whole");
    let (code, out, err) = gsim(&["optimize", "--budget", "300", "--seed", "5", "--json", "--out", &whole.display().to_string()]);
    assert_eq!(code, 0, "{err}");
    let a = json(&out);
    for k in ["method", "seed", "evaluations", "wall_s", "objective", "clubhead_speed", "controls", "golfer", "club"] {
        assert!(a.get(k).is_some(), "OPT JSON lacks `{k}`: {out}");
    }
    assert_eq!(a["method"], "cmaes");
    assert_eq!(a["seed"], 5);
    let history = std::fs::read_to_string(whole.join("history.csv")).unwrap();
    assert!(history.starts_with("generation,evaluations,failures,best,best_so_far\n"), "{history}");
    // Stopped half-way (as a kill after a generation would leave it), then resumed.
    let part = scratch_dir("opt-part");
    let p = part.display().to_string();
    let (code, _, err) = gsim(&["optimize", "--budget", "150", "--seed", "5", "--out", &p]);
    assert_eq!(code, 0, "{err}");
    let (code, out, err) = gsim(&["optimize", "--budget", "300", "--resume", "--json", "--out", &p]);
    assert_eq!(code, 0, "{err}");
    let b = json(&out);
    assert_eq!(a["controls"], b["controls"]);
    assert_eq!(a["objective"], b["objective"]);
    assert_eq!(a["evaluations"], b["evaluations"]);
    // Resuming needs the run's folder.
    let (code, _, err) = gsim(&["optimize", "--resume"]);
    assert_eq!(code, 1);
    assert!(err.contains("--resume needs --out DIR"), "{err}");
}

#[test]
fn optimize_from_given_controls_refines_them() {
    // The shipped controls, as `gsim swing --out` writes them.
    let dir = scratch_dir("opt-start");
    // The fast golfer: impact well before t_max (0.26 s), so a small step
    // from its optimum does not lose the impact.
    let (code, out, err) = gsim(&["swing", "--golfer", "fast", "--json", "--out", &dir.display().to_string()]);
    assert_eq!(code, 0, "{err}");
    let shipped = json(&out)["objective"].as_f64().unwrap();
    let start = dir.join("controls.json").display().to_string();
    let (code, out, err) = gsim(&["optimize", "--golfer", "fast", "--budget", "200", "--start", &start, "--json"]);
    assert_eq!(code, 0, "{err}");
    let refined = json(&out)["objective"].as_f64().unwrap();
    // A local search from an optimum never ends below it: 200 evaluations
    // around the fast golfer's shipped swing find nothing better (their best
    // is 0.7 lower), so the start itself is the result.
    assert!(refined >= shipped, "refined {refined} vs shipped {shipped}");
    assert_eq!(json(&out)["controls"], json(&std::fs::read_to_string(&start).unwrap())["controls"], "{out}");
    let (code, _, err) = gsim(&["optimize", "--method", "ga", "--start", &start]);
    assert_eq!(code, 1);
    assert!(err.contains("--start works with --method cmaes"), "{err}");
    let (code, _, err) = gsim(&["optimize", "--start", "/nonexistent/controls.json"]);
    assert_eq!(code, 1);
    assert!(err.contains("cannot read"), "{err}");
}

#[test]
fn optimize_holds_the_scenarios_fixed_controls() {
    // The bundled scenario searches the four genes of Appendix D: torso on
    // from t = 0, torso and shoulder on to impact.
    let (code, out, err) = gsim(&["optimize", "--budget", "60", "--json"]);
    assert_eq!(code, 0, "{err}");
    let c = &json(&out)["controls"];
    assert_eq!(c["TORSO.onset"], 0.0);
    assert_eq!(c["TORSO.duration"], 0.5);
    assert_eq!(c["SHOULDER.duration"], 0.5);
    // A scenario file that frees them searches all seven.
    let mut scenario = json(&std::fs::read_to_string(models().join("golfer6.swing.json")).unwrap());
    scenario.as_object_mut().unwrap().remove("fixed");
    let free = scratch("free.json", &scenario.to_string());
    let (code, out, err) = gsim(&["optimize", "--scenario", &free, "--budget", "60", "--json"]);
    assert_eq!(code, 0, "{err}");
    let c = &json(&out)["controls"];
    assert_ne!(c["TORSO.duration"], 0.5, "{out}");
    // A fixed control the model does not have is named.
    scenario["fixed"] = serde_json::json!({ "TORSO.offset": 0.0 });
    let bad = scratch("bad-fixed.json", &scenario.to_string());
    let (code, _, err) = gsim(&["optimize", "--scenario", &bad, "--budget", "60"]);
    assert_eq!(code, 1);
    assert!(err.contains(&format!("{bad}:1:")) && err.contains("has no control `TORSO.offset`") && err.contains("did you mean `TORSO.onset`?"), "{err}");
    let (code, _, err) = gsim(&["swing", "--scenario", "/nonexistent/scenario.json"]);
    assert_eq!(code, 1);
    assert!(err.contains("cannot read /nonexistent/scenario.json"), "{err}");
}

/// The `ours` column of a report CSV row whose first fields are `key`.
fn csv_value(csv: &str, key: &str) -> f64 {
    let line = csv.lines().find(|l| l.starts_with(key)).unwrap_or_else(|| panic!("no row `{key}` in\n{csv}"));
    line[key.len()..].split(',').nth(1).unwrap().parse().unwrap()
}

#[test]
fn reproduce_quick_reports_the_shipped_swings_beside_the_thesis() {
    let dir = scratch_dir("reproduce");
    let (code, out, err) = gsim(&["reproduce", "--quick", "--out", &dir.display().to_string()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("REPORT.md"), "{out}");
    let report = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    let headings = ["## Table 3.1.2.1", "## Table 3.2.1.1", "## §3.1.3", "## §3.2.2", "## §3.1.1", "## §3.2.3", "## Reaching the ball", "## Not reproduced"];
    for heading in headings.iter().chain(&["## The readings side by side", "### Table 3.1.2.1", "## The conclusions of §4.7", "# The reading `reference` in full"]) {
        assert!(report.contains(heading), "REPORT.md lacks `{heading}`:\n{report}");
    }
    // Both readings, the reference first; the thesis's value beside ours.
    assert!(report.contains("1. `reference` (`models/golfer6.swing.json`") && report.contains("2. `free-timing` (`models/golfer6.free-timing.swing.json`"), "{report}");
    assert!(report.contains("Every cell: `reference` / `free-timing` (thesis)."), "{report}");
    // Seven conclusions, each judged for both readings and the thesis's numbers.
    let conclusions: Vec<&str> = report.lines().filter(|l| l.starts_with("| (")).collect();
    assert_eq!(conclusions.len(), 7, "{report}");
    for row in &conclusions {
        assert_eq!(row.matches("reproduced**: ").count() + row.matches("not decided: ").count(), 3, "{row}");
    }
    let files = ["table_3_1_2_1.csv", "table_3_2_1_1.csv", "stiffness_sweep.csv", "com_position.csv", "radial_force.csv", "grip_loads.csv", "ball_reach.csv", "controls.json"]
        .into_iter()
        .map(String::from)
        .chain(["stiffness_sweep_slow", "stiffness_sweep_medium", "stiffness_sweep_fast", "com_L13", "com_L14", "radial_force_lead", "radial_force_toe"].iter().flat_map(|p| [format!("{p}.png"), format!("{p}.svg")]));
    // The reference reading's files beside the report, the other's in its folder.
    for f in files.chain(["free-timing/REPORT.md".to_string(), "free-timing/table_3_1_2_1.csv".to_string(), "free-timing/radial_force_toe.svg".to_string()]) {
        let len = std::fs::metadata(dir.join(&f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 30, "{f} missing or empty");
    }
    let other = std::fs::read_to_string(dir.join("free-timing/REPORT.md")).unwrap();
    assert!(other.contains("scenario `models/golfer6.free-timing.swing.json`") && other.contains("## Table 3.1.2.1"), "{other}");
    // Each reading's table holds its own swings.
    let (code, free, err) = gsim(&["swing", "--scenario", "golfer6.free-timing.swing.json", "--json"]);
    assert_eq!(code, 0, "{err}");
    let free_table = std::fs::read_to_string(dir.join("free-timing/table_3_1_2_1.csv")).unwrap();
    assert_eq!(csv_value(&free_table, "toe_down_cm,medium,regular"), json(&free)["toe_down_cm"].as_f64().unwrap());
    // Its numbers are those of the swings themselves.
    let (code, swing, err) = gsim(&["swing", "--json"]);
    assert_eq!(code, 0, "{err}");
    let swing = json(&swing);
    // Side by side, medium/regular's clubhead speed: the two readings'
    // swings, then the thesis's Table 3.1.2.1 value.
    let side = &report[report.find("## The readings side by side").unwrap()..];
    let row = side.lines().find(|l| l.starts_with("| Clubhead speed (m/s) |")).expect("the speed row");
    let speed = |v: &serde_json::Value| v["clubhead_speed"].as_f64().unwrap();
    assert_eq!(row.split(" | ").nth(5), Some(format!("{:.2} / {:.2} (44.98)", speed(&swing), speed(&json(&free))).as_str()), "{row}");
    let table = std::fs::read_to_string(dir.join("table_3_1_2_1.csv")).unwrap();
    assert_eq!(csv_value(&table, "clubhead_speed,medium,regular"), swing["clubhead_speed"].as_f64().unwrap());
    assert_eq!(csv_value(&table, "lead_cm,medium,regular"), swing["lead_cm"].as_f64().unwrap());
    // At 100 % of Club-Regular's stiffness the sweep replays the regular swing.
    let sweep = std::fs::read_to_string(dir.join("stiffness_sweep.csv")).unwrap();
    let at100: f64 = sweep.lines().find(|l| l.starts_with("medium,100,")).unwrap().split(',').nth(2).unwrap().parse().unwrap();
    assert!((at100 - swing["clubhead_speed"].as_f64().unwrap()).abs() < 1e-9, "{at100}");
    assert_eq!(sweep.lines().filter(|l| l.starts_with("medium,")).count(), 101);
    // The centre of mass where it is: the regular swing again.
    let com = std::fs::read_to_string(dir.join("com_position.csv")).unwrap();
    let normal: f64 = com.lines().find(|l| l.starts_with("L14,normal,")).unwrap().split(',').nth(3).unwrap().parse().unwrap();
    assert!((normal - swing["lead_cm"].as_f64().unwrap()).abs() < 1e-9, "{normal}");
    // With every grip load the club alone repeats the swing (the swing
    // recorded with DOPRI5 here, with the default method by `gsim swing`).
    let radial = std::fs::read_to_string(dir.join("radial_force.csv")).unwrap();
    let replayed: f64 = radial.lines().filter(|l| l.starts_with("all ")).last().unwrap().split(',').nth(2).unwrap().parse().unwrap();
    assert!((replayed - swing["lead_cm"].as_f64().unwrap()).abs() < 1e-3, "{replayed}");
    // No pose reaches the ball at the torso angle of any shipped impact.
    let reach = std::fs::read_to_string(dir.join("ball_reach.csv")).unwrap();
    assert_eq!(reach.lines().count(), 13, "{reach}");
    for row in reach.lines().skip(1) {
        let closest: f64 = row.split(',').nth(3).unwrap().parse().unwrap();
        assert!(closest > 1.0, "{row}");
    }
    // The shipped controls are not searched: search options are a usage error.
    let (code, _, err) = gsim(&["reproduce", "--quick", "--seed", "3", "--out", &dir.display().to_string()]);
    assert_eq!(code, 1);
    assert!(err.contains("cannot be used with"), "{err}");
    // A report needs a folder it can write.
    let file = scratch("not-a-folder", "");
    let (code, _, err) = gsim(&["reproduce", "--quick", "--out", &file]);
    assert_eq!(code, 1);
    assert!(err.starts_with("error: cannot create"), "{err}");
}

#[test]
fn reproduce_reports_the_swings_of_the_scenario_it_is_given() {
    // The reference scenario with other controls for medium/regular (the
    // other reading's, whose wrist is on to impact) and a timing penalty more.
    let mut scenario = json(&std::fs::read_to_string(models().join("golfer6.swing.json")).unwrap());
    scenario["controls"]["medium/regular"] = serde_json::json!({
        "TORSO.onset": 0.0, "TORSO.duration": 0.5, "SHOULDER.onset": 0.0428, "SHOULDER.duration": 0.5,
        "WRIST.onset": 0.2255, "WRIST.duration": 0.177, "ARMROT.onset": 0.1798
    });
    scenario["penalties"].as_array_mut().unwrap().push(serde_json::json!({
        "name": "wrist_off_at_impact", "weight": 1000.0, "high": 0.0,
        "kind": { "on": "timing", "combination": [["WRIST.stop", 1.0], ["impact", -1.0]] }
    }));
    scenario["reading"] = serde_json::json!({ "name": "wrist-on", "summary": "The reference with the wrist on to impact." });
    let file = scratch("wrist-on.json", &scenario.to_string());
    let dir = scratch_dir("reproduce-scenario");
    let (code, _, err) = gsim(&["reproduce", "--quick", "--scenario", &file, "--out", &dir.display().to_string()]);
    assert_eq!(code, 0, "{err}");
    let report = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    assert!(report.contains(&format!("scenario `{file}`")), "{report}");
    // One reading, and only it.
    assert!(report.contains("The reading of the thesis:\n\n1. `wrist-on`") && report.contains("Every cell: `wrist-on` (thesis)."), "{report}");
    assert!(!report.contains("free-timing") && !dir.join("free-timing").exists(), "{report}");
    let (code, swing, err) = gsim(&["swing", "--scenario", &file, "--json"]);
    assert_eq!(code, 0, "{err}");
    let swing = json(&swing);
    let (_, shipped, _) = gsim(&["swing", "--json"]);
    let speed = swing["clubhead_speed"].as_f64().unwrap();
    assert!((speed - json(&shipped)["clubhead_speed"].as_f64().unwrap()).abs() > 0.5, "the same swing as the shipped one");
    let table = std::fs::read_to_string(dir.join("table_3_1_2_1.csv")).unwrap();
    assert_eq!(csv_value(&table, "clubhead_speed,medium,regular"), speed);
    assert_eq!(csv_value(&table, "toe_down_cm,medium,regular"), swing["toe_down_cm"].as_f64().unwrap());
    // The timing penalties are scored and reported like the others: the
    // wrist stops after the arm rotation starts (by 0.2227 s), and after impact.
    let parts = swing["penalties"].as_object().unwrap();
    let wrist_late = 0.2255 + 0.177 - 0.1798;
    assert!((parts["wrist_off_before_arm_rotation"].as_f64().unwrap() - 1000.0 * wrist_late).abs() < 1e-9, "{parts:?}");
    let impact = swing["impact_time"].as_f64().unwrap();
    assert!((parts["wrist_off_at_impact"].as_f64().unwrap() - 1000.0 * (0.2255 + 0.177 - impact)).abs() < 1e-9, "{parts:?}");
    assert_eq!(parts["shoulder_before_wrist"], 0.0, "{parts:?}");
    // Two readings side by side, in the order given; one name twice is refused.
    let dir = scratch_dir("reproduce-two");
    let (code, _, err) = gsim(&["reproduce", "--quick", "--scenario", &file, "--scenario", "golfer6.free-timing.swing.json", "--out", &dir.display().to_string()]);
    assert_eq!(code, 0, "{err}");
    let report = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    assert!(report.contains("Every cell: `wrist-on` / `free-timing` (thesis)."), "{report}");
    assert!(dir.join("free-timing/REPORT.md").is_file());
    let (code, _, err) = gsim(&["reproduce", "--quick", "--scenario", &file, "--scenario", &file, "--out", &dir.display().to_string()]);
    assert_eq!(code, 1);
    assert!(err.contains("two scenarios are the reading `wrist-on`"), "{err}");
}

#[test]
fn reproduce_optimises_every_swing_without_quick() {
    // A tiny budget: this checks the path, not the optima.
    let dir = scratch_dir("reproduce-optimised");
    let (code, _, err) = gsim(&["reproduce", "--budget", "48", "--seed", "5", "--out", &dir.display().to_string()]);
    assert_eq!(code, 0, "{err}");
    // Both readings' twelve swings.
    assert_eq!(err.lines().filter(|l| l.starts_with("optimising golfer")).count(), 24, "{err}");
    let report = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    assert!(report.contains("`gsim reproduce --method cmaes --seed 5 --budget 48`"), "{report}");
    let controls = json(&std::fs::read_to_string(dir.join("controls.json")).unwrap());
    let controls = controls.as_object().unwrap();
    assert_eq!(controls.len(), 12);
    // The searches hold the scenario's fixed controls, and are not the shipped swings.
    let shipped = json(&std::fs::read_to_string(models().join("golfer6.swing.json")).unwrap());
    for (pairing, c) in controls {
        assert_eq!(c["TORSO.onset"], 0.0, "{pairing}");
        assert_ne!(c, &shipped["controls"][pairing], "{pairing}");
    }
}

#[test]
fn calibrate_prints_the_strengths_of_the_scenario_s_own_parameter_sets() {
    // The free-timing reading's golfers are its own parameter sets of
    // golfer6; a tolerance no search can miss makes one search per golfer
    // enough, so the lines printed are those sets at their shipped values.
    let file = scratch("wide.swing.json", r#"{"extends": "golfer6.free-timing.swing.json", "calibration": {"tolerance": 100.0}}"#);
    let (code, out, err) = gsim(&["calibrate", "--scenario", &file, "--budget", "24"]);
    assert_eq!(code, 0, "{err}");
    for line in ["parameters golfer.fast.free_timing: STRENGTH = 1.46658", "parameters golfer.medium.free_timing: STRENGTH = 1.11034", "parameters golfer.slow.free_timing: STRENGTH = 0.831579"] {
        assert!(out.contains(line), "{out}");
    }
    assert_eq!(err.lines().filter(|l| l.contains("STRENGTH = ") && l.contains("gives")).count(), 3, "{err}");
}
