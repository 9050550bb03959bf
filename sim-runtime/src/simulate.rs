//! Integrating any model from a state, in one variant, with its inputs held
//! constant: `gsim simulate`.
//!
//! No actuator acts and no lock is released: the variant's holding torques
//! are solved at every step, the other inputs keep the values given. Closed
//! loops are projected after every accepted step ([`crate::constraints`]);
//! a start off them is refused. Joint limits' bounds are events where the
//! integration restarts, since the stops' forces have kinks there. The result
//! reports the largest configuration-constraint residual over the run and the
//! energy `ke() + pe()` at both ends.

use crate::constraints::{CONSISTENCY_TOLERANCE, ConstraintSet};
use crate::drive::{DriveError, EVENT_TOLERANCE, Integ, Method, Sample};
use crate::integrate::{Direction, Event, OdeSystem, RhsError, StopReason};
use gsim_system::{Scratch, System};

/// How to simulate.
#[derive(Clone, Debug)]
pub struct SimulateOptions {
    /// The variant (its locks held throughout).
    pub variant: usize,
    /// End time (s); the run starts at the state's `t`.
    pub t_end: f64,
    /// Integrator (default [`Method::DEFAULT`]).
    pub method: Method,
    /// Keep every accepted step.
    pub record: bool,
}

/// What a simulation produced.
#[derive(Clone, Debug, PartialEq)]
pub struct Simulation {
    /// `[t, q, u, constants, inputs]` at the end (dependent speeds set by
    /// their locks).
    pub x_end: Vec<f64>,
    /// Accepted steps.
    pub steps: usize,
    /// Right-hand-side evaluations.
    pub rhs_evals: usize,
    /// Largest violation of a configuration constraint over the run (after
    /// projection; at the start before it), in the constraint's unit.
    pub constraint_residual_max: f64,
    /// `ke() + pe()` at the start (J).
    pub energy_initial: f64,
    /// `ke() + pe()` at the end (J).
    pub energy_final: f64,
    /// Every accepted step (with the start), when recorded.
    pub trajectory: Vec<Sample>,
}

/// Integrates `system` from `x0 = [t0, q, u, constants, inputs]` to
/// `options.t_end`.
pub fn simulate(system: &dyn System, x0: &[f64], options: &SimulateOptions) -> Result<Simulation, DriveError> {
    let info = system.info();
    if x0.len() != info.n_inputs() {
        return Err(DriveError::Controls(format!("an input vector of {} values, the model has {}", x0.len(), info.n_inputs())));
    }
    if options.variant >= info.variants.len() {
        return Err(DriveError::Controls(format!("variant {} of {}", options.variant, info.variants.len())));
    }
    let t0 = x0[0];
    if !(options.t_end.is_finite() && options.t_end >= t0) {
        return Err(DriveError::Controls(format!("the end time {} s must be finite and not before the start {t0} s", options.t_end)));
    }
    let n = info.coordinates.len() + info.speeds.len();
    let constants = &x0[info.constants_offset()..info.inputs_offset()];
    let mut ode = Fixed {
        system,
        variant: options.variant,
        x: x0.to_vec(),
        scratch: Scratch::for_system(system),
        out: vec![0.0; info.rhs_len(options.variant)],
        constraints: ConstraintSet::new(system, constants),
        residual_max: 0.0,
        evals: 0,
    };
    let mut y = x0[1..1 + n].to_vec();
    ode.set_dependent_speeds(&mut y);
    let held = &info.variants[options.variant].locks;
    if !ode.constraints.is_empty() {
        if let Some(v) = ode.constraints.violation(t0, &y) {
            return Err(DriveError::Inconsistent { row: v.row, level: v.level, residual: v.residual, unit: v.unit, tolerance: CONSISTENCY_TOLERANCE });
        }
        let r = ode.constraints.residuals(t0, &y);
        ode.constraints.check_rank(t0, &y, held)?;
        ode.residual_max = r.position;
    }
    let energy_initial = ode.energy(t0, &y);
    // Joint-limit bounds, from the auxiliary values at these constants.
    let layout = info.aux_layout();
    let mut aux = vec![0.0; layout.len];
    system.aux(x0, &mut ode.scratch, &mut aux);
    let bounds: Vec<(usize, f64)> = info
        .limits
        .iter()
        .enumerate()
        .flat_map(|(i, l)| [(l.coordinate, aux[layout.limit_bounds + 2 * i]), (l.coordinate, aux[layout.limit_bounds + 2 * i + 1])])
        .filter(|(_, b)| b.is_finite())
        .collect();
    let mut integ = Integ::new(options.method, n);
    let mut trajectory = Vec::new();
    let mut steps = 0usize;
    let mut t = t0;
    let variant = options.variant;
    if options.record {
        trajectory.push(Sample { t, y: y.clone(), variant });
    }
    while t < options.t_end {
        let mut events: Vec<Event<'_, Fixed<'_>>> = bounds
            .iter()
            .map(|&(q, b)| Event::new(move |_: &mut Fixed<'_>, _t: f64, y: &[f64]| y[q] - b).with_direction(Direction::Either).with_tolerance(EVENT_TOLERANCE))
            .collect();
        let record = options.record;
        // The observer sees each segment's start too: the previous end.
        let mut start = true;
        let mut observer = |t: f64, y: &[f64]| {
            if std::mem::take(&mut start) {
                return;
            }
            steps += 1;
            if record {
                trajectory.push(Sample { t, y: y.to_vec(), variant });
            }
        };
        let stop = integ.solve(&mut ode, t, &mut y, options.t_end, &mut events, &mut observer).map_err(|e| crate::drive::integration_error(info, e))?;
        t = match stop {
            StopReason::Reached => options.t_end,
            StopReason::Event { t, .. } => t,
        };
    }
    let energy_final = ode.energy(t, &y);
    let mut x_end = x0.to_vec();
    x_end[0] = t;
    x_end[1..1 + n].copy_from_slice(&y);
    Ok(Simulation {
        x_end,
        steps,
        rhs_evals: ode.evals,
        constraint_residual_max: ode.residual_max,
        energy_initial,
        energy_final,
        trajectory,
    })
}

/// The model in one variant with constant inputs: the ODE.
struct Fixed<'a> {
    system: &'a dyn System,
    variant: usize,
    x: Vec<f64>,
    scratch: Scratch,
    out: Vec<f64>,
    constraints: ConstraintSet<'a>,
    residual_max: f64,
    evals: usize,
}

impl Fixed<'_> {
    fn load(&mut self, t: f64, y: &[f64]) {
        self.x[0] = t;
        self.x[1..1 + y.len()].copy_from_slice(y);
    }

    /// Dependent speeds take their lock values.
    fn set_dependent_speeds(&mut self, y: &mut [f64]) {
        let info = self.system.info();
        let layout = info.aux_layout();
        let mut aux = vec![0.0; layout.len];
        self.load(self.x[0], y);
        self.system.aux(&self.x, &mut self.scratch, &mut aux);
        let nq = info.coordinates.len();
        for &l in &info.variants[self.variant].locks {
            y[nq + info.locks[l].speed] = aux[layout.lock_values + l];
        }
    }

    fn energy(&mut self, t: f64, y: &[f64]) -> f64 {
        self.load(t, y);
        let mut e = [0.0; 2];
        self.system.energy(&self.x, &mut self.scratch, &mut e);
        e[0] + e[1]
    }
}

impl OdeSystem for Fixed<'_> {
    fn dim(&self) -> usize {
        let info = self.system.info();
        info.coordinates.len() + info.speeds.len()
    }

    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        self.load(t, y);
        self.system.rhs(self.variant, &self.x, &mut self.scratch, &mut self.out);
        self.evals += 1;
        dydt.copy_from_slice(&self.out[..y.len()]);
        Ok(())
    }

    fn projects(&self) -> bool {
        !self.constraints.is_empty()
    }

    fn project(&mut self, t: f64, y: &mut [f64]) -> Result<bool, RhsError> {
        let locks = &self.system.info().variants[self.variant].locks;
        let p = self.constraints.project(t, y, locks).map_err(|e| RhsError::new(e.to_string()))?;
        self.residual_max = self.residual_max.max(p.position_residual);
        Ok(p.moved)
    }
}
