//! §2.3.3's club replay: the club alone, driven by the grip loads of a
//! recorded swing, moves as it did in the swing; without the radial force
//! it bends less into lead.

use gsim_tests::golfer6_in;
use sim_runtime::record::{Row, rows};
use gsim_golf::replay::{ClubReplay, GripLoads, ReplayError, ReplayRow};
use sim_runtime::controls::control_vector;
use sim_runtime::drive::{Method, DriveOptions};
use std::path::Path;

/// The scenario whose swing is replayed.
const FREE_TIMING: &str = "golfer6.free-timing.swing.json";

/// The shipped Golfer-Medium/Club-Regular swing, recorded densely (DOPRI5's
/// steps are held to tens of microseconds by the shaft dampers).
///
/// The swing is the free-timing reading's, the one these tolerances were
/// measured on; the reference reading's swing replays to 2.9e-5 m/s of its
/// clubhead speed, still an open question.
fn recorded() -> (gsim_tests::Golfer6, Vec<Row>) {
    let g = golfer6_in(FREE_TIMING, "medium", "regular");
    let controls = control_vector(g.system.info(), g.scenario.shipped_controls("medium", "regular").unwrap()).unwrap();
    let swing = g.swing();
    let method = Method::DormandPrince { rtol: 1e-9, atol: 1e-11 };
    let r = swing.run(&controls, &DriveOptions { method, record: true }).expect("the swing integrates");
    let windows = swing.windows(&controls).unwrap();
    let rows = rows(&swing, &windows, &r);
    (g, rows)
}

fn club_system() -> &'static dyn gsim_system::System {
    models::find(Path::new("club4.gmodel")).expect("bundled").system
}

fn club_constants() -> Vec<f64> {
    let g = golfer6_in(FREE_TIMING, "medium", "regular");
    g.scenario.club_constants(club_system().info(), "regular").expect("club4 has the scenario's clubs")
}

fn at_end(info: &gsim_system::ModelInfo, rows: &[ReplayRow], name: &str) -> f64 {
    rows.last().unwrap().outputs[info.output(name).unwrap()]
}

/// Tolerances of every replay here: tight, since the replay must reproduce
/// the swing, not just resemble it.
const RTOL: f64 = 1e-9;
const ATOL: f64 = 1e-11;

#[test]
fn the_recorded_loads_move_the_club_as_in_the_swing() {
    let (g, swing_rows) = recorded();
    let spec = g.scenario.club_replay.as_ref().expect("the reference scenario replays its club");
    let replay = ClubReplay::new(club_system(), club_constants(), spec, g.system.info(), &swing_rows).unwrap();
    let out = replay.run(GripLoads::Recorded, RTOL, ATOL).expect("the replay integrates");
    let (gi, ci) = (g.system.info(), club_system().info());
    let last = swing_rows.last().unwrap();
    assert!((out.last().unwrap().t - last.t).abs() < 1e-12, "the replay ends at impact");
    // Measured: 7e-9 m, 5e-9 m, 4e-7 m/s, 1e-7 rad (loads interpolated
    // linearly over ~14000 recorded steps).
    for (name, tolerance) in [("FACELEAD", 1e-6), ("DROOP", 1e-6), ("HEADSPEED", 1e-5), ("ELEV", 1e-6), ("DEV", 1e-6)] {
        let (a, b) = (at_end(ci, &out, name), last.outputs[gi.output(name).unwrap()]);
        assert!((a - b).abs() < tolerance, "{name}: replay {a}, swing {b}");
    }
}

#[test]
fn the_radial_force_pulls_the_head_into_lead_and_toe_down() {
    let (g, swing_rows) = recorded();
    let spec = g.scenario.club_replay.as_ref().unwrap();
    let replay = ClubReplay::new(club_system(), club_constants(), spec, g.system.info(), &swing_rows).unwrap();
    let ci = club_system().info();
    let run = |loads| replay.run(loads, RTOL, ATOL).expect("the replay integrates");
    let radial = replay.radial();
    assert_eq!(radial, "FG1");
    let (all, removed, only) = (run(GripLoads::Recorded), run(GripLoads::Without(radial)), run(GripLoads::Only(radial)));
    let lead = |r: &[ReplayRow]| at_end(ci, r, "FACELEAD");
    let toe = |r: &[ReplayRow]| at_end(ci, r, "DROOP");
    // §1.2.5.2: the radial force acting on the offset head can only bend
    // the shaft into lead and toe-down; without it, less lead, more toe-up.
    assert!(lead(&only) > 0.0 && toe(&only) < 0.0, "radial force alone: lead {} m, toe {} m", lead(&only), toe(&only));
    assert!(lead(&removed) < lead(&all), "removing it reduces the lead: {} vs {} m", lead(&removed), lead(&all));
    assert!(toe(&removed) > toe(&all), "and raises the toe: {} vs {} m", toe(&removed), toe(&all));
    // The club is no longer held: without the other loads it falls back.
    let speed = |r: &[ReplayRow]| at_end(ci, r, "HEADSPEED");
    assert!(speed(&only) < 0.0 && speed(&removed) < speed(&all));
}

#[test]
fn a_spec_that_does_not_fit_the_models_is_an_error() {
    let (g, swing_rows) = recorded();
    let good = g.scenario.club_replay.clone().unwrap();
    let make = |spec: &gsim_golf::scenario::ClubReplaySpec, rows: &[Row]| {
        ClubReplay::new(club_system(), club_constants(), spec, g.system.info(), rows).err()
    };
    let mut spec = good.clone();
    spec.loads.insert("FG4".into(), "GRIPF1".into());
    assert!(matches!(make(&spec, &swing_rows), Some(ReplayError::UnknownClubName { what: "input", .. })));
    let mut spec = good.clone();
    spec.loads.insert("FG1".into(), "NOSUCH".into());
    assert!(matches!(make(&spec, &swing_rows), Some(ReplayError::UnknownSwingName { .. })));
    let mut spec = good.clone();
    spec.initial.remove("WC2");
    assert!(matches!(make(&spec, &swing_rows), Some(ReplayError::UnstartedState { name }) if name == "WC2"));
    let mut spec = good.clone();
    spec.radial = "FG9".into();
    assert!(matches!(make(&spec, &swing_rows), Some(ReplayError::RadialNotALoad { name }) if name == "FG9"));
    assert!(matches!(make(&good, &swing_rows[..1]), Some(ReplayError::TooShort(1))));
    // A load to remove that drives nothing is an error too, not a no-op.
    let replay = ClubReplay::new(club_system(), club_constants(), &good, g.system.info(), &swing_rows).unwrap();
    assert!(matches!(replay.run(GripLoads::Without("FG7"), RTOL, ATOL), Err(ReplayError::UnknownLoad { name, .. }) if name == "FG7"));
}
