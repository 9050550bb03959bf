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

use sim_runtime::muscle::Window;
use crate::scenario::{MetricOutputs, Scenario};
use sim_runtime::drive::{Drive, DriveResult};
use sim_runtime::record::Row;
use gsim_system::Scratch;
use serde::Serialize;

/// The metrics of one swing (SWING JSON, with `golfer` and `club` added by the caller).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SwingMetrics {
    /// m/s, at impact.
    pub clubhead_speed: f64,
    /// m/s, at impact.
    pub kick_velocity: f64,
    /// m/s.
    pub max_kick_velocity: f64,
    /// cm, at impact.
    pub lead_cm: f64,
    /// cm.
    pub max_lead_cm: f64,
    /// cm, at impact (negative: toe down).
    pub toe_down_cm: f64,
    /// cm (most negative).
    pub max_toe_down_cm: f64,
    /// Degrees.
    pub dynamic_loft_deg: f64,
    /// Degrees.
    pub dynamic_close_deg: f64,
    /// cm (most negative).
    pub max_lag_cm: f64,
    /// cm.
    pub max_toe_up_cm: f64,
    /// s.
    pub time_to_max_toe_up: f64,
    /// s.
    pub impact_time: f64,
    /// Clubhead to ball across the target line at impact, cm.
    pub miss_distance_cm: f64,
    /// Face elevation and deviation against the target at impact, degrees.
    pub face_elevation_deg: f64,
    /// See `face_elevation_deg`.
    pub face_deviation_deg: f64,
    /// Swing-plane angle at impact, degrees from the right horizontal.
    pub swing_plane_deg: f64,
    /// Largest swing-plane angle and its time.
    pub max_swing_plane_deg: f64,
    /// See `max_swing_plane_deg`.
    pub time_to_max_swing_plane: f64,
    /// Radial grip force at impact, its maximum and when, N.
    pub radial_force: f64,
    /// See `radial_force`.
    pub max_radial_force: f64,
    /// See `radial_force`.
    pub time_to_max_radial_force: f64,
    /// Tangential grip force at impact, N.
    pub tangential_force: f64,
    /// Energy-balance residual (see the module docs).
    pub energy_check: f64,
    /// Variants entered, with their times.
    pub phases: Vec<(String, f64)>,
    /// Accepted steps and right-hand-side evaluations.
    pub steps: usize,
    /// See `steps`.
    pub rhs_evals: usize,
}

fn output(info: &gsim_system::ModelInfo, name: &str) -> Result<usize, String> {
    info.output(name).ok_or_else(|| format!("the model has no output `{name}` (named by the scenario's metrics)"))
}

/// The metrics of a recorded swing that reached impact.
pub fn measure(drive: &Drive<'_>, scenario: &Scenario, result: &DriveResult, rows: &[Row]) -> Result<SwingMetrics, String> {
    let info = drive.info();
    let m: &MetricOutputs = &scenario.metrics;
    let impact = result.stop.as_ref().ok_or("no impact: the clubhead did not reach the ball before t_max")?;
    let o = |name: &str| output(info, name);
    let (speed, lead, droop, kick, elev, dev, miss) = (o(&m.speed)?, o(&m.lead)?, o(&m.droop)?, o(&m.kick)?, o(&m.elev)?, o(&m.dev)?, o(&m.miss)?);
    let gf: Vec<usize> = m.grip_force.iter().map(|n| o(n)).collect::<Result<_, _>>()?;
    let hv: Vec<usize> = m.head_velocity.iter().map(|n| o(n)).collect::<Result<_, _>>()?;
    let pts: Vec<Vec<usize>> = m.stick_points.iter().map(|p| p.iter().map(|n| o(n)).collect()).collect::<Result<_, _>>()?;
    let (ke, pe, power) = (o(&m.energy[0])?, o(&m.energy[1])?, o(&m.energy[2])?);
    let last = rows.last().ok_or("no recorded steps")?;
    let at = |k: usize| last.outputs[k];
    let fold = |k: usize, better: fn(f64, f64) -> bool| {
        rows.iter().fold((rows[0].outputs[k], rows[0].t), |acc, r| if better(r.outputs[k], acc.0) { (r.outputs[k], r.t) } else { acc })
    };
    let max = |k: usize| fold(k, |a, b| a > b);
    let min = |k: usize| fold(k, |a, b| a < b);
    // Straight-shaft pose at impact.
    let mut straight = impact.y.clone();
    for c in &m.shaft_coordinates {
        let i = info.coordinates.iter().position(|q| q == c).ok_or_else(|| format!("no coordinate `{c}`"))?;
        straight[i] = 0.0;
    }
    let sys = drive.system();
    let mut scratch = Scratch::for_system(sys);
    let windows = vec![Window { onset: f64::INFINITY, stop: f64::INFINITY }; info.actuators.len()];
    let x = drive.inputs_at(&windows, impact.t, &straight);
    let mut kin = vec![0.0; info.kinematic_outputs.len()];
    sys.kinematic(&x, &mut scratch, &mut kin);
    let kin_of = |k: usize| -> Result<f64, String> {
        let p = info.kinematic_outputs.iter().position(|&j| j == k).ok_or_else(|| format!("output `{}` is not kinematic", info.outputs[k]))?;
        Ok(kin[p])
    };
    let (elev0, dev0) = (kin_of(elev)?, kin_of(dev)?);
    let deg = f64::to_degrees;
    // Swing plane through the shaft and the clubhead velocity.
    let plane = |r: &Row| -> f64 {
        let p = |i: usize| [r.outputs[pts[i][0]], r.outputs[pts[i][1]], r.outputs[pts[i][2]]];
        let (a, b) = (p(m.plane_grip), p(m.plane_tip));
        let s = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [r.outputs[hv[0]], r.outputs[hv[1]], r.outputs[hv[2]]];
        let nrm = [s[1] * v[2] - s[2] * v[1], s[2] * v[0] - s[0] * v[2], s[0] * v[1] - s[1] * v[0]];
        let len = (nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]).sqrt();
        let up = m.up;
        let c = ((nrm[0] * up[0] + nrm[1] * up[1] + nrm[2] * up[2]) / len).abs().min(1.0);
        180.0 - deg(c.acos())
    };
    let planes: Vec<(f64, f64)> = rows.iter().map(|r| (plane(r), r.t)).collect();
    let max_plane = planes.iter().copied().filter(|p| p.0.is_finite()).fold((f64::NEG_INFINITY, 0.0), |a, p| if p.0 > a.0 { p } else { a });
    let radial = |r: &Row| -r.outputs[gf[0]];
    let tangential = |r: &Row| r.outputs[gf[1]].hypot(r.outputs[gf[2]]);
    let max_radial = rows.iter().fold((f64::NEG_INFINITY, 0.0), |a, r| if radial(r) > a.0 { (radial(r), r.t) } else { a });
    // Energy balance, trapezoidal work.
    let energy = |r: &Row| r.outputs[ke] + r.outputs[pe];
    let e0 = energy(&rows[0]);
    let scale = rows.iter().map(|r| energy(r).abs()).fold(0.0, f64::max).max(1e-300);
    let mut work = 0.0;
    let mut worst = 0.0f64;
    for w in rows.windows(2) {
        work += 0.5 * (w[0].outputs[power] + w[1].outputs[power]) * (w[1].t - w[0].t);
        worst = worst.max((energy(&w[1]) - e0 - work).abs() / scale);
    }
    let (max_toe_up, t_toe_up) = max(droop);
    Ok(SwingMetrics {
        clubhead_speed: at(speed),
        kick_velocity: at(kick),
        max_kick_velocity: max(kick).0,
        lead_cm: 100.0 * at(lead),
        max_lead_cm: 100.0 * max(lead).0,
        toe_down_cm: 100.0 * at(droop),
        max_toe_down_cm: 100.0 * min(droop).0,
        dynamic_loft_deg: deg(at(elev) - elev0),
        dynamic_close_deg: deg(at(dev) - dev0),
        max_lag_cm: 100.0 * min(lead).0,
        max_toe_up_cm: 100.0 * max_toe_up,
        time_to_max_toe_up: t_toe_up,
        impact_time: impact.t,
        miss_distance_cm: 100.0 * at(miss),
        face_elevation_deg: deg(at(elev)),
        face_deviation_deg: deg(at(dev)),
        swing_plane_deg: plane(last),
        max_swing_plane_deg: max_plane.0,
        time_to_max_swing_plane: max_plane.1,
        radial_force: radial(last),
        max_radial_force: max_radial.0,
        time_to_max_radial_force: max_radial.1,
        tangential_force: tangential(last),
        energy_check: worst,
        phases: result.phases.iter().map(|(t, v)| (info.variants[*v].name.clone(), *t)).collect(),
        steps: result.steps,
        rhs_evals: result.rhs_evals,
    })
}
