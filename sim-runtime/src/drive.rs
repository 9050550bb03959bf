//! A model driven by its actuators, for any model: muscles drive their
//! inputs on their activation windows, locks are released when their muscles
//! can take over, the variant follows the locks still held, and a terminal
//! event (a golf swing's impact) ends the run.
//!
//! **The switching rule** (MUSCLE's `SW` logic, generalised). A run starts in
//! the model's initial variant (golfer6: EQNS5, shoulder and wrist locked).
//! While a lock is held, its input (a joint torque) is an unknown solved so
//! that the lock holds: the *holding torque* `τ`. Its actuator offers the
//! torque `T` it could apply at this time and joint velocity. The lock is
//! released when the actuator can supply the holding torque,
//! `direction · (T - τ) ≥ 0` (shoulder: `TAB3M ≥ TAB3`; wrist: `TBC3M > TBC3`;
//! arm rotation, pushing negative: `TAB1M < TAB1`), subject to its
//! [`ReleaseRule`]: not before a time (the wrist: `t > 0.1`), and either never
//! before its actuator's onset (the shoulder's `-1e9` sentinel) or comparing
//! with a zero torque (the wrist's `TBC3M = 0`). Actuators listed in
//! [`DriveRules::release_all_at_onset`] release, at their onset, every lock
//! held by an actuator's input (MUSCLE: the arm-rotation torque switches `SW`
//! to 1, freeing shoulder, arm rotation and wrist); locks held by other
//! inputs, such as a rigid club's shaft locks, are never released. Released
//! locks stay released; the variant is the one declared with exactly the
//! locks still held or, if there is none, the largest declared with only
//! some of them, whose other locks are released with it (MUSCLE: the wrist's
//! release from EQNS5 goes to EQNS1, freeing the shoulder). At a release
//! located as an event the muscle torque equals the holding torque, so the
//! motion is continuous; locks released with it, or all at once, may see
//! their torque jump, as in the thesis.
//!
//! **Events, located on dense output:** the stop event (a kinematic output
//! crossing zero going up; golfer6's impact: the clubhead reaching the ball's
//! plane across the target line), lock releases (located exactly, where
//! MUSCLE compared with the holding torque of the previous evaluation).
//! Actuator onsets and stops, release times and `t_max` are breakpoints where
//! the integration restarts, so no derivative is discontinuous inside a step.

use crate::integrate::{
    Direction, DormandPrince54, DormandPrinceOptions, Event, Integrator, IntegrationError, KuttaMerson, OdeSystem,
    RhsError, Ros34Pw2, Ros34Pw2Options, StopReason,
};
use crate::muscle::{Eccentric, Muscle, Window};
use crate::constraints::{CONSISTENCY_TOLERANCE, ConstraintError, ConstraintSet};
use crate::controls::control_names;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use gsim_system::{ModelInfo, Scratch, System};

/// Integration method and tolerances.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Method {
    /// Rosenbrock-W ROS34PW2: steps limited by accuracy, not by the stiff
    /// shaft dampers (default).
    Rosenbrock {
        /// Relative tolerance.
        rtol: f64,
        /// Absolute tolerance.
        atol: f64,
    },
    /// Dormand–Prince 5(4).
    DormandPrince {
        /// Relative tolerance.
        rtol: f64,
        /// Absolute tolerance.
        atol: f64,
    },
    /// The thesis's Kutta–Merson (Appendix E).
    KuttaMerson {
        /// Print interval and largest step `INTEGSTP` (s).
        integstp: f64,
        /// `ABSERR`.
        abserr: f64,
        /// `RELERR`.
        relerr: f64,
    },
}

impl Method {
    /// The default: ROS34PW2 at a tolerance that gives the clubhead speed to
    /// better than 1e-3 m/s (see the issue-5 note and `tests/swing.rs`).
    pub const DEFAULT: Method = Method::Rosenbrock { rtol: 1e-4, atol: 1e-6 };

    /// The thesis's INPUT line: `INTEGSTP = 0.001`, `ABSERR = 1e-5`, `RELERR = 1e-4`.
    pub const THESIS: Method = Method::KuttaMerson { integstp: 0.001, abserr: 1e-5, relerr: 1e-4 };

    /// A tight-tolerance reference.
    pub const REFERENCE: Method = Method::DormandPrince { rtol: 1e-12, atol: 1e-12 };
}

impl Default for Method {
    fn default() -> Self {
        Method::DEFAULT
    }
}

/// How a held lock may be released (see the module docs).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReleaseRule {
    /// Before the actuator's onset: `never` release (the shoulder: MUSCLE's
    /// `TAB3M = -1e9` sentinel), or compare with a zero torque (the wrist:
    /// `TBC3M = 0`).
    #[serde(default)]
    pub before_onset: BeforeOnset,
    /// No release before this time (s; the wrist: `T .GT. .1`).
    #[serde(default)]
    pub not_before: f64,
}

/// What a lock's actuator offers before its onset.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BeforeOnset {
    /// Nothing: the lock holds until the actuator is on.
    #[default]
    Never,
    /// A zero torque, compared with the holding torque like any other.
    Zero,
}

/// The rules of a driven run, by the model's names: when it stops, how its
/// locks let go, how its muscles read the force–velocity relation. A golf
/// scenario is one source of them; any driven model can state its own.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DriveRules {
    /// Latest time (s): the run ends here if the stop event has not fired.
    pub t_max: f64,
    /// A kinematic output whose upward zero crossing ends the run (golfer6:
    /// `BALLX`, impact); `None`: run to `t_max`.
    pub stop: Option<String>,
    /// Lock name → release rule; locks not listed are never released.
    pub release: BTreeMap<String, ReleaseRule>,
    /// Actuators whose onset releases every lock held by an actuator's input.
    pub release_all_at_onset: Vec<String>,
    /// Reading of the force–velocity relation when lengthening.
    pub eccentric: Eccentric,
}

/// Options of one run.
#[derive(Clone, Debug, Default)]
pub struct DriveOptions {
    /// Integrator.
    pub method: Method,
    /// Keep every accepted step (for reports and plots).
    pub record: bool,
}

/// One accepted step.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// Time.
    pub t: f64,
    /// `[q, u]`.
    pub y: Vec<f64>,
    /// Variant in force.
    pub variant: usize,
}

/// The state where the stop event fired (a swing's impact).
#[derive(Clone, Debug, PartialEq)]
pub struct StopState {
    /// Time.
    pub t: f64,
    /// `[q, u]`.
    pub y: Vec<f64>,
    /// Variant in force.
    pub variant: usize,
    /// Kinematic outputs there.
    pub kinematic: Vec<f64>,
}

/// What a run produced.
#[derive(Clone, Debug, PartialEq)]
pub struct DriveResult {
    /// Where the stop event fired, if it did before `t_max`.
    pub stop: Option<StopState>,
    /// Time the run ended.
    pub t_end: f64,
    /// `(time, variant)` of every variant entered, the first at t = 0.
    pub phases: Vec<(f64, usize)>,
    /// Every accepted step, when recorded.
    pub trajectory: Vec<Sample>,
    /// Accepted steps.
    pub steps: usize,
    /// Right-hand-side evaluations.
    pub rhs_evals: usize,
    /// Per watched range (see [`Drive::watch`]): smallest and largest value over the run.
    pub ranges: Vec<(f64, f64)>,
    /// Largest violation of a configuration constraint over the accepted
    /// steps, after projection, in the constraint's unit (0 without any).
    pub constraint_residual: f64,
}

/// Why a run could not be set up or simulated.
#[derive(Debug, thiserror::Error)]
pub enum DriveError {
    /// A name in the rules that the model does not have.
    #[error("model `{model}` has no {what} `{name}`")]
    Unknown {
        /// The model.
        model: String,
        /// What kind of name.
        what: &'static str,
        /// The name.
        name: String,
    },
    /// The integrator failed (step-size underflow, non-finite state...).
    #[error("integration failed at t = {t:.6} s: {message}")]
    Integration {
        /// When.
        t: f64,
        /// What happened, naming the variable.
        message: String,
    },
    /// No declared variant fits the locks still held.
    #[error("at t = {t:.6} s the locks held are {{{locks}}}: the model declares no variant with exactly those locks, nor a single largest variant with only some of them")]
    NoVariant {
        /// When.
        t: f64,
        /// The locks.
        locks: String,
    },
    /// Bad controls.
    #[error("{0}")]
    Controls(String),
    /// The start violates a constraint.
    #[error("the initial state violates {row} by {residual:.3e} {unit} at the {level} level (tolerance {tolerance:.0e}); start from a consistent state (`gsim assemble`)")]
    Inconsistent {
        /// The worst row, named.
        row: String,
        /// `position` or `velocity`.
        level: &'static str,
        /// Its residual.
        residual: f64,
        /// Its unit (per second at the velocity level of a configuration constraint).
        unit: String,
        /// The tolerance.
        tolerance: f64,
    },
    /// The constraints cannot be used at the start (singular, not finite).
    #[error(transparent)]
    Constraints(#[from] ConstraintError),
}

/// A model prepared for driven runs with fixed constants (one golfer and
/// club, say).
pub struct Drive<'a> {
    system: &'a dyn System,
    info: &'a ModelInfo,
    constants: Vec<f64>,
    muscles: Vec<Muscle>,
    lock_actuator: Vec<Option<usize>>,
    release: Vec<Option<ReleaseRule>>,
    release_all: Vec<usize>,
    eccentric: Eccentric,
    stop: Option<usize>,
    t_max: f64,
    ranges: Vec<Vec<(usize, f64)>>,
    /// `[q, u]` at t = 0 (dependent speeds are set from their locks).
    initial: Vec<f64>,
    /// `(coordinate, bound)` of every finite joint-limit bound.
    limits: Vec<(usize, f64)>,
}

impl<'a> Drive<'a> {
    /// Prepares `system` with the constant vector `constants` for `rules`;
    /// every name in the rules must be the model's.
    pub fn new(system: &'a dyn System, rules: &DriveRules, constants: Vec<f64>) -> Result<Drive<'a>, DriveError> {
        let info = system.info();
        let unknown = |what: &'static str, name: &str| DriveError::Unknown { model: info.name.clone(), what, name: name.to_string() };
        if constants.len() != info.constants.len() {
            return Err(DriveError::Controls(format!("{} constants given, the model has {}", constants.len(), info.constants.len())));
        }
        // Actuator parameters at these constants.
        let mut x = vec![0.0; info.n_inputs()];
        let c0 = info.constants_offset();
        x[c0..c0 + constants.len()].copy_from_slice(&constants);
        let layout = info.aux_layout();
        let mut aux = vec![0.0; layout.len];
        system.aux(&x, &mut Scratch::for_system(system), &mut aux);
        let muscles = info
            .actuators
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let p = &aux[layout.actuator_params + 4 * i..layout.actuator_params + 4 * i + 4];
                Muscle { peak: p[0], vmax: p[1], rise: p[2], shape: p[3], direction: a.direction, cutoff: a.cutoff }
            })
            .collect();
        let lock_actuator = info.locks.iter().map(|l| info.actuators.iter().position(|a| a.input == l.held_by)).collect();
        let mut release = vec![None; info.locks.len()];
        for (name, rule) in &rules.release {
            let i = info.locks.iter().position(|l| &l.name == name).ok_or_else(|| unknown("lock", name))?;
            release[i] = Some(rule.clone());
        }
        let release_all = rules
            .release_all_at_onset
            .iter()
            .map(|n| info.actuators.iter().position(|a| &a.name == n).ok_or_else(|| unknown("actuator", n)))
            .collect::<Result<_, _>>()?;
        let stop = match &rules.stop {
            Some(name) => Some(info.kinematic_output(name).ok_or_else(|| unknown("kinematic output", name))?),
            None => None,
        };
        let limits = info
            .limits
            .iter()
            .enumerate()
            .flat_map(|(i, l)| {
                let b = &aux[layout.limit_bounds + 2 * i..layout.limit_bounds + 2 * i + 2];
                [(l.coordinate, b[0]), (l.coordinate, b[1])]
            })
            .filter(|(_, b)| b.is_finite())
            .collect();
        if !(rules.t_max.is_finite() && rules.t_max > 0.0) {
            return Err(DriveError::Controls(format!("t_max must be a time > 0 s, not {}", rules.t_max)));
        }
        Ok(Drive {
            system,
            info,
            constants,
            muscles,
            lock_actuator,
            release,
            release_all,
            eccentric: rules.eccentric,
            stop,
            t_max: rules.t_max,
            ranges: Vec::new(),
            initial: info.initial_q.iter().chain(&info.initial_u).copied().collect(),
            limits,
        })
    }

    /// Starts every run at `y = [q, u]` instead of the model's initial
    /// values (an assembled state, say).
    pub fn with_initial_state(mut self, y: Vec<f64>) -> Result<Drive<'a>, DriveError> {
        if y.len() != self.initial.len() {
            return Err(DriveError::Controls(format!("an initial state of {} values, the model has {}", y.len(), self.initial.len())));
        }
        if let Some(i) = y.iter().position(|v| !v.is_finite()) {
            let name = self.info.coordinates.iter().chain(&self.info.speeds).nth(i).cloned().unwrap_or_default();
            return Err(DriveError::Controls(format!("the initial value of `{name}` is not finite")));
        }
        self.initial = y;
        Ok(self)
    }

    /// The state every run starts from, before the locks set the dependent speeds.
    pub fn initial_state(&self) -> &[f64] {
        &self.initial
    }

    /// The model.
    pub fn info(&self) -> &ModelInfo {
        self.info
    }

    /// The equations.
    pub fn system(&self) -> &dyn System {
        self.system
    }

    /// The constants in use.
    pub fn constants(&self) -> &[f64] {
        &self.constants
    }

    /// The resolved muscles, per actuator.
    pub fn muscles(&self) -> &[Muscle] {
        &self.muscles
    }

    /// Also track the extremes of `Σ cᵢ yᵢ` over the run (`(state index, c)`).
    pub fn watch(&mut self, combination: Vec<(usize, f64)>) {
        self.ranges.push(combination);
    }

    /// Number of watched combinations.
    pub fn watched(&self) -> usize {
        self.ranges.len()
    }

    /// Activation windows per actuator from a control vector (see
    /// [`control_names`]).
    pub fn windows(&self, controls: &[f64]) -> Result<Vec<Window>, DriveError> {
        let n = control_names(self.info).len();
        if controls.len() != n {
            return Err(DriveError::Controls(format!("{} controls given, the model has {n}", controls.len())));
        }
        if let Some(c) = controls.iter().find(|c| !c.is_finite()) {
            return Err(DriveError::Controls(format!("control {c} is not a finite time")));
        }
        let mut k = 0;
        Ok(self
            .info
            .actuators
            .iter()
            .map(|a| {
                let onset = controls[k];
                k += 1;
                let stop = if a.has_duration {
                    k += 1;
                    onset + controls[k - 1].max(0.0)
                } else {
                    f64::INFINITY
                };
                Window { onset, stop }
            })
            .collect())
    }

    /// The input vector `[t, q, u, constants, inputs]` with the muscle torques
    /// of `windows` applied at `(t, y)`.
    pub fn inputs_at(&self, windows: &[Window], t: f64, y: &[f64]) -> Vec<f64> {
        self.inputs(windows).at(t, y)
    }

    /// [`Drive::inputs_at`] for many states, with one workspace.
    pub fn inputs<'s>(&'s self, windows: &'s [Window]) -> Inputs<'s, 'a> {
        Inputs(Dynamics::new(self, windows, 0))
    }

    /// Simulates one run with the given controls.
    pub fn run(&self, controls: &[f64], options: &DriveOptions) -> Result<DriveResult, DriveError> {
        let windows = self.windows(controls)?;
        let info = self.info;
        let n = info.coordinates.len() + info.speeds.len();
        let mut y = self.initial.clone();
        let mut held: Vec<bool> = (0..info.locks.len()).map(|l| info.variants[info.initial_variant].locks.contains(&l)).collect();
        let mut dyns = Dynamics::new(self, &windows, info.initial_variant).projecting();
        // Dependent speeds take their lock values.
        dyns.set_dependent_speeds(0.0, &mut y, &held);
        dyns.check_start(&y, &held)?;
        let mut result = DriveResult {
            stop: None,
            t_end: 0.0,
            phases: Vec::new(),
            trajectory: Vec::new(),
            steps: 0,
            rhs_evals: 0,
            ranges: vec![(f64::INFINITY, f64::NEG_INFINITY); self.ranges.len()],
            constraint_residual: 0.0,
        };
        let mut breakpoints: Vec<f64> = windows.iter().flat_map(|w| [w.onset, w.stop]).collect();
        breakpoints.extend(self.release.iter().flatten().map(|r| r.not_before));
        breakpoints.push(self.t_max);
        breakpoints.retain(|b| b.is_finite() && *b > 0.0 && *b <= self.t_max);
        breakpoints.sort_by(f64::total_cmp);
        // Breakpoints a rounding error apart (an onset at 0.15 and a stop at
        // 0.1 + 0.05) would make a segment too short to integrate: keep the
        // later one, which is exact for stops (the torque drops there) and
        // harmless for onsets (activation starts from zero).
        breakpoints.dedup_by(|later, earlier| {
            let close = *later - *earlier <= EVENT_TOLERANCE;
            if close {
                *earlier = *later;
            }
            close
        });
        let mut integ = Integ::new(options.method, n);
        let mut t = 0.0;
        self.breakpoint(&mut dyns, &windows, t, &y, &mut held);
        loop {
            dyns.begin_segment(t);
            let variant = self.variant_for(&mut held, t)?;
            if result.phases.last().is_none_or(|p| p.1 != variant) {
                result.phases.push((t, variant));
            }
            dyns.variant = variant;
            let t_next = breakpoints.iter().copied().find(|&b| b > t).unwrap_or(self.t_max);
            let (mut events, kinds) = self.events(&windows, variant, t);
            let record = options.record;
            let ranges = &self.ranges;
            let trajectory = &mut result.trajectory;
            let extremes = &mut result.ranges;
            let mut steps = 0usize;
            let start_sample = record && t == 0.0;
            let mut observer = |t: f64, y: &[f64]| {
                steps += 1;
                if record {
                    trajectory.push(Sample { t, y: y.to_vec(), variant });
                }
                for (r, comb) in extremes.iter_mut().zip(ranges) {
                    let v: f64 = comb.iter().map(|(i, c)| c * y[*i]).sum();
                    r.0 = r.0.min(v);
                    r.1 = r.1.max(v);
                }
            };
            if start_sample {
                observer(0.0, &y);
            }
            // An event located within the tolerance of the next breakpoint
            // leaves nothing to integrate before it.
            let stop = if t_next - t <= EVENT_TOLERANCE {
                StopReason::Reached
            } else {
                integ.solve(&mut dyns, t, &mut y, t_next, &mut events, &mut observer).map_err(|e| self.integration_error(e))?
            };
            result.steps += steps - usize::from(start_sample);
            match stop {
                StopReason::Event { index, t: te } => match kinds[index] {
                    SegmentEvent::Stop => {
                        let mut kin = vec![0.0; info.kinematic_outputs.len()];
                        dyns.kinematic(te, &y, &mut kin);
                        result.stop = Some(StopState { t: te, y: y.clone(), variant, kinematic: kin });
                        result.t_end = te;
                        break;
                    }
                    SegmentEvent::Release(l) => {
                        held[l] = false;
                        t = te;
                        self.breakpoint(&mut dyns, &windows, t, &y, &mut held);
                    }
                    SegmentEvent::Kink | SegmentEvent::Limit => t = te,
                },
                StopReason::Reached => {
                    t = t_next;
                    if t >= self.t_max {
                        result.t_end = t;
                        break;
                    }
                    self.breakpoint(&mut dyns, &windows, t, &y, &mut held);
                }
            }
        }
        result.rhs_evals = dyns.evals;
        result.constraint_residual = dyns.residual_max;
        Ok(result)
    }

    /// At a breakpoint or after a release: MUSCLE's release-all actuators, and
    /// every held lock whose actuator can already take over.
    fn breakpoint(&self, dyns: &mut Dynamics<'_, '_>, windows: &[Window], t: f64, y: &[f64], held: &mut [bool]) {
        dyns.begin_segment(t);
        // Only the locks a muscle can hold are the golfer's joints: a lock
        // held by any other input (golfer6-rigid's shaft locks) is part of
        // the model, not of the swing's timing, and stays.
        for &a in &self.release_all {
            if t >= windows[a].onset {
                for (h, actuator) in held.iter_mut().zip(&self.lock_actuator) {
                    if actuator.is_some() {
                        *h = false;
                    }
                }
            }
        }
        loop {
            let Ok(variant) = self.variant_for(held, t) else { return };
            dyns.variant = variant;
            let mut released = false;
            for (k, &l) in self.info.variants[variant].locks.iter().enumerate() {
                if self.release_margin(dyns, windows, l, k, t, y) >= 0.0 {
                    held[l] = false;
                    released = true;
                    break;
                }
            }
            if !released {
                return;
            }
        }
    }

    /// `direction · (T - τ)` for lock `l` (position `k` in the variant), or -1
    /// when its rule forbids a release now.
    fn release_margin(&self, dyns: &mut Dynamics<'_, '_>, windows: &[Window], l: usize, k: usize, t: f64, y: &[f64]) -> f64 {
        let (Some(rule), Some(a)) = (&self.release[l], self.lock_actuator[l]) else { return -1.0 };
        if t < rule.not_before {
            return -1.0;
        }
        let w = &windows[a];
        let m = &self.muscles[a];
        let tau = dyns.holding(t, y, k);
        let torque = if t < w.onset {
            match rule.before_onset {
                BeforeOnset::Never => return -1.0,
                BeforeOnset::Zero => 0.0,
            }
        } else {
            dyns.muscle_torque(a, t)
        };
        m.direction * (torque - tau)
    }

    /// The segment's events: the stop event first, then one release per held lock
    /// with a rule, then the kinks of the active muscles' force–velocity
    /// factor (the velocity crossing zero when lengthening is isometric, and
    /// crossing `vmax` where the torque is cut off), where the integration
    /// restarts so that no step straddles a jump in the torque's derivative.
    fn events<'s>(&'s self, windows: &'s [Window], variant: usize, t: f64) -> (Vec<Event<'s, Dynamics<'s, 'a>>>, Vec<SegmentEvent>) {
        let mut events = Vec::new();
        let mut kinds = Vec::new();
        if let Some(stop) = self.stop {
            events.push(
                Event::new(move |d: &mut Dynamics<'s, 'a>, t: f64, y: &[f64]| {
                    let mut v = d.kin_buf();
                    d.kinematic(t, y, &mut v);
                    let g = v[stop];
                    d.kin = v;
                    g
                })
                .with_direction(Direction::Rising)
                .with_terminal(true)
                .with_tolerance(EVENT_TOLERANCE),
            );
            kinds.push(SegmentEvent::Stop);
        }
        for (k, &l) in self.info.variants[variant].locks.iter().enumerate() {
            if self.release[l].is_none() || self.lock_actuator[l].is_none() {
                continue;
            }
            kinds.push(SegmentEvent::Release(l));
            events.push(
                Event::new(move |d: &mut Dynamics<'s, 'a>, t: f64, y: &[f64]| d.drive.release_margin_event(d, windows, l, k, t, y))
                    .with_direction(Direction::Rising)
                    .with_terminal(true)
                    .with_tolerance(EVENT_TOLERANCE),
            );
        }
        // A coordinate reaching a joint limit's bound: the stop's force has a
        // kink there.
        for &(q, bound) in &self.limits {
            kinds.push(SegmentEvent::Limit);
            events.push(
                Event::new(move |_: &mut Dynamics<'s, 'a>, _t: f64, y: &[f64]| y[q] - bound)
                    .with_direction(Direction::Either)
                    .with_terminal(true)
                    .with_tolerance(EVENT_TOLERANCE),
            );
        }
        for (a, m) in self.muscles.iter().enumerate() {
            if !windows[a].on_after(t) {
                continue;
            }
            let mut kinks = Vec::new();
            if self.eccentric == Eccentric::Isometric {
                kinks.push(0.0);
            }
            if m.cutoff {
                kinks.push(m.vmax);
            }
            for at in kinks {
                let dir = m.direction;
                kinds.push(SegmentEvent::Kink);
                events.push(
                    Event::new(move |d: &mut Dynamics<'s, 'a>, t: f64, y: &[f64]| {
                        d.load(t, y);
                        dir * d.velocity(a) - at
                    })
                    .with_direction(Direction::Either)
                    .with_terminal(true)
                    .with_tolerance(EVENT_TOLERANCE),
                );
            }
        }
        (events, kinds)
    }

    fn release_margin_event(&self, d: &mut Dynamics<'_, '_>, windows: &[Window], l: usize, k: usize, t: f64, y: &[f64]) -> f64 {
        self.release_margin(d, windows, l, k, t, y)
    }

    /// The variant for the locks still held: the one declared with exactly
    /// those locks or, when none is, the one with the most of them and no
    /// other (golfer6 declares no "shoulder only" variant: releasing the
    /// wrist from EQNS5 frees the shoulder too, as MUSCLE's `SW = 1` does).
    /// Locks the chosen variant does not hold are released.
    fn variant_for(&self, held: &mut [bool], t: f64) -> Result<usize, DriveError> {
        let info = self.info;
        let mut best: Option<(usize, usize)> = None;
        let mut tie = false;
        for (v, variant) in info.variants.iter().enumerate() {
            if !variant.locks.iter().all(|&l| held[l]) {
                continue;
            }
            let n = variant.locks.len();
            match best {
                Some((_, m)) if m > n => {}
                Some((_, m)) if m == n => tie = true,
                _ => {
                    best = Some((v, n));
                    tie = false;
                }
            }
        }
        let locks = || (0..held.len()).filter(|&l| held[l]).map(|l| info.locks[l].name.clone()).collect::<Vec<_>>().join(", ");
        match best {
            Some((v, _)) if !tie => {
                for (l, h) in held.iter_mut().enumerate() {
                    *h = info.variants[v].locks.contains(&l);
                }
                Ok(v)
            }
            _ => Err(DriveError::NoVariant { t, locks: locks() }),
        }
    }

    fn integration_error(&self, e: IntegrationError) -> DriveError {
        integration_error(self.info, e)
    }
}

/// A driver's error for an integrator's, naming the state variable.
pub(crate) fn integration_error(info: &ModelInfo, e: IntegrationError) -> DriveError {
    let name = |i: usize| {
        info.coordinates.iter().chain(&info.speeds).nth(i).cloned().unwrap_or_else(|| format!("state {i}"))
    };
    let t = match &e {
        IntegrationError::StepSizeUnderflow { t, .. }
        | IntegrationError::TooManyHalvings { t, .. }
        | IntegrationError::NonFinite { t, .. }
        | IntegrationError::TooManySteps { t, .. }
        | IntegrationError::Rhs { t, .. }
        | IntegrationError::NonFiniteEvent { t, .. } => *t,
        _ => f64::NAN,
    };
    let message = match &e {
        IntegrationError::NonFinite { index, quantity, .. } => {
            format!("{quantity:?} of `{}` is not finite (singular equations, or a motion gone wild)", name(*index)).to_lowercase()
        }
        other => other.to_string(),
    };
    DriveError::Integration { t, message }
}

/// The input vectors of a driven model at many states ([`Drive::inputs`]).
pub struct Inputs<'s, 'a>(Dynamics<'s, 'a>);

impl Inputs<'_, '_> {
    /// `[t, q, u, constants, inputs]` with the muscle torques applied at `(t, y)`.
    pub fn at(&mut self, t: f64, y: &[f64]) -> Vec<f64> {
        self.0.load(t, y);
        self.0.x.clone()
    }
}

/// Time tolerance of every event location (s).
pub const EVENT_TOLERANCE: f64 = 1e-10;

/// What an event of a segment means.
#[derive(Clone, Copy, Debug)]
enum SegmentEvent {
    /// The stop event (impact).
    Stop,
    /// Lock `l` can be released.
    Release(usize),
    /// A muscle's force–velocity factor has a kink.
    Kink,
    /// A coordinate reaches a joint limit's bound (the stop's force has a kink).
    Limit,
}

/// The model's equations in one variant with the muscles applied: the ODE.
struct Dynamics<'s, 'a> {
    drive: &'s Drive<'a>,
    windows: &'s [Window],
    variant: usize,
    x: Vec<f64>,
    scratch: Scratch,
    out: Vec<f64>,
    aux: Vec<f64>,
    kin: Vec<f64>,
    evals: usize,
    /// `(variant, t, y)` of the last right-hand side in `out`: an event at
    /// the end of a step reads the holding torques the step's last
    /// evaluation already computed.
    last_rhs: Option<(usize, f64)>,
    last_y: Vec<f64>,
    /// Start of the integration segment under way: muscles are on or off as
    /// just after it ([`Window::on_after`]), so the rhs at a breakpoint is
    /// the segment's own one-sided limit. `None` outside an integration
    /// (recorded rows): on or off as at `t` itself.
    segment_start: Option<f64>,
    /// The model's closed loops, projected after every accepted step of a
    /// run; `None` for a model without constraints, or outside a run.
    constraints: Option<ConstraintSet<'a>>,
    /// Largest position residual after projection so far.
    residual_max: f64,
}

impl<'s, 'a> Dynamics<'s, 'a> {
    /// The equations of `variant` without the constraint projection (see
    /// [`Dynamics::projecting`]).
    fn new(drive: &'s Drive<'a>, windows: &'s [Window], variant: usize) -> Self {
        let info = drive.info;
        let mut x = vec![0.0; info.n_inputs()];
        let c0 = info.constants_offset();
        x[c0..c0 + drive.constants.len()].copy_from_slice(&drive.constants);
        let longest = (0..info.variants.len()).map(|v| info.full_len(v)).max().unwrap_or(0);
        Dynamics {
            drive,
            windows,
            variant,
            x,
            scratch: Scratch::for_system(drive.system),
            out: vec![0.0; longest],
            aux: vec![0.0; info.aux_layout().len],
            kin: vec![0.0; info.kinematic_outputs.len()],
            evals: 0,
            last_rhs: None,
            last_y: vec![0.0; info.coordinates.len() + info.speeds.len()],
            segment_start: None,
            constraints: None,
            residual_max: 0.0,
        }
    }

    /// With the model's constraints projected after every step (a run).
    fn projecting(mut self) -> Self {
        if !self.drive.info.constraints.is_empty() {
            self.constraints = Some(ConstraintSet::new(self.drive.system, &self.drive.constants));
        }
        self
    }

    /// Integration resumes at `t`: muscles take their state just after it.
    fn begin_segment(&mut self, t: f64) {
        if self.segment_start != Some(t) {
            self.segment_start = Some(t);
            self.last_rhs = None;
        }
    }

    /// Actuator `a`'s torque at `t` and the velocity of the last `load`.
    fn muscle_torque(&self, a: usize, t: f64) -> f64 {
        let w = &self.windows[a];
        let on = self.segment_start.map_or_else(|| w.contains(t), |start| w.on_after(start));
        self.drive.muscles[a].torque_if(on, w, t, self.aux[a], self.drive.eccentric)
    }

    fn kin_buf(&mut self) -> Vec<f64> {
        std::mem::take(&mut self.kin)
    }

    /// Fills the input vector for `(t, y)`: state, and the muscle torques.
    fn load(&mut self, t: f64, y: &[f64]) {
        let info = self.drive.info;
        self.x[0] = t;
        self.x[1..1 + y.len()].copy_from_slice(y);
        self.drive.system.aux(&self.x, &mut self.scratch, &mut self.aux);
        let i0 = info.inputs_offset();
        for a in 0..self.drive.muscles.len() {
            let input = info.actuators[a].input;
            self.x[i0 + input] = self.muscle_torque(a, t);
        }
    }

    /// Velocity actuator `a` works against, at the last `load`.
    fn velocity(&self, a: usize) -> f64 {
        self.aux[a]
    }

    /// Holding torque `k` of the variant at `(t, y)`.
    fn holding(&mut self, t: f64, y: &[f64], k: usize) -> f64 {
        if self.last_rhs != Some((self.variant, t)) || self.last_y != y {
            self.evaluate(t, y);
        }
        self.out[y.len() + k]
    }

    /// The right-hand side (and holding torques) at `(t, y)` into `out`.
    fn evaluate(&mut self, t: f64, y: &[f64]) {
        self.load(t, y);
        self.drive.system.rhs(self.variant, &self.x, &mut self.scratch, &mut self.out);
        self.last_rhs = Some((self.variant, t));
        self.last_y.copy_from_slice(y);
    }

    fn kinematic(&mut self, t: f64, y: &[f64], out: &mut [f64]) {
        self.load(t, y);
        self.drive.system.kinematic(&self.x, &mut self.scratch, out);
    }

    fn set_dependent_speeds(&mut self, t: f64, y: &mut [f64], held: &[bool]) {
        let info = self.drive.info;
        let layout = info.aux_layout();
        self.load(t, y);
        let nq = info.coordinates.len();
        for (l, lock) in info.locks.iter().enumerate() {
            if held[l] {
                y[nq + lock.speed] = self.aux[layout.lock_values + l];
            }
        }
    }
}

impl Dynamics<'_, '_> {
    /// Refuses a start off the constraints (or where they are singular).
    fn check_start(&mut self, y: &[f64], held: &[bool]) -> Result<(), DriveError> {
        let Some(constraints) = self.constraints.as_mut() else { return Ok(()) };
        if let Some(v) = constraints.violation(0.0, y) {
            return Err(DriveError::Inconsistent { row: v.row, level: v.level, residual: v.residual, unit: v.unit, tolerance: CONSISTENCY_TOLERANCE });
        }
        let r = constraints.residuals(0.0, y);
        let locks: Vec<usize> = (0..held.len()).filter(|&l| held[l]).collect();
        constraints.check_rank(0.0, y, &locks)?;
        self.residual_max = r.position;
        Ok(())
    }
}

impl OdeSystem for Dynamics<'_, '_> {
    fn dim(&self) -> usize {
        self.drive.info.coordinates.len() + self.drive.info.speeds.len()
    }

    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        self.evaluate(t, y);
        self.evals += 1;
        dydt.copy_from_slice(&self.out[..y.len()]);
        Ok(())
    }

    fn projects(&self) -> bool {
        self.constraints.is_some()
    }

    fn project(&mut self, t: f64, y: &mut [f64]) -> Result<bool, RhsError> {
        let Some(constraints) = self.constraints.as_mut() else { return Ok(false) };
        let locks = &self.drive.info.variants[self.variant].locks;
        let p = constraints.project(t, y, locks).map_err(|e| RhsError::new(e.to_string()))?;
        self.residual_max = self.residual_max.max(p.position_residual);
        Ok(p.moved)
    }
}

/// One integrator of the chosen method, reused across segments.
pub(crate) enum Integ {
    Rosenbrock(Ros34Pw2),
    DormandPrince(DormandPrince54),
    KuttaMerson(KuttaMerson),
}

impl Integ {
    pub(crate) fn new(m: Method, n: usize) -> Integ {
        match m {
            Method::Rosenbrock { rtol, atol } => {
                Integ::Rosenbrock(Ros34Pw2::new(n, Ros34Pw2Options { rtol, atol, warm_restart: true, ..Default::default() }))
            }
            Method::DormandPrince { rtol, atol } => {
                Integ::DormandPrince(DormandPrince54::new(n, DormandPrinceOptions { rtol, atol, ..Default::default() }))
            }
            Method::KuttaMerson { integstp, abserr, relerr } => Integ::KuttaMerson(KuttaMerson::new(n, integstp, abserr, relerr)),
        }
    }

    pub(crate) fn solve<'e, S: OdeSystem>(
        &mut self,
        sys: &mut S,
        t0: f64,
        y: &mut [f64],
        t_end: f64,
        events: &mut [Event<'e, S>],
        observer: &mut dyn FnMut(f64, &[f64]),
    ) -> Result<StopReason, IntegrationError> {
        let mut obs = observer;
        match self {
            Integ::Rosenbrock(i) => i.solve(sys, t0, y, t_end, events, &mut obs),
            Integ::DormandPrince(i) => i.solve(sys, t0, y, t_end, events, &mut obs),
            Integ::KuttaMerson(i) => i.solve(sys, t0, y, t_end, events, &mut obs),
        }
    }
}
