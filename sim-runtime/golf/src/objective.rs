//! The objective of a swing: horizontal clubhead speed at impact minus
//! penalties (thesis §2.2.1), with the penalties read from the scenario.
//!
//! Each penalty is `weight · violation`, the violation being how far a value
//! lies outside its allowed band `[low, high]`: an output at impact, or the
//! worst excursion over the swing of a combination of coordinates (the arm's
//! angle relative to the torso, for "the arm passing through the torso"), or
//! a combination of control times and the impact time (which generator
//! starts first, whether one is still on at impact). No impact before
//! `t_max` scores its weight and a clubhead speed of zero. A swing that fails
//! to integrate scores as the worst (`None`).

use sim_runtime::muscle::Window;
use crate::scenario::{Penalty, PenaltyKind, Scenario, ScenarioError};
use sim_runtime::controls::control_names;
use sim_runtime::drive::{Drive, DriveError, DriveOptions, DriveResult};

/// One evaluated swing.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// Horizontal clubhead speed at impact (0 without impact).
    pub speed: f64,
    /// Sum of the penalties.
    pub penalty: f64,
    /// `speed - penalty`.
    pub objective: f64,
    /// Each penalty's contribution, in scenario order.
    pub parts: Vec<f64>,
    /// The simulation.
    pub result: DriveResult,
}

enum Resolved {
    Impact(usize),
    Range(usize),
    Timing(Vec<(Time, f64)>),
    NoImpact,
}

/// A term of a timing penalty.
enum Time {
    /// A control, by index in the full vector.
    Control(usize),
    /// An actuator's stop (its window's end), by actuator index.
    Stop(usize),
    Impact,
}

/// A swing with its penalties resolved against the model.
pub struct Objective<'a> {
    drive: Drive<'a>,
    penalties: Vec<(Penalty, Resolved)>,
    speed: usize,
}

impl<'a> Objective<'a> {
    /// Resolves the scenario's penalties for a prepared swing.
    pub fn new(mut drive: Drive<'a>, scenario: &Scenario) -> Result<Objective<'a>, ScenarioError> {
        let info = drive.info().clone();
        let unknown = |what: &'static str, name: &str| ScenarioError::Unknown { model: info.name.clone(), what, name: name.to_string() };
        let mut penalties = Vec::new();
        for p in &scenario.penalties {
            let r = match &p.kind {
                PenaltyKind::Impact { output } => {
                    Resolved::Impact(info.kinematic_output(output).ok_or_else(|| unknown("kinematic output", output))?)
                }
                PenaltyKind::Range { combination } => {
                    let mut comb = Vec::new();
                    for (c, k) in combination {
                        let i = info.coordinates.iter().position(|q| q == c).ok_or_else(|| unknown("coordinate", c))?;
                        comb.push((i, *k));
                    }
                    drive.watch(comb);
                    Resolved::Range(drive.watched() - 1)
                }
                PenaltyKind::Timing { combination } => {
                    let controls = control_names(&info);
                    let mut terms = Vec::new();
                    for (term, k) in combination {
                        let t = if term == "impact" {
                            Time::Impact
                        } else if let Some(i) = controls.iter().position(|c| c == term) {
                            Time::Control(i)
                        } else if let Some(a) = term.strip_suffix(".stop").and_then(|a| info.actuators.iter().position(|x| x.name == a && x.has_duration)) {
                            Time::Stop(a)
                        } else {
                            return Err(unknown("control, actuator stop or `impact`", term));
                        };
                        terms.push((t, *k));
                    }
                    Resolved::Timing(terms)
                }
                PenaltyKind::NoImpact => Resolved::NoImpact,
            };
            penalties.push((p.clone(), r));
        }
        let speed = info.kinematic_output(&scenario.metrics.speed).ok_or_else(|| unknown("kinematic output", &scenario.metrics.speed))?;
        Ok(Objective { drive, penalties, speed })
    }

    /// The prepared run.
    pub fn drive(&self) -> &Drive<'a> {
        &self.drive
    }

    /// Activation windows of a control vector.
    pub fn windows(&self, controls: &[f64]) -> Result<Vec<Window>, DriveError> {
        self.drive.windows(controls)
    }

    /// Each timing penalty's name and the value of its combination `Σ cᵢ tᵢ`
    /// (s) for a control vector and the swing's impact time (`None`: no
    /// impact, and a combination with `impact` has no value).
    pub fn timing_values(&self, controls: &[f64], impact: Option<f64>) -> Result<Vec<(&Penalty, Option<f64>)>, DriveError> {
        let windows = self.drive.windows(controls)?;
        Ok(self
            .penalties
            .iter()
            .filter_map(|(p, r)| match r {
                Resolved::Timing(terms) => Some((p, timing_value(terms, controls, &windows, impact))),
                _ => None,
            })
            .collect())
    }

    /// Simulates and scores one control vector.
    pub fn evaluate(&self, controls: &[f64], options: &DriveOptions) -> Result<Evaluation, DriveError> {
        let result = self.drive.run(controls, options)?;
        let windows = self.drive.windows(controls)?;
        let speed = result.stop.as_ref().map_or(0.0, |i| i.kinematic[self.speed]);
        let band = |p: &Penalty, lo: f64, hi: f64| (p.low - lo).max(0.0) + (hi - p.high).max(0.0);
        let parts: Vec<f64> = self
            .penalties
            .iter()
            .map(|(p, r)| match r {
                Resolved::Impact(k) => result.stop.as_ref().map_or(0.0, |i| p.weight * band(p, i.kinematic[*k], i.kinematic[*k])),
                Resolved::Range(k) => p.weight * band(p, result.ranges[*k].0, result.ranges[*k].1),
                Resolved::Timing(terms) => match timing_value(terms, controls, &windows, result.stop.as_ref().map(|i| i.t)) {
                    Some(v) => p.weight * band(p, v, v),
                    None => 0.0,
                },
                Resolved::NoImpact => {
                    if result.stop.is_none() {
                        p.weight
                    } else {
                        0.0
                    }
                }
            })
            .collect();
        let penalty: f64 = parts.iter().sum();
        Ok(Evaluation { speed, penalty, objective: speed - penalty, parts, result })
    }
}

/// A timing combination's value; `None` when it names the impact and
/// there was none.
fn timing_value(terms: &[(Time, f64)], controls: &[f64], windows: &[Window], impact: Option<f64>) -> Option<f64> {
    let mut v = 0.0;
    for (t, k) in terms {
        v += k * match *t {
            Time::Control(i) => controls[i],
            Time::Stop(a) => windows[a].stop,
            Time::Impact => impact?,
        };
    }
    Some(v)
}
