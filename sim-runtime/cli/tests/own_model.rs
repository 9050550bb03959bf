//! A researcher's own model, from file to optimised swing, with the command
//! line only — as the tutorial `docs/adding-a-segment.md` does it. Two models
//! written on golfer6 with `include`, copied into a fresh folder (never
//! bundled): a trail arm whose hand holds the grip (a loop closed by a
//! constraint, a joint limit, a new actuator), and a pelvis with two legs
//! standing on the ground (two loops). Each goes through `check`,
//! `assemble`, `simulate`, `swing --scenario`, `optimize --budget` and
//! `reproduce --quick --scenario`; the constraint and reaction forces are
//! checked against independent Newton–Euler balances computed from the
//! recorded motion, and the energy against its balance with dampers and
//! torques off.

use crate::common::*;
use std::path::PathBuf;

/// A folder with the user's model files and the reference model they
/// include, and a compiled-code cache of its own.
struct Project {
    dir: PathBuf,
    cache: PathBuf,
}

impl Project {
    fn new(name: &str, fixture: &str) -> Project {
        let dir = scratch_dir(name);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::copy(models().join("golfer6.gmodel"), dir.join("golfer6.gmodel")).unwrap();
        for f in std::fs::read_dir(fixtures().join(fixture)).unwrap() {
            let f = f.unwrap().path();
            std::fs::copy(&f, dir.join(f.file_name().unwrap())).unwrap();
        }
        let cache = dir.join("cache");
        Project { dir, cache }
    }

    fn run(&self, args: &[&str]) -> (i32, String, String) {
        gsim_in(Some(&self.dir), &[("GSIM_CACHE_DIR", &self.cache)], args)
    }

    /// Runs and expects success; stdout.
    fn ok(&self, args: &[&str]) -> String {
        let (code, out, err) = self.run(args);
        assert_eq!(code, 0, "gsim {args:?} failed:\n{err}");
        assert!(!err.contains("panicked"), "{err}");
        out
    }

    fn write(&self, name: &str, text: &str) {
        std::fs::write(self.dir.join(name), text).unwrap();
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }
}

/// Golfer6's coordinates and speeds: held by an assembly that closes a new
/// segment's loop around the reference pose.
const GOLFER6: &str = "QA3,QB3,QB1,QC3,QD3,QD2,QE3,QE2,QF3,QF2,U1,U2,U3,U4,U5,U6,U7,U8,U9,U10";

/// `|a - b|` relative to the larger, with a floor of `floor`.
fn relative(a: f64, b: f64, floor: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(floor)
}

/// Checks a STATE JSON's constants into a copy with some overridden.
fn with_constants(state: &str, constants: &[(&str, f64)]) -> String {
    let mut v = json(state);
    for (k, x) in constants {
        assert!(v["constants"].get(*k).is_some(), "no constant {k}");
        v["constants"][*k] = serde_json::json!(x);
    }
    v.to_string()
}

/// The instrumented trail-arm model of the balance checks: the user's model
/// plus outputs of the Newton–Euler balances, built from kinematics alone
/// (positions, velocities, accelerations of the recorded motion).
const TRAIL_BALANCE: &str = r#"
include "golfer-trailarm.gmodel"
GRAV> = G*(sin(30 deg)*N2> + sin(60 deg)*N3>)
% The club's momentum rate less its weight: the forces of the two hands.
CLUB> = MC*(A_CO_N> - GRAV>) + MD*(A_DO_N> - GRAV>) + ME*(A_EO_N> - GRAV>) + MF*(A_FO_N> - GRAV>)
output CLUB1 = dot(CLUB>, N1>), CLUB2 = dot(CLUB>, N2>), CLUB3 = dot(CLUB>, N3>)
% The trail arm's angular momentum rate about its shoulder less the moment
% of its weight: the moment of the force on the hand (the shoulder is a
% passive ball joint; the elbow's torques are internal).
ARM> = cross(P_P8_TUO>, MTU*(A_TUO_N> - GRAV>)) + dot(inertia(TUO, TU), ALF_TU_N>) + cross(W_TU_N>, dot(inertia(TUO, TU), W_TU_N>)) + cross(P_P8_TFO>, MTF*(A_TFO_N> - GRAV>)) + dot(inertia(TFO, TF), ALF_TF_N>) + cross(W_TF_N>, dot(inertia(TFO, TF), W_TF_N>))
output ARM1 = dot(ARM>, N1>), ARM2 = dot(ARM>, N2>), ARM3 = dot(ARM>, N3>)
output HAND1 = dot(P_P8_P9>, N1>), HAND2 = dot(P_P8_P9>, N2>), HAND3 = dot(P_P8_P9>, N3>)
output C11 = dot(C1>, N1>), C12 = dot(C1>, N2>), C13 = dot(C1>, N3>)
output C21 = dot(C2>, N1>), C22 = dot(C2>, N2>), C23 = dot(C2>, N3>)
output C31 = dot(C3>, N1>), C32 = dot(C3>, N2>), C33 = dot(C3>, N3>)
"#;

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

#[test]
fn a_trail_arm_goes_from_an_empty_folder_to_an_optimised_swing() {
    let p = Project::new("own-trailarm", "trailarm");
    // 1. check: the model is valid, its loop not yet closed.
    let (code, out, err) = p.run(&["check", "golfer-trailarm.gmodel"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("constraints    1: TRAILGRIP") && out.contains("limits         1: ELBOWSTOP"), "{out}");
    assert!(out.contains("TRAILGRIP_F1 TRAILGRIP_F2 TRAILGRIP_F3"), "{out}");
    assert!(err.contains("warning: the initial values violate `TRAILGRIP`") && err.contains("gsim assemble"), "{err}");
    // A simulation refuses the open loop, naming the constraint and the gap.
    let (code, _, err) = p.run(&["simulate", "golfer-trailarm.gmodel", "--t-end", "0.1"]);
    assert_eq!(code, 1);
    assert!(err.contains("the initial state violates `TRAILGRIP`") && err.contains(" m at the position level"), "{err}");

    // 2. assemble, the golfer held: only the trail arm moves.
    let state = p.ok(&["assemble", "golfer-trailarm.gmodel", "--hold", GOLFER6]);
    p.write("trailarm.state.json", &state);
    let s = json(&state);
    assert_eq!(s["q"]["QA3"].as_f64().unwrap(), 270f64.to_radians());
    assert_eq!((s["u"]["U1"].as_f64(), s["u"]["U2"].as_f64()), (Some(-5.0), Some(-5.0)));
    let elbow = s["q"]["QH"].as_f64().unwrap().to_degrees();
    assert!(elbow > 0.0 && elbow < 165.0, "the elbow is bent within its limit: {elbow} deg");
    assert!(s["u"]["UG1"].as_f64().unwrap() != 0.0, "the trail arm moves with the golfer: {state}");

    // 3. simulate: the loop stays closed to 1e-9 m.
    let sim = json(&p.ok(&["simulate", "golfer-trailarm.gmodel", "--state", "trailarm.state.json", "--t-end", "0.3", "--json", "--out", "sim"]));
    for k in ["t_end", "steps", "rhs_evaluations", "variant", "constraint_residual_max", "energy_initial", "energy_final", "state"] {
        assert!(sim.get(k).is_some(), "SIM JSON lacks `{k}`");
    }
    assert_eq!(sim["t_end"], 0.3);
    assert_eq!(sim["variant"], "EQNS5");
    let residual = sim["constraint_residual_max"].as_f64().unwrap();
    assert!(residual <= 1e-9, "loop gap {residual} m");
    assert!(sim["state"]["q"]["QH"].is_number());
    let series = Series::read(&p.path("sim/simulation.csv"));
    assert!(series.rows.len() > 10);

    // 4. The forces of the constraint and of the grip, against Newton–Euler
    // balances of the club and of the trail arm from the recorded motion.
    p.write("balance.gmodel", TRAIL_BALANCE);
    p.ok(&["simulate", "balance.gmodel", "--state", "trailarm.state.json", "--t-end", "0.3", "--out", "balance", "--variant", "EQNS1"]);
    let b = Series::read(&p.path("balance/simulation.csv"));
    let c = |r: &[f64], names: [&str; 3]| names.map(|n| r[b.col(n)]);
    let mut worst: f64 = 0.0;
    for r in &b.rows {
        let basis = [c(r, ["C11", "C12", "C13"]), c(r, ["C21", "C22", "C23"]), c(r, ["C31", "C32", "C33"])];
        let lambda = c(r, ["TRAILGRIP_F1", "TRAILGRIP_F2", "TRAILGRIP_F3"]);
        // The constraint's force on the trail hand, in N.
        let on_hand: [f64; 3] = std::array::from_fn(|i| (0..3).map(|k| lambda[k] * basis[k][i]).sum());
        // Club: lead-hand grip force (FORC, in N) plus the trail hand's reaction.
        let grip = c(r, ["FORC1", "FORC2", "FORC3"]);
        let club = c(r, ["CLUB1", "CLUB2", "CLUB3"]);
        let scale = grip.iter().chain(&on_hand).fold(1.0f64, |m, v| m.max(v.abs()));
        for i in 0..3 {
            worst = worst.max((club[i] - (grip[i] - on_hand[i])).abs() / scale);
        }
        // Trail arm: the moment of the hand's force about the shoulder.
        let moment = cross(c(r, ["HAND1", "HAND2", "HAND3"]), on_hand);
        let arm = c(r, ["ARM1", "ARM2", "ARM3"]);
        let scale = arm.iter().chain(&moment).fold(1.0f64, |m, v| m.max(v.abs()));
        for i in 0..3 {
            worst = worst.max((arm[i] - moment[i]).abs() / scale);
        }
    }
    assert!(worst <= 1e-6, "balances close to {worst:e} relative");
    // The trail hand really carries load: the grip force is not the
    // one-handed golfer's.
    let peak = b.rows.iter().map(|r| (0..3).map(|k| r[b.col(&format!("TRAILGRIP_F{}", k + 1))].powi(2)).sum::<f64>().sqrt()).fold(0.0, f64::max);
    assert!(peak > 10.0, "the trail hand's force peaks at {peak} N");

    // 5. Energy with dampers and torques off (the stop's spring stays:
    // conservative): constant to the integration error.
    p.write("still.json", &with_constants(&state, &[("D", 0.0), ("CSTOP", 0.0)]));
    let e = json(&p.ok(&["simulate", "golfer-trailarm.gmodel", "--state", "still.json", "--t-end", "0.2", "--json", "--variant", "EQNS1", "--integrator", "dopri5", "--rtol", "1e-10"]));
    let (e0, e1) = (e["energy_initial"].as_f64().unwrap(), e["energy_final"].as_f64().unwrap());
    assert!(relative(e0, e1, 1.0) <= 1e-9, "energy {e0} -> {e1} J");
    assert!(e["constraint_residual_max"].as_f64().unwrap() <= 1e-9);

    // 6. A swing: the scenario extends the reference one with the new model,
    // its start and defaults for the new actuator.
    let swing = json(&p.ok(&["swing", "--scenario", "trailarm.swing.json", "--json"]));
    assert!(swing["clubhead_speed"].as_f64().unwrap() > 10.0, "{swing}");
    assert!(swing["constraint_residual"].as_f64().unwrap() <= 1e-9, "{swing}");
    // From t = 0 in golfer6's initial variant (EQNS5; EQNS6 once the
    // shoulder, on with the torso, lets go at once) to EQNS1, every
    // muscle's lock freed by the arm-rotation onset.
    let phases = swing["phases"].as_array().unwrap();
    assert_eq!(phases[0][1], 0.0, "{phases:?}");
    assert!(["EQNS5", "EQNS6"].contains(&phases[0][0].as_str().unwrap()), "{phases:?}");
    assert_eq!(phases.last().unwrap()[0], "EQNS1", "{phases:?}");

    // 7. An optimisation over the new actuator's controls too.
    let opt = json(&p.ok(&["optimize", "--scenario", "trailarm.swing.json", "--budget", "20", "--json"]));
    assert!(opt["controls"]["ELBOW.onset"].is_number() && opt["controls"]["ELBOW.duration"].is_number(), "{opt}");
    assert!(opt["evaluations"].as_u64().unwrap() <= 20);

    // 8. Compiled code for the new model, without editing Rust: the same
    // swing to the last bit.
    let out = p.ok(&["compile", "golfer-trailarm.gmodel"]);
    assert!(out.contains("compiled golfer-trailarm.gmodel in"), "{out}");
    let compiled = json(&p.ok(&["swing", "--scenario", "trailarm.swing.json", "--json", "--backend", "compiled"]));
    let interpreted = json(&p.ok(&["swing", "--scenario", "trailarm.swing.json", "--json", "--backend", "interpreted"]));
    assert_eq!(compiled, interpreted, "compiled and interpreted swings differ");
    assert_eq!(compiled, swing, "the swing of step 6");

    // 9. The chapter-3 experiments that apply to this model.
    p.ok(&["reproduce", "--quick", "--scenario", "trailarm.swing.json", "--out", "report"]);
    let report = std::fs::read_to_string(p.path("report/REPORT.md")).unwrap();
    assert!(report.contains("Model `golfer-trailarm` (compiled (cached))"), "{report}");
    assert!(report.contains("## Table 3.1.2.1") && report.contains("## §3.1.3"), "{report}");
    assert!(report.contains("Not applicable to this model: the scenario has no `rigid` club."), "{report}");
    // The sweep swings (from the scenario's assembled initial state) succeed.
    let sweep = std::fs::read_to_string(p.path("report/stiffness_sweep.csv")).unwrap();
    let rows: Vec<&str> = sweep.lines().skip(1).collect();
    assert!(rows.len() >= 3 * 3, "a point per golfer at 50, 100 and 150 % at least: {sweep}");
    for row in &rows {
        let speed: f64 = row.split(',').nth(2).unwrap().parse().unwrap();
        assert!(speed.is_finite() && speed > 10.0, "{row}");
    }
    assert!(report.contains("Reaching the ball (ours)") && report.contains("has constraints; the pose search"), "{report}");

    // 10. An edit after compiling: the new text runs interpreted, and says so.
    let mut text = std::fs::read_to_string(p.path("golfer-trailarm.gmodel")).unwrap();
    text.push_str("\n% an edit\n");
    p.write("golfer-trailarm.gmodel", &text);
    let (code, out, err) = p.run(&["swing", "--scenario", "trailarm.swing.json"]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("golfer-trailarm.gmodel has changed since it was compiled"), "{err}");
    assert!(out.contains("(interpreted)"), "{out}");
}

/// The legs' balance: each leg's angular momentum rate about its hip less
/// the moment of its weight is the moment of the ground's force on its foot
/// (the hip is a passive ball joint; with the inputs at zero no torque acts).
const LEGS_BALANCE: &str = r#"
include "golfer-legs.gmodel"
GRAV> = G*(sin(30 deg)*N2> + sin(60 deg)*N3>)
LLEG> = cross(P_LHIP_LTHO>, MTH*(A_LTHO_N> - GRAV>)) + dot(inertia(LTHO, LTH), ALF_LTH_N>) + cross(W_LTH_N>, dot(inertia(LTHO, LTH), W_LTH_N>)) + cross(P_LHIP_LSHO>, MSH*(A_LSHO_N> - GRAV>)) + dot(inertia(LSHO, LSH), ALF_LSH_N>) + cross(W_LSH_N>, dot(inertia(LSHO, LSH), W_LSH_N>))
RLEG> = cross(P_RHIP_RTHO>, MTH*(A_RTHO_N> - GRAV>)) + dot(inertia(RTHO, RTH), ALF_RTH_N>) + cross(W_RTH_N>, dot(inertia(RTHO, RTH), W_RTH_N>)) + cross(P_RHIP_RSHO>, MSH*(A_RSHO_N> - GRAV>)) + dot(inertia(RSHO, RSH), ALF_RSH_N>) + cross(W_RSH_N>, dot(inertia(RSHO, RSH), W_RSH_N>))
output LLEG1 = dot(LLEG>, N1>), LLEG2 = dot(LLEG>, N2>), LLEG3 = dot(LLEG>, N3>)
output RLEG1 = dot(RLEG>, N1>), RLEG2 = dot(RLEG>, N2>), RLEG3 = dot(RLEG>, N3>)
output LR1 = dot(P_LHIP_LANKLE>, N1>), LR2 = dot(P_LHIP_LANKLE>, N2>), LR3 = dot(P_LHIP_LANKLE>, N3>)
output RR1 = dot(P_RHIP_RANKLE>, N1>), RR2 = dot(P_RHIP_RANKLE>, N2>), RR3 = dot(P_RHIP_RANKLE>, N3>)
"#;

#[test]
fn a_golfer_standing_on_two_legs_goes_from_an_empty_folder_to_an_optimised_swing() {
    let p = Project::new("own-legs", "legs");
    let (code, out, err) = p.run(&["check", "golfer-legs.gmodel"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("constraints    2: LFOOT RFOOT") && out.contains("limits         2: LKNEESTOP RKNEESTOP"), "{out}");
    let state = p.ok(&["assemble", "golfer-legs.gmodel", "--hold", &format!("{GOLFER6},QP3,UP")]);
    p.write("legs.state.json", &state);
    let s = json(&state);
    for knee in ["QLK", "QRK"] {
        let k = s["q"][knee].as_f64().unwrap().to_degrees();
        assert!(k > 0.0 && k < 140.0, "{knee} {k} deg");
    }
    let sim = json(&p.ok(&["simulate", "golfer-legs.gmodel", "--state", "legs.state.json", "--t-end", "0.3", "--json"]));
    assert!(sim["constraint_residual_max"].as_f64().unwrap() <= 1e-9, "{sim}");

    // The ground's forces on the feet, against each leg's balance about its hip.
    p.write("balance.gmodel", LEGS_BALANCE);
    p.ok(&["simulate", "balance.gmodel", "--state", "legs.state.json", "--t-end", "0.3", "--out", "balance", "--variant", "EQNS1"]);
    let b = Series::read(&p.path("balance/simulation.csv"));
    // Columns PREFIX1..3 of a row.
    let v = |r: &[f64], prefix: &str| -> [f64; 3] { std::array::from_fn(|k| r[b.col(&format!("{prefix}{}", k + 1))]) };
    let mut worst: f64 = 0.0;
    let mut weight_borne: f64 = 0.0;
    for r in &b.rows {
        for (leg, arm, force) in [("LLEG", "LR", "LFOOT_F"), ("RLEG", "RR", "RFOOT_F")] {
            let f = v(r, force);
            let moment = cross(v(r, arm), f);
            let rate = v(r, leg);
            let scale = rate.iter().chain(&moment).fold(1.0f64, |m, v| m.max(v.abs()));
            for i in 0..3 {
                worst = worst.max((rate[i] - moment[i]).abs() / scale);
            }
            // "Up" is sin 30 N2 + sin 60 N3: the ground pushes up.
            weight_borne = weight_borne.max(0.5 * f[1] + 0.75f64.sqrt() * f[2]);
        }
    }
    assert!(worst <= 1e-6, "leg balances close to {worst:e} relative");
    // The pelvis turns on a pin at O, which carries the upper body: the
    // ground pushes up on the feet with part of the legs' own weight.
    assert!(weight_borne > 10.0, "the ground pushes on the feet: {weight_borne} N");

    // Energy with every damper off and no torque.
    p.write("still.json", &with_constants(&state, &[("D", 0.0), ("CKNEE", 0.0)]));
    let e = json(&p.ok(&["simulate", "golfer-legs.gmodel", "--state", "still.json", "--t-end", "0.1", "--json", "--variant", "EQNS1", "--integrator", "dopri5", "--rtol", "1e-10"]));
    let (e0, e1) = (e["energy_initial"].as_f64().unwrap(), e["energy_final"].as_f64().unwrap());
    assert!(relative(e0, e1, 1.0) <= 1e-9, "energy {e0} -> {e1} J");

    let swing = json(&p.ok(&["swing", "--scenario", "legs.swing.json", "--json"]));
    assert!(swing["constraint_residual"].as_f64().unwrap() <= 1e-9, "{swing}");
    let opt = json(&p.ok(&["optimize", "--scenario", "legs.swing.json", "--budget", "12", "--json"]));
    assert!(opt["controls"]["HIPS.onset"].is_number(), "{opt}");
    p.ok(&["reproduce", "--quick", "--scenario", "legs.swing.json", "--out", "report"]);
    let report = std::fs::read_to_string(p.path("report/REPORT.md")).unwrap();
    assert!(report.contains("Model `golfer-legs` (interpreted)") && report.contains("## Table 3.1.2.1"), "{report}");
}

#[test]
fn a_loop_that_cannot_close_is_a_clear_error() {
    let p = Project::new("own-unreachable", "trailarm");
    // A forearm too short for the hand to reach the grip.
    let initial = p.ok(&["assemble", "golfer-trailarm.gmodel", "--hold", GOLFER6]);
    p.write("short.json", &with_constants(&initial, &[("LTU", 0.05), ("LTF", 0.05)]));
    let (code, _, err) = p.run(&["assemble", "golfer-trailarm.gmodel", "--state", "short.json", "--hold", GOLFER6]);
    assert_eq!(code, 1);
    assert!(err.contains("error: no consistent state near the guess") && err.contains("`TRAILGRIP`"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn redundant_constraints_are_named() {
    // The four-bar with its closure written twice.
    let dir = scratch_dir("own-redundant");
    std::fs::create_dir_all(&dir).unwrap();
    let mut text = std::fs::read_to_string(models().join("teaching/fourbar.gmodel")).unwrap();
    text.push_str("\nconstrain AGAIN: dot(P_GROUNDPIN_C>, N1>) = 0\n");
    let file = dir.join("fourbar2.gmodel");
    std::fs::write(&file, text).unwrap();
    let f = file.display().to_string();
    for args in [vec!["simulate", &f, "--t-end", "0.1"], vec!["assemble", &f]] {
        let (code, _, err) = gsim(&args);
        assert_eq!(code, 1, "{args:?}");
        assert!(err.contains("singular") && err.contains("`CLOSE_X`") && err.contains("`AGAIN`") && !err.contains("`CLOSE_Y`"), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn a_scenario_naming_what_its_model_lacks_is_located() {
    let p = Project::new("own-bad-scenario", "trailarm");
    p.write(
        "bad.swing.json",
        "{\n  \"extends\": \"trailarm.swing.json\",\n  \"release_all_at_onset\": [\"ARMROTX\"],\n  \"release\": {\"ELBOWLOCK\": {\"not_before\": 0.1}},\n  \"default_controls\": {\"ELBW.onset\": 0.1}\n}\n",
    );
    let state = p.ok(&["assemble", "golfer-trailarm.gmodel", "--hold", GOLFER6]);
    p.write("trailarm.state.json", &state);
    let (code, _, err) = p.run(&["swing", "--scenario", "bad.swing.json"]);
    assert_eq!(code, 1);
    assert!(err.contains("bad.swing.json:3:28: error: model `golfer-trailarm` has no actuator `ARMROTX`") && err.contains("did you mean `ARMROT`?"), "{err}");
    assert!(err.contains("bad.swing.json:4:15: error: model `golfer-trailarm` has no lock `ELBOWLOCK`"), "{err}");
    assert!(err.contains("bad.swing.json:5:24: error: model `golfer-trailarm` has no control `ELBW.onset`") && err.contains("did you mean `ELBOW.onset`?"), "{err}");
    // A name inherited from the scenario it extends is located there.
    p.write("bad2.swing.json", "{\"extends\": \"trailarm.swing.json\", \"model\": \"golfer6.gmodel\"}");
    let (code, _, err) = p.run(&["swing", "--scenario", "bad2.swing.json"]);
    assert_eq!(code, 1);
    assert!(err.contains("trailarm.swing.json:") && err.contains("has no control `ELBOW.onset`"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
