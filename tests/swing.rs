//! Whole swings of the reference model: integrators against each other and
//! a tight reference, event convergence, determinism, compiled against
//! interpreted equations, the switching rule and the shipped controls.

use gsim_tests::{Golfer6, golfer6, golfer6_in};
use gsim_golf::metrics::{SwingMetrics, measure};
use sim_runtime::record::rows;
use gsim_golf::objective::Objective;
use sim_runtime::drive::{Drive, DriveError, DriveOptions, DriveResult, Method};

/// Controls (TORSO onset/duration, SHOULDER onset/duration, WRIST
/// onset/duration, ARMROT onset) that reach impact with every integrator;
/// not an optimised swing.
const CONTROLS: [f64; 7] = [0.0, 0.4, 0.08, 0.4, 0.12, 0.4, 0.2];

/// The relative tolerance of [`Method::DEFAULT`].
const DEFAULT_RTOL: f64 = match Method::DEFAULT {
    Method::Rosenbrock { rtol, .. } => rtol,
    _ => panic!("the default is the Rosenbrock method"),
};

fn run(g: &Golfer6, method: Method) -> DriveResult {
    let swing = g.swing();
    swing.run(&CONTROLS, &DriveOptions { method, record: false }).expect("the swing integrates")
}

fn speed(g: &Golfer6, r: &DriveResult) -> f64 {
    let k = g.system.info().kinematic_output("HEADSPEED").expect("HEADSPEED");
    r.stop.as_ref().expect("impact").kinematic[k]
}

fn metrics(swing: &Drive<'_>, g: &Golfer6, controls: &[f64]) -> SwingMetrics {
    let r = swing.run(controls, &DriveOptions { method: Method::DEFAULT, record: true }).expect("the swing integrates");
    let windows = swing.windows(controls).expect("valid controls");
    measure(swing, &g.scenario, &r, &rows(swing, &windows, &r)).expect("impact")
}

#[test]
fn default_method_gives_the_clubhead_speed_of_a_tight_reference() {
    let g = golfer6("medium", "regular");
    let reference = run(&g, Method::REFERENCE);
    let default = run(&g, Method::DEFAULT);
    let (v_ref, v) = (speed(&g, &reference), speed(&g, &default));
    // Global error of a tolerance-controlled method: a small multiple of
    // the relative tolerance asked (1e-4); measured 1.1e-4 on this swing.
    assert!((v - v_ref).abs() < 2.0 * DEFAULT_RTOL * v_ref, "default {v} vs reference {v_ref} m/s");
    let (t_ref, t) = (reference.stop.unwrap().t, default.stop.unwrap().t);
    assert!((t - t_ref).abs() < 1e-5, "impact at {t} vs {t_ref} s");
    assert!(default.rhs_evals * 20 < reference.rhs_evals, "the stiff method takes far fewer evaluations");
}

#[test]
fn a_torque_that_stops_mid_swing_does_not_spoil_the_step_after_it() {
    // The wrist stops at 0.22 s, a breakpoint where its torque jumps to zero.
    // The rhs at the breakpoint must be the new segment's: once it carried
    // the torque of the segment before, and the time derivative formed
    // there by a forward difference across the jump threw the rigid club's
    // long steps 0.1 m/s off.
    // The golfer's strength as when this was measured (the free-timing
    // reading's); at the reference reading's, 1.17496, the default method
    // ends 2.4e-4 off (relative), past the bound below.
    let g = golfer6_in("golfer6.free-timing.swing.json", "medium", "rigid");
    let controls = [0.0, 0.4, 0.08, 0.4, 0.12, 0.1, 0.2];
    let swing = g.swing();
    let at = |method| speed(&g, &swing.run(&controls, &DriveOptions { method, record: false }).expect("the swing integrates"));
    let (v_ref, v) = (at(Method::REFERENCE), at(Method::DEFAULT));
    assert!((v - v_ref).abs() < 2.0 * DEFAULT_RTOL * v_ref, "default {v} vs reference {v_ref} m/s");
}

#[test]
fn kutta_merson_at_the_thesis_tolerances_agrees_with_the_default() {
    let g = golfer6("medium", "regular");
    let km = run(&g, Method::THESIS);
    let default = run(&g, Method::DEFAULT);
    let (a, b) = (speed(&g, &km), speed(&g, &default));
    assert!((a - b).abs() < 2.0 * DEFAULT_RTOL * a, "Kutta-Merson {a} vs default {b} m/s");
    assert_eq!(km.phases.len(), default.phases.len());
    for (p, q) in km.phases.iter().zip(&default.phases) {
        assert_eq!(p.1, q.1, "same variants in the same order");
        assert!((p.0 - q.0).abs() < 1e-5, "switch at {} vs {} s", p.0, q.0);
    }
    // The thesis's step sequence: stability holds Kutta-Merson to ~3e-5 s.
    assert!(km.steps > 5000, "{} steps", km.steps);
}

#[test]
fn event_times_converge_as_tolerances_tighten() {
    let g = golfer6("medium", "regular");
    let reference = run(&g, Method::REFERENCE);
    let t_ref = reference.stop.as_ref().unwrap().t;
    let errors: Vec<f64> = [1e-3, 1e-5, 1e-7]
        .iter()
        .map(|&rtol| {
            let r = run(&g, Method::Rosenbrock { rtol, atol: rtol * 1e-2 });
            (r.stop.unwrap().t - t_ref).abs()
        })
        .collect();
    assert!(errors[1] < errors[0] && errors[2] < errors[1], "impact-time errors {errors:?}");
    assert!(errors[2] < 1e-7, "{errors:?}");
    // Each switch too.
    let tight = run(&g, Method::Rosenbrock { rtol: 1e-8, atol: 1e-10 });
    for (p, q) in tight.phases.iter().zip(&reference.phases) {
        assert!((p.0 - q.0).abs() < 1e-7, "switch at {} vs {} s", p.0, q.0);
    }
}

#[test]
fn a_swing_is_bit_for_bit_deterministic() {
    let g = golfer6("medium", "regular");
    let swing = g.swing();
    let options = DriveOptions { method: Method::DEFAULT, record: true };
    let a = swing.run(&CONTROLS, &options).unwrap();
    let b = swing.run(&CONTROLS, &options).unwrap();
    assert_eq!(a, b);
    // On other threads, concurrently.
    let c: Vec<DriveResult> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..2).map(|_| s.spawn(|| swing.run(&CONTROLS, &options).unwrap())).collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert!(c.iter().all(|r| *r == a));
}

#[test]
fn compiled_and_interpreted_equations_give_the_same_swing() {
    let g = golfer6("medium", "regular");
    let model = gsim_tests::model("golfer6.gmodel");
    let interp = codegen::Interpreter::new(&model).expect("derives");
    let compiled = g.swing();
    let interpreted = Drive::new(&interp, &g.scenario.rules(), g.constants.clone()).expect("scenario fits");
    let a = metrics(&compiled, &g, &CONTROLS);
    let b = metrics(&interpreted, &g, &CONTROLS);
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1.0);
    let both = |x: Option<f64>, y: Option<f64>| close(x.expect("measured"), y.expect("measured"));
    assert!(close(a.clubhead_speed, b.clubhead_speed), "{} vs {}", a.clubhead_speed, b.clubhead_speed);
    assert!(close(a.impact_time, b.impact_time));
    assert!(both(a.lead_cm, b.lead_cm) && both(a.toe_down_cm, b.toe_down_cm));
    assert!(both(a.dynamic_loft_deg, b.dynamic_loft_deg) && both(a.dynamic_close_deg, b.dynamic_close_deg));
    assert!(both(a.radial_force, b.radial_force));
    assert_eq!(a.phases.len(), b.phases.len());
    assert_eq!(a.steps, b.steps);
}

#[test]
fn locks_release_when_the_muscle_can_take_over_and_the_motion_is_continuous() {
    let g = golfer6("medium", "regular");
    let swing = g.swing();
    let info = g.system.info();
    let r = swing.run(&CONTROLS, &DriveOptions { method: Method::DEFAULT, record: true }).unwrap();
    let names: Vec<&str> = r.phases.iter().map(|p| info.variants[p.1].name.as_str()).collect();
    assert_eq!(names, ["EQNS5", "EQNS6", "EQNS1"], "shoulder released first, then the wrist");
    let windows = swing.windows(&CONTROLS).unwrap();
    // The shoulder lets go after its onset, when its torque reaches the
    // holding torque: at the release the two agree.
    let t_shoulder = r.phases[1].0;
    assert!(t_shoulder > windows[1].onset);
    let rows = rows(&swing, &windows, &r);
    let before = rows.iter().rev().find(|row| row.t <= t_shoulder && row.variant == r.phases[0].1).unwrap();
    let after = rows.iter().find(|row| row.t >= t_shoulder && row.variant == r.phases[1].1).unwrap();
    assert!((before.t - t_shoulder).abs() < 1e-9 && (after.t - t_shoulder).abs() < 1e-9);
    let tab3 = info.input("TAB3").unwrap();
    let (held, free) = (before.inputs[tab3], after.inputs[tab3]);
    assert!((held - free).abs() < 1e-5 * held.abs().max(1.0), "holding {held} vs muscle {free} N m");
    // The wrist waits for t > 0.1 s.
    assert!(r.phases[2].0 > 0.1);
}

#[test]
fn bad_controls_are_errors_not_panics() {
    let g = golfer6("medium", "regular");
    let swing = g.swing();
    let o = DriveOptions::default();
    assert!(matches!(swing.run(&CONTROLS[..3], &o), Err(DriveError::Controls(_))));
    let mut nan = CONTROLS;
    nan[2] = f64::NAN;
    let e = swing.run(&nan, &o).unwrap_err();
    assert!(e.to_string().contains("not a finite time"), "{e}");
}

#[test]
fn without_muscles_the_club_never_reaches_the_ball() {
    let g = golfer6("medium", "regular");
    // Every onset after t_max: the backswing just coasts.
    let late = [1.0, 0.1, 1.0, 0.1, 1.0, 0.1, 1.0];
    let r = g.swing().run(&late, &DriveOptions::default()).unwrap();
    assert!(r.stop.is_none());
    assert_eq!(r.t_end, g.scenario.t_max);
}

#[test]
fn shipped_controls_give_a_proper_swing_for_every_golfer_and_club() {
    for scenario in gsim_golf::reproduce::THESIS_READINGS {
        shipped_swings_are_proper(scenario);
    }
}

fn shipped_swings_are_proper(scenario: &str) {
    let base = golfer6_in(scenario, "medium", "regular");
    for golfer in base.scenario.golfers.keys() {
        for club in base.scenario.clubs.keys() {
            let g = golfer6_in(scenario, golfer, club);
            let named = g.scenario.shipped_controls(golfer, club).unwrap_or_else(|| panic!("no controls for {golfer}/{club}"));
            let controls = sim_runtime::controls::control_vector(g.system.info(), named).unwrap();
            let swing = g.swing();
            let m = metrics(&swing, &g, &controls);
            let face = m.face_deviation_deg.expect("the reference scenario measures the face");
            assert!(face.abs() < 2.0, "{golfer}/{club}: face {face} deg off the target line");
            // The reference geometry puts the ball out of reach of fast
            // swings (README, "The ball"): bound the miss, do not hide it.
            let miss = m.miss_distance_cm.expect("the reference scenario measures the miss");
            assert!(miss < 80.0, "{golfer}/{club}: the clubhead misses the ball by {miss} cm");
            let objective = Objective::new(g.swing(), &g.scenario).unwrap();
            let e = objective.evaluate(&controls, &DriveOptions::default()).unwrap();
            for (p, v) in g.scenario.penalties.iter().zip(&e.parts) {
                if p.name != "miss" && p.name != "face_deviation" {
                    assert_eq!(*v, 0.0, "{golfer}/{club}: penalty {} = {v}", p.name);
                }
            }
            assert!(m.clubhead_speed > 25.0, "{golfer}/{club}: {} m/s", m.clubhead_speed);
            // The scenario's fixed controls hold, and the optimum is
            // interior: impact well before the horizon t_max.
            for (name, v) in &g.scenario.fixed {
                assert_eq!(named.get(name), Some(v), "{golfer}/{club}: fixed control {name}");
            }
            assert!(m.impact_time < g.scenario.t_max - 0.02, "{golfer}/{club}: impact at {} s, t_max {}", m.impact_time, g.scenario.t_max);
            // The golfers are calibrated with the scenario's club and this search.
            let cal = g.scenario.calibration.as_ref().expect("the readings calibrate their golfers");
            if *club == cal.club {
                let target = cal.targets[golfer];
                assert!((m.clubhead_speed - target).abs() <= cal.tolerance, "{scenario} {golfer}/{club}: {} m/s, calibrated to {target}", m.clubhead_speed);
            }
        }
    }
}

#[test]
fn the_reference_swings_keep_the_sequence_of_section_3_1_1() {
    // Read from the controls themselves, not through the timing penalties:
    // torso at t = 0, then the shoulder, then the wrist, whose activation
    // ends before the arm rotation begins; torso and shoulder on to impact.
    let g = golfer6("medium", "regular");
    assert_eq!(g.scenario.controls.len(), 12);
    for (pairing, c) in &g.scenario.controls {
        assert_eq!(c["TORSO.onset"], 0.0, "{pairing}");
        assert!(c["SHOULDER.onset"] <= c["WRIST.onset"], "{pairing}: {c:?}");
        assert!(c["WRIST.onset"] + c["WRIST.duration"] <= c["ARMROT.onset"], "{pairing}: {c:?}");
        for on in ["TORSO.duration", "SHOULDER.duration"] {
            assert!(c[on] >= g.scenario.t_max, "{pairing}: {on} {}", c[on]);
        }
    }
    // The other reading's swings break it: each wrist is on as the arm rotation starts.
    let free = golfer6_in("golfer6.free-timing.swing.json", "medium", "regular");
    for (pairing, c) in free.scenario.controls.iter().filter(|(p, _)| !p.ends_with("rigid")) {
        assert!(c["WRIST.onset"] + c["WRIST.duration"] > c["ARMROT.onset"], "{pairing}: {c:?}");
    }
}

#[test]
fn the_rigid_club_stays_rigid_when_the_arm_rotation_frees_the_golfers_joints() {
    // MUSCLE's arm-rotation onset sets SW = 1: shoulder, arm rotation and
    // wrist go free. The rigid club's shaft locks are not the golfer's and
    // must hold to impact (they once went free with the others, turning
    // Club-Rigid into Club-Regular for the last 0.13 s of every swing).
    let g = golfer6("medium", "rigid");
    let info = g.system.info();
    let swing = g.swing();
    let r = swing.run(&CONTROLS, &DriveOptions { method: Method::DEFAULT, record: true }).expect("the swing integrates");
    let impact = r.stop.as_ref().expect("impact");
    assert!(impact.t > CONTROLS[6], "impact at {} s, before the arm-rotation onset {} s", impact.t, CONTROLS[6]);
    let shaft_locks: Vec<usize> = (0..info.locks.len()).filter(|&l| info.locks[l].name.starts_with("SHAFT")).collect();
    assert_eq!(shaft_locks.len(), 6);
    for &(t, v) in &r.phases {
        let locks = &info.variants[v].locks;
        assert!(shaft_locks.iter().all(|l| locks.contains(l)), "at {t} s the variant {} frees the shaft", info.variants[v].name);
    }
    let last = r.phases.last().unwrap().1;
    assert_eq!(info.variants[last].locks.len(), shaft_locks.len(), "after the arm-rotation onset only the shaft stays locked");
    // Speeds follow the coordinates' order (U5 is QD3').
    let n_q = info.coordinates.len();
    for name in ["QD3", "QD2", "QE3", "QE2", "QF3", "QF2"] {
        let q = info.coordinates.iter().position(|c| c == name).unwrap();
        for s in r.trajectory.iter().chain([&sim_runtime::drive::Sample { t: impact.t, y: impact.y.clone(), variant: last }]) {
            assert_eq!(s.y[q], 0.0, "{name} = {} at {} s", s.y[q], s.t);
            assert_eq!(s.y[n_q + q], 0.0, "{name}' = {} at {} s", s.y[n_q + q], s.t);
        }
    }
}

#[test]
fn timing_penalties_score_the_order_of_onsets_and_a_generator_on_at_impact() {
    use gsim_golf::scenario::{Penalty, PenaltyKind, ScenarioError};
    let mut g = golfer6("medium", "regular");
    let timing = |name: &str, terms: &[(&str, f64)], high: f64| Penalty {
        name: name.to_string(),
        kind: PenaltyKind::Timing { combination: terms.iter().map(|&(t, k)| (t.to_string(), k)).collect() },
        weight: 1000.0,
        low: f64::NEG_INFINITY,
        high,
    };
    g.scenario.penalties = vec![
        timing("wrist_before_arm_rotation", &[("WRIST.onset", 1.0), ("ARMROT.onset", -1.0)], 0.0),
        timing("wrist_off_at_impact", &[("WRIST.stop", 1.0), ("impact", -1.0)], 0.0),
        timing("wrist_on_for_a_while", &[("WRIST.duration", 1.0)], f64::INFINITY),
    ];
    // TORSO, SHOULDER, WRIST (onset 0.2, stop 0.5), ARMROT onset 0.1: the
    // arm rotation starts 0.1 s before the wrist, which is on at impact.
    let controls = [0.0, 0.5, 0.03, 0.5, 0.2, 0.3, 0.1];
    let objective = Objective::new(g.swing(), &g.scenario).unwrap();
    let e = objective.evaluate(&controls, &DriveOptions::default()).unwrap();
    let impact = e.result.stop.as_ref().expect("impact").t;
    assert!(impact < 0.5, "impact at {impact} s");
    assert!((e.parts[0] - 1000.0 * 0.1).abs() < 1e-9, "order: {}", e.parts[0]);
    assert!((e.parts[1] - 1000.0 * (0.5 - impact)).abs() < 1e-9, "on at impact: {}", e.parts[1]);
    assert_eq!(e.parts[2], 0.0);
    assert!((e.penalty - e.parts.iter().sum::<f64>()).abs() < 1e-12);
    // Without impact a term in `impact` scores nothing (no_impact does).
    let late = [1.0, 0.1, 1.0, 0.1, 1.0, 0.1, 1.0];
    let e = objective.evaluate(&late, &DriveOptions::default()).unwrap();
    assert!(e.result.stop.is_none());
    assert_eq!(e.parts[1], 0.0);
    // A term the model does not have is an error that names it; so is the
    // stop of a generator without a duration.
    for bad in ["WRIST.offset", "ARMROT.stop"] {
        g.scenario.penalties = vec![timing("bad", &[(bad, 1.0)], 0.0)];
        match Objective::new(g.swing(), &g.scenario) {
            Err(ScenarioError::Unknown { name, .. }) => assert_eq!(name, bad),
            Err(e) => panic!("{bad}: {e}"),
            Ok(_) => panic!("{bad} accepted"),
        }
    }
}
