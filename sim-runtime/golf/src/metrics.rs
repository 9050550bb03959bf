//! Swing metrics: the rows of the thesis's Table 3.1.2.1 and the other
//! quantities of chapter 3, computed from a recorded swing.
//!
//! Definitions (outputs named by the scenario; golfer6's in brackets):
//! - **clubhead speed**: horizontal speed along the target line at impact
//!   (`HEADSPEED = V_P7_N · N1`);
//! - **lead / lag, toe-up / toe-down deflection** (§2.1.2): the shaft tip P6
//!   relative to the rigid grip line, towards the face
//!   (`FACELEAD = (P6 - P2)·C3`, which is minus Appendix C's `LEAD`) and
//!   `DROOP = (P2 - P6)·C2` — lead and toe-up positive, lag and toe-down
//!   negative, as in Table 3.1.2.1; maxima are extremes over the swing up to
//!   impact (max lag and max toe-down are the most negative values);
//! - **kick velocity** (§3.1.2): the rate of lead deflection, `d(FACELEAD)/dt`;
//! - **dynamic loft and dynamic close** (§2.3.4): the face's elevation and
//!   closing (`FACECLOSE = -DEV`) against the target at impact, minus those of
//!   the same pose with the shaft straight (shaft joint angles zero);
//! - **swing plane** (§3.3.1.3): the plane through the shaft (grip to tip) and
//!   the clubhead's velocity; its angle from the horizontal, measured as the
//!   thesis reports it, from the right horizontal (so a plane 50° above the
//!   horizontal reads 130°);
//! - **grip force** (§2.3.3): the force on the club at the grip in the grip
//!   segment's frame, radial = the pull along the shaft towards the hands
//!   (minus the outward component), tangential = the magnitude across it;
//! - **energy check** (§2.4.2): the largest `|ΔE - W| / max|E|` over the
//!   swing, `E = KE + PE` and `W` the work of the joint torques and dampers
//!   (trapezoidal rule on the accepted steps, so it measures the integration
//!   and the equations together).
//!
//! Every metric but the clubhead speed is computed only when the scenario
//! names the outputs it reads (and the model has them); otherwise it is
//! `None` and absent from SWING JSON — never zero.

use crate::scenario::{MetricOutputs, Scenario};
use gsim_system::{ModelInfo, Scratch};
use serde::Serialize;
use sim_runtime::drive::{Drive, DriveResult};
use sim_runtime::muscle::Window;
use sim_runtime::record::Row;

/// The metrics of one swing (SWING JSON, with `golfer` and `club` added by
/// the caller); `None` where the scenario names no output to compute it from.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SwingMetrics {
    /// m/s, at impact.
    pub clubhead_speed: f64,
    /// m/s, at impact.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kick_velocity: Option<f64>,
    /// m/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_kick_velocity: Option<f64>,
    /// cm, at impact.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lead_cm: Option<f64>,
    /// cm.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_lead_cm: Option<f64>,
    /// cm, at impact (negative: toe down).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub toe_down_cm: Option<f64>,
    /// cm (most negative).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_toe_down_cm: Option<f64>,
    /// Degrees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dynamic_loft_deg: Option<f64>,
    /// Degrees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dynamic_close_deg: Option<f64>,
    /// cm (most negative).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_lag_cm: Option<f64>,
    /// cm.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_toe_up_cm: Option<f64>,
    /// s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_to_max_toe_up: Option<f64>,
    /// s.
    pub impact_time: f64,
    /// Clubhead to ball across the target line at impact, cm.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub miss_distance_cm: Option<f64>,
    /// Face elevation against the target at impact, degrees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub face_elevation_deg: Option<f64>,
    /// Face deviation against the target at impact, degrees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub face_deviation_deg: Option<f64>,
    /// Swing-plane angle at impact, degrees from the right horizontal.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub swing_plane_deg: Option<f64>,
    /// Largest swing-plane angle.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_swing_plane_deg: Option<f64>,
    /// Its time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_to_max_swing_plane: Option<f64>,
    /// Radial grip force at impact, N.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub radial_force: Option<f64>,
    /// Largest radial grip force, N.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_radial_force: Option<f64>,
    /// Its time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_to_max_radial_force: Option<f64>,
    /// Tangential grip force at impact, N.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tangential_force: Option<f64>,
    /// Energy-balance residual (see the module docs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub energy_check: Option<f64>,
    /// Largest violation of a configuration constraint over the swing, in
    /// the constraint's unit (0 for a model without constraints).
    pub constraint_residual: f64,
    /// Variants entered, with their times.
    pub phases: Vec<(String, f64)>,
    /// Accepted steps and right-hand-side evaluations.
    pub steps: usize,
    /// See `steps`.
    pub rhs_evals: usize,
}

fn output(info: &ModelInfo, name: &str) -> Result<usize, String> {
    info.output(name).ok_or_else(|| format!("the model has no output `{name}` (named by the scenario's metrics)"))
}

/// The output indices of a named optional output.
fn optional(info: &ModelInfo, name: &Option<String>) -> Result<Option<usize>, String> {
    name.as_deref().map(|n| output(info, n)).transpose()
}

fn triple(info: &ModelInfo, names: &Option<[String; 3]>) -> Result<Option<[usize; 3]>, String> {
    names.as_ref().map(|n| Ok([output(info, &n[0])?, output(info, &n[1])?, output(info, &n[2])?])).transpose()
}

/// The output columns the scenario's metrics read, resolved against the
/// model once, so that the metrics themselves are a function of the
/// recorded rows alone (and testable on constructed ones).
#[derive(Clone, Debug, Default)]
struct Columns {
    speed: usize,
    lead: Option<usize>,
    droop: Option<usize>,
    kick: Option<usize>,
    elev: Option<usize>,
    dev: Option<usize>,
    miss: Option<usize>,
    grip_force: Option<[usize; 3]>,
    /// `[KE, PE, power]`.
    energy: Option<[usize; 3]>,
    /// Grip point, shaft-tip point and clubhead velocity, each `[x, y, z]`,
    /// and "up".
    plane: Option<([usize; 3], [usize; 3], [usize; 3], [f64; 3])>,
}

impl Columns {
    fn resolve(info: &ModelInfo, m: &MetricOutputs) -> Result<Self, String> {
        let pts: Vec<[usize; 3]> = m.stick_points.iter().map(|p| Ok([output(info, &p[0])?, output(info, &p[1])?, output(info, &p[2])?])).collect::<Result<_, String>>()?;
        let plane = match (m.plane_grip, m.plane_tip, triple(info, &m.head_velocity)?, m.up) {
            (Some(g), Some(tip), Some(hv), Some(up)) => {
                if g >= pts.len() || tip >= pts.len() {
                    return Err(format!("the swing plane's points {g} and {tip} are not among the {} stick points", pts.len()));
                }
                Some((pts[g], pts[tip], hv, up))
            }
            _ => None,
        };
        Ok(Columns {
            speed: output(info, &m.speed)?,
            lead: optional(info, &m.lead)?,
            droop: optional(info, &m.droop)?,
            kick: optional(info, &m.kick)?,
            elev: optional(info, &m.elev)?,
            dev: optional(info, &m.dev)?,
            miss: optional(info, &m.miss)?,
            grip_force: triple(info, &m.grip_force)?,
            energy: triple(info, &m.energy)?,
            plane,
        })
    }
}

/// The metrics of a recorded swing that reached impact.
pub fn measure(drive: &Drive<'_>, scenario: &Scenario, result: &DriveResult, rows: &[Row]) -> Result<SwingMetrics, String> {
    let info = drive.info();
    let m: &MetricOutputs = &scenario.metrics;
    let impact = result.stop.as_ref().ok_or("no impact: the clubhead did not reach the ball before t_max")?;
    let columns = Columns::resolve(info, m)?;
    // The reference of the dynamic loft and close: the impact pose with the
    // shaft straight, evaluated by the model's kinematics.
    let straight = |k: usize| -> Result<f64, String> {
        let mut pose = impact.y.clone();
        for c in &m.shaft_coordinates {
            let i = info.coordinates.iter().position(|q| q == c).ok_or_else(|| format!("no coordinate `{c}`"))?;
            pose[i] = 0.0;
        }
        let sys = drive.system();
        let mut scratch = Scratch::for_system(sys);
        let windows = vec![Window { onset: f64::INFINITY, stop: f64::INFINITY }; info.actuators.len()];
        let x = drive.inputs_at(&windows, impact.t, &pose);
        let mut kin = vec![0.0; info.kinematic_outputs.len()];
        sys.kinematic(&x, &mut scratch, &mut kin);
        let p = info.kinematic_outputs.iter().position(|&j| j == k).ok_or_else(|| format!("output `{}` is not kinematic", info.outputs[k]))?;
        Ok(kin[p])
    };
    let mut metrics = from_rows(&columns, rows, impact.t, &straight)?;
    metrics.constraint_residual = result.constraint_residual;
    metrics.phases = result.phases.iter().map(|(t, v)| (info.variants[*v].name.clone(), *t)).collect();
    metrics.steps = result.steps;
    metrics.rhs_evals = result.rhs_evals;
    Ok(metrics)
}

/// The angle of the plane through the shaft `s` and the clubhead velocity
/// `v` from the right horizontal (`up` a unit vector), degrees; NaN where
/// the two are parallel.
fn swing_plane_deg(s: [f64; 3], v: [f64; 3], up: [f64; 3]) -> f64 {
    let nrm = [s[1] * v[2] - s[2] * v[1], s[2] * v[0] - s[0] * v[2], s[0] * v[1] - s[1] * v[0]];
    let len = (nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]).sqrt();
    if len == 0.0 || !len.is_finite() {
        return f64::NAN;
    }
    let c = ((nrm[0] * up[0] + nrm[1] * up[1] + nrm[2] * up[2]) / len).abs().min(1.0);
    180.0 - c.acos().to_degrees()
}

/// The metrics of recorded rows ending at impact (`impact_t`), where
/// `straight(k)` is output `k` in the impact pose with the shaft straight.
/// The run's own counts (phases, steps, constraint residual) are left empty.
fn from_rows(c: &Columns, rows: &[Row], impact_t: f64, straight: &dyn Fn(usize) -> Result<f64, String>) -> Result<SwingMetrics, String> {
    let last = rows.last().ok_or("no recorded steps")?;
    let at = |k: usize| last.outputs[k];
    // The extreme of a series and its time (the first, on a tie).
    let extreme = |value: &dyn Fn(&Row) -> f64, better: fn(f64, f64) -> bool| {
        rows.iter().map(|r| (value(r), r.t)).filter(|p| !p.0.is_nan()).fold(None, |acc: Option<(f64, f64)>, p| match acc {
            Some(a) if !better(p.0, a.0) => Some(a),
            _ => Some(p),
        })
    };
    let max = |k: usize| extreme(&|r: &Row| r.outputs[k], |a, b| a > b);
    let min = |k: usize| extreme(&|r: &Row| r.outputs[k], |a, b| a < b);
    let deg = f64::to_degrees;
    let cm = |v: f64| 100.0 * v;
    let dynamic = |k: Option<usize>| -> Result<Option<f64>, String> { k.map(|k| Ok(deg(at(k) - straight(k)?))).transpose() };
    let plane = c.plane.map(|(g, tip, hv, up)| {
        move |r: &Row| {
            let p = |i: [usize; 3]| [r.outputs[i[0]], r.outputs[i[1]], r.outputs[i[2]]];
            let (a, b, v) = (p(g), p(tip), p(hv));
            swing_plane_deg([b[0] - a[0], b[1] - a[1], b[2] - a[2]], v, up)
        }
    });
    let max_plane = plane.as_ref().and_then(|plane| extreme(plane, |a, b| a > b));
    // The pull along the shaft towards the hands: minus the outward component.
    let radial = c.grip_force.map(|gf| move |r: &Row| -r.outputs[gf[0]]);
    let max_radial = radial.as_ref().and_then(|radial| extreme(radial, |a, b| a > b));
    // Energy balance, trapezoidal work.
    let energy_check = c.energy.map(|[ke, pe, power]| {
        let energy = |r: &Row| r.outputs[ke] + r.outputs[pe];
        let e0 = energy(&rows[0]);
        let scale = rows.iter().map(|r| energy(r).abs()).fold(0.0, f64::max).max(1e-300);
        let mut work = 0.0;
        let mut worst = 0.0f64;
        for w in rows.windows(2) {
            work += 0.5 * (w[0].outputs[power] + w[1].outputs[power]) * (w[1].t - w[0].t);
            worst = worst.max((energy(&w[1]) - e0 - work).abs() / scale);
        }
        worst
    });
    let first = |p: Option<(f64, f64)>| p.map(|p| p.0);
    Ok(SwingMetrics {
        clubhead_speed: at(c.speed),
        kick_velocity: c.kick.map(at),
        max_kick_velocity: c.kick.and_then(|k| first(max(k))),
        lead_cm: c.lead.map(|k| cm(at(k))),
        max_lead_cm: c.lead.and_then(|k| first(max(k))).map(cm),
        toe_down_cm: c.droop.map(|k| cm(at(k))),
        max_toe_down_cm: c.droop.and_then(|k| first(min(k))).map(cm),
        dynamic_loft_deg: dynamic(c.elev)?,
        dynamic_close_deg: dynamic(c.dev)?,
        max_lag_cm: c.lead.and_then(|k| first(min(k))).map(cm),
        max_toe_up_cm: c.droop.and_then(|k| first(max(k))).map(cm),
        time_to_max_toe_up: c.droop.and_then(max).map(|p| p.1),
        impact_time: impact_t,
        miss_distance_cm: c.miss.map(|k| cm(at(k))),
        face_elevation_deg: c.elev.map(|k| deg(at(k))),
        face_deviation_deg: c.dev.map(|k| deg(at(k))),
        swing_plane_deg: plane.as_ref().map(|p| p(last)),
        max_swing_plane_deg: max_plane.map(|p| p.0),
        time_to_max_swing_plane: max_plane.map(|p| p.1),
        radial_force: radial.map(|r| r(last)),
        max_radial_force: max_radial.map(|p| p.0),
        time_to_max_radial_force: max_radial.map(|p| p.1),
        tangential_force: c.grip_force.map(|gf| last.outputs[gf[1]].hypot(last.outputs[gf[2]])),
        energy_check,
        constraint_residual: 0.0,
        phases: Vec::new(),
        steps: 0,
        rhs_evals: 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows at `t = 0, dt, ..., 1` whose outputs are `f(t)`.
    fn rows(n: usize, f: impl Fn(f64) -> Vec<f64>) -> Vec<Row> {
        (0..=n)
            .map(|i| {
                let t = i as f64 / n as f64;
                Row { t, variant: 0, y: vec![], inputs: vec![], outputs: f(t), reactions: vec![], ydot: vec![] }
            })
            .collect()
    }

    fn no_straight(_: usize) -> Result<f64, String> {
        panic!("no dynamic loft or close asked")
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn speeds_deflections_and_their_extremes_are_read_at_impact_and_over_the_swing() {
        use std::f64::consts::PI;
        // Outputs: speed, lead (m), droop (m), kick (m/s), miss (m).
        // lead = 0.02 sin 2πt: max 2 cm at t = 0.25, most lag -2 cm at 0.75, 0 at impact.
        // droop = -0.03 + 0.01 cos 2πt·... : max toe-up at t = 0 (first on a tie
        // with t = 1), most toe-down at t = 0.5.
        let r = rows(400, |t| vec![40.0 + t, 0.02 * (2.0 * PI * t).sin(), 0.01 * (2.0 * PI * t).cos() - 0.005, 0.04 * PI * (2.0 * PI * t).cos() + t, 0.003]);
        let c = Columns { speed: 0, lead: Some(1), droop: Some(2), kick: Some(3), miss: Some(4), ..Columns::default() };
        let m = from_rows(&c, &r, 1.0, &no_straight).unwrap();
        assert_eq!(m.clubhead_speed, 41.0);
        assert_eq!(m.impact_time, 1.0);
        assert!(close(m.lead_cm.unwrap(), 0.0, 1e-12), "{m:?}");
        assert!(close(m.max_lead_cm.unwrap(), 2.0, 1e-12), "{m:?}");
        assert!(close(m.max_lag_cm.unwrap(), -2.0, 1e-12), "the most negative lead: {m:?}");
        assert!(close(m.toe_down_cm.unwrap(), 0.5, 1e-12), "{m:?}");
        assert!(close(m.max_toe_down_cm.unwrap(), -1.5, 1e-12), "the most negative droop: {m:?}");
        assert!(close(m.max_toe_up_cm.unwrap(), 0.5, 1e-12), "{m:?}");
        assert_eq!(m.time_to_max_toe_up, Some(0.0), "the first of equal maxima");
        assert!(close(m.kick_velocity.unwrap(), 0.04 * PI + 1.0, 1e-12), "{m:?}");
        assert!(close(m.max_kick_velocity.unwrap(), 0.04 * PI + 1.0, 1e-12), "{m:?}");
        assert!(close(m.miss_distance_cm.unwrap(), 0.3, 1e-12), "{m:?}");
        // Nothing asked, nothing computed: absent, not zero.
        for absent in [m.dynamic_loft_deg, m.dynamic_close_deg, m.face_elevation_deg, m.swing_plane_deg, m.radial_force, m.tangential_force, m.energy_check] {
            assert_eq!(absent, None);
        }
    }

    #[test]
    fn a_time_of_an_extreme_is_the_time_it_happened() {
        let r = rows(10, |t| vec![0.0, 0.0, -(t - 0.3).powi(2)]);
        let c = Columns { droop: Some(2), ..Columns::default() };
        let m = from_rows(&c, &r, 1.0, &no_straight).unwrap();
        assert!(close(m.time_to_max_toe_up.unwrap(), 0.3, 1e-12), "{m:?}");
        assert!(close(m.max_toe_up_cm.unwrap(), 0.0, 1e-12));
    }

    #[test]
    fn dynamic_loft_and_close_are_measured_against_the_straight_shaft() {
        // Face elevation 0.30 rad and closing 0.05 rad at impact; with the
        // shaft straight 0.20 and 0.08: the shaft adds 0.10 rad of loft and
        // opens the face 0.03 rad.
        let r = rows(4, |t| vec![0.0, 0.30 * t, 0.05 * t]);
        let c = Columns { elev: Some(1), dev: Some(2), ..Columns::default() };
        let straight = |k: usize| match k {
            1 => Ok(0.20),
            2 => Ok(0.08),
            _ => Err(format!("output {k} asked")),
        };
        let m = from_rows(&c, &r, 1.0, &straight).unwrap();
        assert!(close(m.dynamic_loft_deg.unwrap(), 0.10f64.to_degrees(), 1e-12), "{m:?}");
        assert!(close(m.dynamic_close_deg.unwrap(), (-0.03f64).to_degrees(), 1e-12), "{m:?}");
        // The face angles themselves are not relative to anything.
        assert!(close(m.face_elevation_deg.unwrap(), 0.30f64.to_degrees(), 1e-12));
        assert!(close(m.face_deviation_deg.unwrap(), 0.05f64.to_degrees(), 1e-12));
        // The straight pose's failure is the metric's.
        let failing = |_: usize| Err("no coordinate `QX`".to_string());
        assert_eq!(from_rows(&c, &r, 1.0, &failing).unwrap_err(), "no coordinate `QX`");
    }

    #[test]
    fn the_swing_plane_is_read_from_the_right_horizontal() {
        // Shaft from the grip (outputs 0-2) to the tip (3-5) tilted `a` about
        // the target line N1, the clubhead moving along N1 (6-8): a plane `a`
        // above the horizontal, which the thesis reports as 180° - a.
        let tilt = |t: f64| (40.0 + 20.0 * t * (1.0 - t) * 4.0).to_radians(); // 40° → 60° at t = 0.5 → 40°
        let r = rows(100, |t| {
            let a = tilt(t);
            vec![1.0, 2.0, 3.0, 1.0, 2.0 + a.cos(), 3.0 + a.sin(), 30.0, 0.0, 0.0]
        });
        let c = Columns { plane: Some(([0, 1, 2], [3, 4, 5], [6, 7, 8], [0.0, 0.0, 1.0])), ..Columns::default() };
        let m = from_rows(&c, &r, 1.0, &no_straight).unwrap();
        assert!(close(m.swing_plane_deg.unwrap(), 140.0, 1e-9), "{m:?}");
        assert!(close(m.max_swing_plane_deg.unwrap(), 140.0, 1e-9), "the plane steepest at the ends: {m:?}");
        assert_eq!(m.time_to_max_swing_plane, Some(0.0));
        // Leaning the other way reads the same angle (the plane is unoriented).
        assert!(close(swing_plane_deg([0.0, -1.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]), 135.0, 1e-12));
        // A vertical plane is 90° either way; a horizontal one 180°.
        assert!(close(swing_plane_deg([0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]), 90.0, 1e-12));
        assert!(close(swing_plane_deg([0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]), 180.0, 1e-12));
        // A shaft along the velocity spans no plane.
        assert!(swing_plane_deg([1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 0.0, 1.0]).is_nan());
        // The angle is the scene's, not its axes': the 40° plane turned by a
        // rotation that mixes every axis reads 140° still.
        let (a, b, c) = (0.7f64, -1.2f64, 2.1f64);
        let rz = |x: [f64; 3], t: f64| [t.cos() * x[0] - t.sin() * x[1], t.sin() * x[0] + t.cos() * x[1], x[2]];
        let rx = |x: [f64; 3], t: f64| [x[0], t.cos() * x[1] - t.sin() * x[2], t.sin() * x[1] + t.cos() * x[2]];
        let turn = |x: [f64; 3]| rz(rx(rz(x, a), b), c);
        let tilt = 40f64.to_radians();
        let (shaft, velocity, up) = (turn([0.0, tilt.cos(), tilt.sin()]), turn([30.0, 0.0, 0.0]), turn([0.0, 0.0, 1.0]));
        assert!(close(swing_plane_deg(shaft, velocity, up), 140.0, 1e-12), "{}", swing_plane_deg(shaft, velocity, up));
        // And from recorded rows: the shaft is tip minus grip, wherever the grip is.
        let grip = [0.3, -1.1, 0.8];
        let r = rows(4, |_| {
            let tip = [grip[0] + shaft[0], grip[1] + shaft[1], grip[2] + shaft[2]];
            [grip, tip, velocity].concat()
        });
        let c = Columns { plane: Some(([0, 1, 2], [3, 4, 5], [6, 7, 8], up)), ..Columns::default() };
        let m = from_rows(&c, &r, 1.0, &no_straight).unwrap();
        assert!(close(m.swing_plane_deg.unwrap(), 140.0, 1e-12), "{m:?}");
    }

    #[test]
    fn the_grip_force_is_resolved_into_a_pull_towards_the_hands_and_a_magnitude_across() {
        // Outward component -100 - 50 sin πt (a pull, largest at t = 0.5),
        // across 3 and 4 at impact.
        let r = rows(200, |t| vec![0.0, -100.0 - 50.0 * (std::f64::consts::PI * t).sin(), 3.0 * t, -4.0 * t]);
        let c = Columns { grip_force: Some([1, 2, 3]), ..Columns::default() };
        let m = from_rows(&c, &r, 1.0, &no_straight).unwrap();
        assert!(close(m.radial_force.unwrap(), 100.0, 1e-9), "{m:?}");
        assert!(close(m.max_radial_force.unwrap(), 150.0, 1e-9), "{m:?}");
        assert!(close(m.time_to_max_radial_force.unwrap(), 0.5, 1e-12), "{m:?}");
        assert!(close(m.tangential_force.unwrap(), 5.0, 1e-12), "{m:?}");
        // A pull that stays at its largest: its time is when it got there.
        let plateau = rows(10, |t| vec![0.0, -100.0 * t.min(0.3), 0.0, 0.0]);
        let m = from_rows(&c, &plateau, 1.0, &no_straight).unwrap();
        assert_eq!(m.time_to_max_radial_force, Some(0.3), "{m:?}");
    }

    #[test]
    fn the_energy_check_is_the_unaccounted_energy_relative_to_the_largest() {
        // Power linear in time (exact under the trapezoidal rule), energy its
        // integral: balanced to rounding.
        let balanced = |t: f64| vec![0.0, 10.0 + 3.0 * t * t, 5.0 - 2.0 * t * t, 2.0 * t];
        let c = Columns { energy: Some([1, 2, 3]), ..Columns::default() };
        let m = from_rows(&c, &rows(50, balanced), 1.0, &no_straight).unwrap();
        assert!(m.energy_check.unwrap() < 1e-14, "{m:?}");
        // 0.16 J appears from nowhere at t ≥ 0.5; the largest energy is 16.16 J.
        let leaky = |t: f64| {
            let mut o = balanced(t);
            o[1] += if t >= 0.5 { 0.16 } else { 0.0 };
            o
        };
        let m = from_rows(&c, &rows(50, leaky), 1.0, &no_straight).unwrap();
        assert!(close(m.energy_check.unwrap(), 0.16 / 16.16, 1e-12), "{m:?}");
        // Work done but not counted in the power shows the same way.
        let unpowered = |t: f64| vec![0.0, 10.0 + 3.0 * t * t, 5.0 - 2.0 * t * t, 0.0];
        let m = from_rows(&c, &rows(50, unpowered), 1.0, &no_straight).unwrap();
        assert!(close(m.energy_check.unwrap(), 1.0 / 16.0, 1e-12), "{m:?}");
    }

    #[test]
    fn the_columns_are_the_named_outputs_and_an_unknown_name_is_an_error() {
        let names = ["E", "SPEED", "LEAD", "DROOP", "KICK", "ELEV", "DEV", "MISS", "F1", "F2", "F3", "KE", "PE", "POWER",
            "GX", "GY", "GZ", "TX", "TY", "TZ", "VX", "VY", "VZ"];
        let info = ModelInfo { outputs: names.iter().map(|s| s.to_string()).collect(), ..ModelInfo::default() };
        let at = |n: &str| names.iter().position(|x| *x == n).unwrap();
        let metrics = |extra: serde_json::Value| -> MetricOutputs {
            let mut m = serde_json::json!({
                "speed": "SPEED", "lead": "LEAD", "droop": "DROOP", "kick": "KICK", "elev": "ELEV", "dev": "DEV",
                "miss": "MISS", "grip_force": ["F1", "F2", "F3"], "energy": ["KE", "PE", "POWER"],
                "stick_points": [["GX", "GY", "GZ"], ["TX", "TY", "TZ"]], "plane_grip": 0, "plane_tip": 1,
                "head_velocity": ["VX", "VY", "VZ"], "up": [0.0, 0.0, 1.0]
            });
            for (k, v) in extra.as_object().unwrap() {
                m[k] = v.clone();
            }
            serde_json::from_value(m).unwrap()
        };
        let c = Columns::resolve(&info, &metrics(serde_json::json!({}))).unwrap();
        assert_eq!(c.speed, at("SPEED"));
        assert_eq!((c.lead, c.droop, c.kick), (Some(at("LEAD")), Some(at("DROOP")), Some(at("KICK"))));
        assert_eq!((c.elev, c.dev, c.miss), (Some(at("ELEV")), Some(at("DEV")), Some(at("MISS"))));
        assert_eq!(c.grip_force, Some([at("F1"), at("F2"), at("F3")]));
        assert_eq!(c.energy, Some([at("KE"), at("PE"), at("POWER")]));
        let (g, tip, v, up) = c.plane.unwrap();
        assert_eq!((g, tip, v, up), ([at("GX"), at("GY"), at("GZ")], [at("TX"), at("TY"), at("TZ")], [at("VX"), at("VY"), at("VZ")], [0.0, 0.0, 1.0]));
        // Unnamed optional outputs stay unread; a plane needs all four parts.
        let bare = Columns::resolve(&info, &metrics(serde_json::json!({"lead": null, "up": null}))).unwrap();
        assert_eq!((bare.lead, bare.plane), (None, None));
        for (bad, why) in [
            (serde_json::json!({"droop": "DRUP"}), "the model has no output `DRUP` (named by the scenario's metrics)"),
            (serde_json::json!({"grip_force": ["F1", "F2", "F4"]}), "the model has no output `F4` (named by the scenario's metrics)"),
            (serde_json::json!({"plane_tip": 2}), "the swing plane's points 0 and 2 are not among the 2 stick points"),
        ] {
            assert_eq!(Columns::resolve(&info, &metrics(bad)).unwrap_err(), why);
        }
    }

    #[test]
    fn no_rows_is_an_error() {
        assert_eq!(from_rows(&Columns::default(), &[], 0.3, &no_straight).unwrap_err(), "no recorded steps");
    }
}
