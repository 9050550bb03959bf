//! The swing metrics of a shipped swing against computations of their own
//! from the swing's CSV, the file a user gets, read back as text: each
//! metric from its definition (sim-runtime/golf/src/metrics.rs), with other
//! formulas where there are others; and the signs of lead and toe-down
//! against where the shaft's tip actually is.

use gsim_golf::metrics::{SwingMetrics, measure};
use gsim_system::{Scratch, System};
use gsim_tests::{Golfer6, golfer6};
use sim_runtime::controls::control_vector;
use sim_runtime::drive::{DriveOptions, Method};
use sim_runtime::record::{rows, write_csv};
use std::collections::HashMap;

/// A CSV file's columns by name (the header's `NAME [unit]`).
struct Csv {
    index: HashMap<String, usize>,
    rows: Vec<Vec<String>>,
}

impl Csv {
    fn read(path: &std::path::Path) -> Csv {
        let text = std::fs::read_to_string(path).unwrap();
        assert!(!text.contains('"'), "no quoted fields, so a comma splits");
        let mut lines = text.lines();
        let index = lines
            .next()
            .unwrap()
            .split(',')
            .enumerate()
            .map(|(i, h)| (h.split(" [").next().unwrap().to_string(), i))
            .collect();
        Csv { index, rows: lines.map(|l| l.split(',').map(str::to_string).collect()).collect() }
    }

    fn column(&self, name: &str) -> Vec<f64> {
        let k = *self.index.get(name).unwrap_or_else(|| panic!("no column {name}"));
        self.rows.iter().map(|r| r[k].parse().unwrap()).collect()
    }

    fn vector(&self, names: [&str; 3]) -> Vec<[f64; 3]> {
        let c = names.map(|n| self.column(n));
        (0..self.rows.len()).map(|i| [c[0][i], c[1][i], c[2][i]]).collect()
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// The largest value and its first time.
fn max_at(t: &[f64], v: &[f64]) -> (f64, f64) {
    let i = (0..v.len()).fold(0, |b, i| if v[i] > v[b] { i } else { b });
    (v[i], t[i])
}

/// The shipped medium/regular swing: its metrics as measured, its CSV, the
/// setup.
fn shipped_swing(dir: &std::path::Path) -> (Golfer6, SwingMetrics, Csv) {
    let g = golfer6("medium", "regular");
    let controls = control_vector(g.system.info(), g.scenario.shipped_controls("medium", "regular").unwrap()).unwrap();
    let swing = g.swing();
    let r = swing.run(&controls, &DriveOptions { method: Method::DEFAULT, record: true }).expect("the swing integrates");
    let rows = rows(&swing, &swing.windows(&controls).unwrap(), &r);
    let metrics = measure(&swing, &g.scenario, &r, &rows).expect("impact");
    let path = dir.join("swing.csv");
    write_csv(&path, g.system.info(), &rows).unwrap();
    (g, metrics, Csv::read(&path))
}

/// Kinematic output `name` of the last row's pose with the coordinates in
/// `zero` set to 0, and the pose's other coordinates moved by `moved`.
fn pose_output(g: &Golfer6, csv: &Csv, zero: &[&str], moved: &[(&str, f64)], name: &str) -> f64 {
    let sys: &dyn System = &*g.system;
    let info = sys.info();
    let last = |c: &str| *csv.column(c).last().unwrap();
    let mut x = vec![last("t")];
    for q in &info.coordinates {
        let d = moved.iter().find(|(n, _)| n == q).map_or(0.0, |m| m.1);
        x.push(if zero.contains(&q.as_str()) { 0.0 } else { last(q) + d });
    }
    x.extend(info.speeds.iter().map(|u| last(u)));
    x.extend(&g.constants);
    x.extend(info.inputs.iter().map(|i| last(i)));
    let mut kin = vec![0.0; info.kinematic_outputs.len()];
    sys.kinematic(&x, &mut Scratch::for_system(sys), &mut kin);
    let k = info.kinematic_output(name).unwrap_or_else(|| panic!("{name} is not kinematic"));
    kin[k]
}

const SHAFT: [&str; 6] = ["QD3", "QD2", "QE3", "QE2", "QF3", "QF2"];

#[test]
fn the_shipped_swings_metrics_agree_with_its_csv() {
    let dir = std::env::temp_dir().join(format!("gsim-metrics-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (g, m, csv) = shipped_swing(&dir);
    let t = csv.column("t");
    let last = |c: &str| *csv.column(c).last().unwrap();
    let close = |what: &str, got: f64, want: f64, tol: f64| assert!((got - want).abs() <= tol * want.abs().max(1.0), "{what}: measured {got}, from the CSV {want}");
    close("impact time", m.impact_time, *t.last().unwrap(), 1e-15);
    close("clubhead speed", m.clubhead_speed, last("HEADSPEED"), 1e-15);
    // Deflections in cm; their extremes over the swing.
    let (lead, droop) = (csv.column("FACELEAD"), csv.column("DROOP"));
    close("lead", m.lead_cm.unwrap(), 100.0 * last("FACELEAD"), 1e-14);
    close("max lead", m.max_lead_cm.unwrap(), 100.0 * max_at(&t, &lead).0, 1e-14);
    close("max lag", m.max_lag_cm.unwrap(), -100.0 * max_at(&t, &lead.iter().map(|v| -v).collect::<Vec<_>>()).0, 1e-14);
    close("toe down", m.toe_down_cm.unwrap(), 100.0 * last("DROOP"), 1e-14);
    close("max toe down", m.max_toe_down_cm.unwrap(), -100.0 * max_at(&t, &droop.iter().map(|v| -v).collect::<Vec<_>>()).0, 1e-14);
    let (toe_up, toe_up_t) = max_at(&t, &droop);
    close("max toe up", m.max_toe_up_cm.unwrap(), 100.0 * toe_up, 1e-14);
    close("time to max toe up", m.time_to_max_toe_up.unwrap(), toe_up_t, 1e-15);
    close("kick velocity", m.kick_velocity.unwrap(), last("FACEKICK"), 1e-14);
    close("max kick velocity", m.max_kick_velocity.unwrap(), max_at(&t, &csv.column("FACEKICK")).0, 1e-14);
    close("miss distance", m.miss_distance_cm.unwrap(), 100.0 * last("BALLMISS"), 1e-14);
    close("face elevation", m.face_elevation_deg.unwrap(), last("ELEV").to_degrees(), 1e-14);
    close("face deviation", m.face_deviation_deg.unwrap(), last("FACECLOSE").to_degrees(), 1e-14);
    // Dynamic loft and close: against the impact pose with the shaft straight.
    let straight = |name: &str| pose_output(&g, &csv, &SHAFT, &[], name);
    close("dynamic loft", m.dynamic_loft_deg.unwrap(), (last("ELEV") - straight("ELEV")).to_degrees(), 1e-12);
    close("dynamic close", m.dynamic_close_deg.unwrap(), (last("FACECLOSE") - straight("FACECLOSE")).to_degrees(), 1e-12);
    assert!(m.dynamic_loft_deg.unwrap().abs() > 0.5, "the bent shaft changes the loft: {m:?}");
    // Swing plane: the tilt of the plane through grip, tip and clubhead
    // velocity from the horizontal, as the angle between its normal and "up"
    // by atan2 (the library takes an arccosine).
    let up = g.scenario.metrics.up.unwrap();
    let (grip, tip, v) = (csv.vector(["POP2X", "POP2Y", "POP2Z"]), csv.vector(["POP6X", "POP6Y", "POP6Z"]), csv.vector(["VP7X", "VP7Y", "VP7Z"]));
    let plane: Vec<f64> = (0..t.len())
        .map(|i| {
            let n = cross(sub(tip[i], grip[i]), v[i]);
            180.0 - norm(cross(n, up)).atan2(dot(n, up).abs()).to_degrees()
        })
        .collect();
    close("swing plane", m.swing_plane_deg.unwrap(), *plane.last().unwrap(), 1e-10);
    let (max_plane, max_plane_t) = max_at(&t, &plane);
    close("max swing plane", m.max_swing_plane_deg.unwrap(), max_plane, 1e-10);
    close("time to max swing plane", m.time_to_max_swing_plane.unwrap(), max_plane_t, 1e-15);
    // Grip force: the pull towards the hands and the magnitude across.
    let radial: Vec<f64> = csv.column("GRIPF1").iter().map(|f| -f).collect();
    close("radial force", m.radial_force.unwrap(), *radial.last().unwrap(), 1e-14);
    let (max_radial, max_radial_t) = max_at(&t, &radial);
    close("max radial force", m.max_radial_force.unwrap(), max_radial, 1e-14);
    close("time to max radial force", m.time_to_max_radial_force.unwrap(), max_radial_t, 1e-15);
    close("tangential force", m.tangential_force.unwrap(), last("GRIPF2").hypot(last("GRIPF3")), 1e-14);
    // Energy balance, trapezoidal work.
    let (ke, pe, power) = (csv.column("KE"), csv.column("PE"), csv.column("POWER"));
    let e: Vec<f64> = ke.iter().zip(&pe).map(|(k, p)| k + p).collect();
    let scale = e.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    let (mut work, mut worst) = (0.0, 0.0f64);
    for i in 1..t.len() {
        work += 0.5 * (power[i - 1] + power[i]) * (t[i] - t[i - 1]);
        worst = worst.max((e[i] - e[0] - work).abs() / scale);
    }
    close("energy check", m.energy_check.unwrap(), worst, 1e-9);
    std::fs::remove_dir_all(&dir).ok();
}

/// Lead and toe-down mean where the tip is: positive lead when the bent
/// shaft puts its tip ahead of the straight shaft's towards the target
/// (N1, the clubhead's direction at impact), negative toe-down when it puts
/// it below (against "up"); and bending a shaft joint towards the target
/// raises the lead, towards the ground lowers the toe.
#[test]
fn lead_and_toe_down_have_the_signs_of_where_the_tip_is() {
    let dir = std::env::temp_dir().join(format!("gsim-signs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (g, m, csv) = shipped_swing(&dir);
    let up = g.scenario.metrics.up.unwrap();
    let tip = |zero: &[&str], moved: &[(&str, f64)]| ["POP6X", "POP6Y", "POP6Z"].map(|c| pose_output(&g, &csv, zero, moved, c));
    let bend = sub(tip(&[], &[]), tip(&SHAFT, &[]));
    // "Above" across the shaft: along up's component normal to the shaft.
    let grip = ["POP2X", "POP2Y", "POP2Z"].map(|c| pose_output(&g, &csv, &[], &[], c));
    let shaft = sub(tip(&SHAFT, &[]), grip);
    let s = shaft.map(|x| x / norm(shaft));
    let across = sub(up, s.map(|x| x * dot(up, s)));
    let across = across.map(|x| x / norm(across));
    let (ahead, above) = (bend[0], dot(bend, across));
    eprintln!("tip {:.2} cm ahead, {:.2} cm above the straight shaft's; lead {:.2} cm, toe {:.2} cm", 100.0 * ahead, 100.0 * above, m.lead_cm.unwrap(), m.toe_down_cm.unwrap());
    assert!(m.lead_cm.unwrap() * ahead > 0.0, "lead {} cm, tip {ahead} m ahead", m.lead_cm.unwrap());
    assert!(m.toe_down_cm.unwrap() * above > 0.0, "toe {} cm, tip {above} m above", m.toe_down_cm.unwrap());
    // Each shaft joint, bent a little: the output moves with the tip.
    let (mut forward, mut upward) = ((0.0f64, ""), (0.0f64, ""));
    for q in SHAFT {
        let d = sub(tip(&[], &[(q, 1e-4)]), tip(&[], &[]));
        if d[0].abs() > forward.0.abs() {
            forward = (d[0], q);
        }
        if dot(d, up).abs() > upward.0.abs() {
            upward = (dot(d, up), q);
        }
    }
    let moved = |q: &str, name: &str| pose_output(&g, &csv, &[], &[(q, 1e-4)], name) - pose_output(&g, &csv, &[], &[], name);
    assert!(moved(forward.1, "FACELEAD") * forward.0 > 0.0, "{}: tip forward {} m, lead {}", forward.1, forward.0, moved(forward.1, "FACELEAD"));
    assert!(moved(upward.1, "DROOP") * upward.0 > 0.0, "{}: tip up {} m, droop {}", upward.1, upward.0, moved(upward.1, "DROOP"));
    std::fs::remove_dir_all(&dir).ok();
}
