//! The club alone, driven by the loads a swing applied at the grip: the
//! thesis's §2.3.3 ("removal and isolation of radial force").
//!
//! The thesis recorded the force and torque the golfer applied to the club
//! at every step, in a frame fixed in the grip, and drove the four-segment
//! club model with them: unchanged (the swing again), with the radial
//! component — the force along the shaft — set to zero, and with only the
//! radial component. [`ClubReplay`] does the same for any scenario that
//! names a club model and how the swing's values map onto it
//! ([`ClubReplaySpec`]).
//!
//! The recorded loads are interpolated linearly between the swing's
//! recorded steps, so the replay is as faithful as that recording is dense:
//! record the swing with an explicit method (its steps are limited by the
//! shaft dampers to a few tens of microseconds) rather than with the
//! default Rosenbrock method's millisecond steps.

use sim_runtime::integrate::{Event, Integrator, IntegrationError, OdeSystem, RhsError, Ros34Pw2, Ros34Pw2Options};
use sim_runtime::record::Row;
use crate::scenario::ClubReplaySpec;
use gsim_system::{ModelInfo, Scratch, System};

/// Which recorded grip loads drive the club, by the club-model input they
/// drive ([`ClubReplay::loads`]; [`ClubReplay::radial`] names the radial one).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GripLoads<'n> {
    /// All of them: the club moves as in the swing.
    Recorded,
    /// All but this one (§3.2.3, Fig. 3.2.3.1: the radial force removed).
    Without(&'n str),
    /// This one alone (Fig. 3.2.3.2: the radial force isolated).
    Only(&'n str),
}

/// A replay that cannot be set up.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A name of the spec the club model lacks.
    #[error("club replay: the club model `{model}` has no {what} `{name}`")]
    UnknownClubName {
        /// The club model.
        model: String,
        /// Input, coordinate or speed.
        what: &'static str,
        /// The name.
        name: String,
    },
    /// A name of the spec the swing model lacks.
    #[error("club replay: the swing model `{model}` has no output, input, coordinate or speed `{name}`")]
    UnknownSwingName {
        /// The swing model.
        model: String,
        /// The name.
        name: String,
    },
    /// A club-model state the spec does not start.
    #[error("club replay: the spec does not say where the club model's `{name}` starts")]
    UnstartedState {
        /// Coordinate or speed.
        name: String,
    },
    /// The radial load is not one of the loads.
    #[error("club replay: the radial load `{name}` is not one of the spec's loads")]
    RadialNotALoad {
        /// The name.
        name: String,
    },
    /// Fewer than two recorded steps.
    #[error("club replay: the swing recorded {0} steps; at least two are needed")]
    TooShort(usize),
    /// A load asked to be removed or isolated that drives nothing.
    #[error("club replay: `{name}` is not one of the loads ({loads})")]
    UnknownLoad {
        /// The name.
        name: String,
        /// The loads there are.
        loads: String,
    },
    /// The club's equations could not be integrated.
    #[error("club replay: {0}")]
    Integration(#[from] IntegrationError),
}

/// One accepted step of a replay.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayRow {
    /// Time.
    pub t: f64,
    /// Every output of the club model.
    pub outputs: Vec<f64>,
}

/// Where a swing value lives in a [`Row`].
#[derive(Clone, Copy, Debug)]
enum Source {
    Output(usize),
    Input(usize),
    State(usize),
}

impl Source {
    fn find(info: &ModelInfo, name: &str) -> Option<Source> {
        let position = |names: &[String]| names.iter().position(|n| n == name);
        if let Some(k) = info.output(name) {
            Some(Source::Output(k))
        } else if let Some(k) = position(&info.inputs) {
            Some(Source::Input(k))
        } else if let Some(k) = position(&info.coordinates) {
            Some(Source::State(k))
        } else {
            position(&info.speeds).map(|k| Source::State(info.coordinates.len() + k))
        }
    }

    fn read(self, row: &Row) -> f64 {
        match self {
            Source::Output(k) => row.outputs[k],
            Source::Input(k) => row.inputs[k],
            Source::State(k) => row.y[k],
        }
    }
}

/// The club model set up to replay one recorded swing.
pub struct ClubReplay<'a> {
    system: &'a dyn System,
    constants: Vec<f64>,
    y0: Vec<f64>,
    times: Vec<f64>,
    /// `loads[step * load_inputs.len() + j]`.
    loads: Vec<f64>,
    /// Club-model input index of each load.
    load_inputs: Vec<usize>,
    /// The club-model inputs the loads drive, in `loads` order.
    load_names: Vec<String>,
    radial: String,
}

impl<'a> ClubReplay<'a> {
    /// Reads the loads and the starting state from `rows` (a recorded swing
    /// of the model `swing`), for `club` with `constants`.
    pub fn new(
        club: &'a dyn System,
        constants: Vec<f64>,
        spec: &ClubReplaySpec,
        swing: &ModelInfo,
        rows: &[Row],
    ) -> Result<ClubReplay<'a>, ReplayError> {
        let info = club.info();
        if rows.len() < 2 {
            return Err(ReplayError::TooShort(rows.len()));
        }
        let source = |name: &str| {
            Source::find(swing, name).ok_or_else(|| ReplayError::UnknownSwingName { model: swing.name.clone(), name: name.to_string() })
        };
        let club_name = |what: &'static str, name: &str| ReplayError::UnknownClubName { model: info.name.clone(), what, name: name.to_string() };
        let mut load_inputs = Vec::with_capacity(spec.loads.len());
        let mut sources = Vec::with_capacity(spec.loads.len());
        for (input, from) in &spec.loads {
            load_inputs.push(info.inputs.iter().position(|n| n == input).ok_or_else(|| club_name("input", input))?);
            sources.push(source(from)?);
        }
        if !spec.loads.contains_key(&spec.radial) {
            return Err(ReplayError::RadialNotALoad { name: spec.radial.clone() });
        }
        let states: Vec<&String> = info.coordinates.iter().chain(&info.speeds).collect();
        let mut start = vec![None; states.len()];
        for (state, from) in &spec.initial {
            let k = states.iter().position(|n| *n == state).ok_or_else(|| club_name("coordinate or speed", state))?;
            start[k] = Some(source(from)?.read(&rows[0]));
        }
        let y0 = start
            .iter()
            .zip(&states)
            .map(|(v, name)| v.ok_or_else(|| ReplayError::UnstartedState { name: name.to_string() }))
            .collect::<Result<Vec<f64>, _>>()?;
        let times = rows.iter().map(|r| r.t).collect();
        let loads = rows.iter().flat_map(|r| sources.iter().map(|s| s.read(r))).collect();
        let load_names = spec.loads.keys().cloned().collect();
        Ok(ClubReplay { system: club, constants, y0, times, loads, load_inputs, load_names, radial: spec.radial.clone() })
    }

    /// The club model.
    pub fn info(&self) -> &ModelInfo {
        self.system.info()
    }

    /// The club-model inputs the recorded loads drive.
    pub fn loads(&self) -> &[String] {
        &self.load_names
    }

    /// The load that is the radial grip force.
    pub fn radial(&self) -> &str {
        &self.radial
    }

    /// Integrates the club from the swing's first recorded step to its last
    /// under `loads` (ROS34PW2 at `rtol`, `atol`), with every club output at
    /// each accepted step.
    pub fn run(&self, loads: GripLoads<'_>, rtol: f64, atol: f64) -> Result<Vec<ReplayRow>, ReplayError> {
        let info = self.system.info();
        let (t0, t_end) = (self.times[0], *self.times.last().expect("at least two steps"));
        let index = |name: &str| {
            self.load_names.iter().position(|n| n == name).ok_or_else(|| ReplayError::UnknownLoad { name: name.to_string(), loads: self.load_names.join(", ") })
        };
        let n = self.load_names.len();
        let keep: Vec<bool> = match loads {
            GripLoads::Recorded => vec![true; n],
            GripLoads::Without(name) | GripLoads::Only(name) => {
                let (j, only) = (index(name)?, matches!(loads, GripLoads::Only(_)));
                (0..n).map(|k| (k == j) == only).collect()
            }
        };
        let mut driven = Driven::new(self, keep);
        let n = self.y0.len();
        let mut integ = Ros34Pw2::new(n, Ros34Pw2Options { rtol, atol, ..Ros34Pw2Options::default() });
        let mut y = self.y0.clone();
        let mut states: Vec<(f64, Vec<f64>)> = Vec::new();
        let mut events: [Event<'_, Driven<'_, '_>>; 0] = [];
        integ.solve(&mut driven, t0, &mut y, t_end, &mut events, &mut |t: f64, y: &[f64]| {
            if states.last().is_none_or(|s| s.0 < t) {
                states.push((t, y.to_vec()));
            }
        })?;
        let mut out = vec![0.0; info.full_len(0)];
        let o0 = n + info.reactions.len();
        Ok(states
            .into_iter()
            .map(|(t, y)| {
                driven.load(t, &y);
                self.system.full(0, &driven.x, &mut driven.scratch, &mut out);
                ReplayRow { t, outputs: out[o0..].to_vec() }
            })
            .collect())
    }
}

/// The club model's right-hand side with the interpolated loads applied.
struct Driven<'r, 'a> {
    replay: &'r ClubReplay<'a>,
    keep: Vec<bool>,
    x: Vec<f64>,
    scratch: Scratch,
    out: Vec<f64>,
    /// Index of the recorded step at or before the last time asked for.
    hint: usize,
}

impl<'r, 'a> Driven<'r, 'a> {
    fn new(replay: &'r ClubReplay<'a>, keep: Vec<bool>) -> Self {
        let info = replay.system.info();
        let mut x = vec![0.0; info.n_inputs()];
        let c0 = info.constants_offset();
        x[c0..c0 + replay.constants.len()].copy_from_slice(&replay.constants);
        let i0 = info.inputs_offset();
        x[i0..i0 + info.input_defaults.len()].copy_from_slice(&info.input_defaults);
        Driven { replay, keep, x, scratch: Scratch::for_system(replay.system), out: vec![0.0; info.rhs_len(0)], hint: 0 }
    }

    /// Fills the input vector at `(t, y)`: state and interpolated loads.
    fn load(&mut self, t: f64, y: &[f64]) {
        let r = self.replay;
        self.x[0] = t;
        self.x[1..1 + y.len()].copy_from_slice(y);
        let times = &r.times;
        // Integrators move forward with small excursions back (rejected
        // steps, dense output): search from the last step found.
        let mut k = self.hint.min(times.len() - 2);
        while k > 0 && times[k] > t {
            k -= 1;
        }
        while k + 2 < times.len() && times[k + 1] <= t {
            k += 1;
        }
        self.hint = k;
        // A step recorded twice (a lock let go) holds the later loads.
        let dt = times[k + 1] - times[k];
        let w = if dt > 0.0 { ((t - times[k]) / dt).clamp(0.0, 1.0) } else { 1.0 };
        let m = r.load_inputs.len();
        let i0 = r.system.info().inputs_offset();
        for j in 0..m {
            let v = if self.keep[j] { (1.0 - w) * r.loads[k * m + j] + w * r.loads[(k + 1) * m + j] } else { 0.0 };
            self.x[i0 + r.load_inputs[j]] = v;
        }
    }
}

impl OdeSystem for Driven<'_, '_> {
    fn dim(&self) -> usize {
        self.replay.y0.len()
    }

    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        self.load(t, y);
        self.replay.system.rhs(0, &self.x, &mut self.scratch, &mut self.out);
        dydt.copy_from_slice(&self.out[..dydt.len()]);
        Ok(())
    }
}
