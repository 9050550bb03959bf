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

/// The metrics of a recorded swing that reached impact.
pub fn measure(drive: &Drive<'_>, scenario: &Scenario, result: &DriveResult, rows: &[Row]) -> Result<SwingMetrics, String> {
    let info = drive.info();
    let m: &MetricOutputs = &scenario.metrics;
    let impact = result.stop.as_ref().ok_or("no impact: the clubhead did not reach the ball before t_max")?;
    let speed = output(info, &m.speed)?;
    let (lead, droop, kick) = (optional(info, &m.lead)?, optional(info, &m.droop)?, optional(info, &m.kick)?);
    let (elev, dev, miss) = (optional(info, &m.elev)?, optional(info, &m.dev)?, optional(info, &m.miss)?);
    let triple = |names: &Option<[String; 3]>| -> Result<Option<[usize; 3]>, String> {
        names.as_ref().map(|n| Ok([output(info, &n[0])?, output(info, &n[1])?, output(info, &n[2])?])).transpose()
    };
    let (gf, hv, energy) = (triple(&m.grip_force)?, triple(&m.head_velocity)?, triple(&m.energy)?);
    let pts: Vec<[usize; 3]> = m.stick_points.iter().map(|p| Ok([output(info, &p[0])?, output(info, &p[1])?, output(info, &p[2])?])).collect::<Result<_, String>>()?;
    let last = rows.last().ok_or("no recorded steps")?;
    let at = |k: usize| last.outputs[k];
    let fold = |k: usize, better: fn(f64, f64) -> bool| {
        rows.iter().fold((rows[0].outputs[k], rows[0].t), |acc, r| if better(r.outputs[k], acc.0) { (r.outputs[k], r.t) } else { acc })
    };
    let max = |k: usize| fold(k, |a, b| a > b);
    let min = |k: usize| fold(k, |a, b| a < b);
    let deg = f64::to_degrees;
    let cm = |v: f64| 100.0 * v;
    // Dynamic loft and close: against the same pose with the shaft straight.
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
    let dynamic = |k: Option<usize>| -> Result<Option<f64>, String> { k.map(|k| Ok(deg(at(k) - straight(k)?))).transpose() };
    // Swing plane through the shaft and the clubhead velocity.
    let plane = match (m.plane_grip, m.plane_tip, hv, m.up) {
        (Some(g), Some(tip), Some(hv), Some(up)) => {
            if g >= pts.len() || tip >= pts.len() {
                return Err(format!("the swing plane's points {g} and {tip} are not among the {} stick points", pts.len()));
            }
            Some(move |r: &Row| -> f64 {
                let p = |i: usize| [r.outputs[pts[i][0]], r.outputs[pts[i][1]], r.outputs[pts[i][2]]];
                let (a, b) = (p(g), p(tip));
                let s = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                let v = [r.outputs[hv[0]], r.outputs[hv[1]], r.outputs[hv[2]]];
                let nrm = [s[1] * v[2] - s[2] * v[1], s[2] * v[0] - s[0] * v[2], s[0] * v[1] - s[1] * v[0]];
                let len = (nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]).sqrt();
                let c = ((nrm[0] * up[0] + nrm[1] * up[1] + nrm[2] * up[2]) / len).abs().min(1.0);
                180.0 - c.acos().to_degrees()
            })
        }
        _ => None,
    };
    let max_plane = plane.as_ref().map(|plane| {
        rows.iter().map(|r| (plane(r), r.t)).filter(|p| p.0.is_finite()).fold((f64::NEG_INFINITY, 0.0), |a, p| if p.0 > a.0 { p } else { a })
    });
    let radial = gf.map(|gf| move |r: &Row| -r.outputs[gf[0]]);
    let max_radial = radial.map(|radial| rows.iter().fold((f64::NEG_INFINITY, 0.0), |a, r| if radial(r) > a.0 { (radial(r), r.t) } else { a }));
    // Energy balance, trapezoidal work.
    let energy_check = energy.map(|[ke, pe, power]| {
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
    Ok(SwingMetrics {
        clubhead_speed: at(speed),
        kick_velocity: kick.map(at),
        max_kick_velocity: kick.map(|k| max(k).0),
        lead_cm: lead.map(|k| cm(at(k))),
        max_lead_cm: lead.map(|k| cm(max(k).0)),
        toe_down_cm: droop.map(|k| cm(at(k))),
        max_toe_down_cm: droop.map(|k| cm(min(k).0)),
        dynamic_loft_deg: dynamic(elev)?,
        dynamic_close_deg: dynamic(dev)?,
        max_lag_cm: lead.map(|k| cm(min(k).0)),
        max_toe_up_cm: droop.map(|k| cm(max(k).0)),
        time_to_max_toe_up: droop.map(|k| max(k).1),
        impact_time: impact.t,
        miss_distance_cm: miss.map(|k| cm(at(k))),
        face_elevation_deg: elev.map(|k| deg(at(k))),
        face_deviation_deg: dev.map(|k| deg(at(k))),
        swing_plane_deg: plane.as_ref().map(|p| p(last)),
        max_swing_plane_deg: max_plane.map(|p| p.0),
        time_to_max_swing_plane: max_plane.map(|p| p.1),
        radial_force: radial.map(|r| r(last)),
        max_radial_force: max_radial.map(|p| p.0),
        time_to_max_radial_force: max_radial.map(|p| p.1),
        tangential_force: gf.map(|gf| last.outputs[gf[1]].hypot(last.outputs[gf[2]])),
        energy_check,
        constraint_residual: result.constraint_residual,
        phases: result.phases.iter().map(|(t, v)| (info.variants[*v].name.clone(), *t)).collect(),
        steps: result.steps,
        rhs_evals: result.rhs_evals,
    })
}
