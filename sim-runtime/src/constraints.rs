//! Closed loops at run time: the residuals of a model's constraints, the
//! assembly of a consistent state from a guess, and the projection that keeps
//! an integrated state on the constraints.
//!
//! A model's `constrain` statements enter its equations at the acceleration
//! level (`A u̇ = c`, see `codegen/src/variants.rs`), so integration error
//! drifts the state off them: over a downswing at the default tolerance a
//! trail hand leaves the grip by ~1e-4 m, and an inconsistent start keeps its
//! error forever.
//!
//! **Projection, not Baumgarte.** Baumgarte stabilisation (`A u̇ = c − 2α ṙ −
//! β² r`) changes the equations, needs gains tuned to the step size and to
//! the model's own time scales (the shaft's ~1e-5 s), and leaves a residual
//! proportional to the integration error. Projecting after every accepted step
//! (Hairer, Lubich & Wanner, *Geometric Numerical Integration*, IV.4) leaves
//! the equations alone and brings the state back to a tolerance that does not
//! depend on the step: Newton on the position residuals, `q ← q − J⁺ r(q)`
//! with `J = ∂r/∂q`, then the velocity residuals, `u ← u − A⁺ (A u + b)`,
//! each the smallest (Euclidean) correction. In a variant that holds locks,
//! the locks' relations (`u_d = Σ cₖ uₖ`, constant coefficients) join the
//! velocity rows, so the correction keeps them.
//!
//! The same two solves, with some coordinates and speeds held, assemble a
//! consistent state from a guess ([`ConstraintSet::assemble`]), and a rank
//! test on the same Jacobians names redundant constraints
//! ([`ConstraintSet::check_rank`]) before a simulation divides by zero.

use gsim_system::{ConstraintLayout, ModelInfo, Scratch, System};
use nalgebra::{DMatrix, DVector};

/// Largest residual the projection leaves, in the constraint's own unit.
pub const PROJECTION_TOLERANCE: f64 = 1e-12;
/// A state whose residual exceeds this (in the constraint's unit) is not
/// on its constraints: runs refuse it as a start.
pub const CONSISTENCY_TOLERANCE: f64 = 1e-8;
/// Newton iterations of one projection.
const PROJECTION_ITERATIONS: usize = 8;
/// Newton iterations of an assembly.
const ASSEMBLY_ITERATIONS: usize = 100;
/// Singular values below this fraction of the largest make a Jacobian rank
/// deficient.
const RANK_TOLERANCE: f64 = 1e-9;

/// The largest violation of a model's constraints at one state.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Residuals {
    /// Largest `|r|` over the position rows (configuration constraints).
    pub position: f64,
    /// Its row (index into the position rows), if there are any.
    pub position_row: Option<usize>,
    /// Largest `|A u + b|` over the velocity rows (every constraint).
    pub velocity: f64,
    /// Its row (index into the velocity rows).
    pub velocity_row: Option<usize>,
}

/// A state's worst violation of its constraints beyond
/// [`CONSISTENCY_TOLERANCE`].
#[derive(Clone, Debug, PartialEq)]
pub struct Violation {
    /// The row, named (`` `TRAILGRIP` (component 2) ``).
    pub row: String,
    /// `position` or `velocity`.
    pub level: &'static str,
    /// Its residual.
    pub residual: f64,
    /// Its unit.
    pub unit: String,
}

/// What one projection did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Projection {
    /// Whether the state changed.
    pub moved: bool,
    /// Largest position residual left.
    pub position_residual: f64,
}

/// Why constraints could not be satisfied or used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ConstraintError {
    /// Newton did not reach the constraints from the guess.
    #[error("no consistent state near the guess: after {iterations} Newton steps {row} still misses by {residual:.3e} {unit} (is the loop closable with the coordinates left free?)")]
    NoConvergence {
        /// Newton steps taken.
        iterations: usize,
        /// The worst row, named (`TRAILGRIP (component 2)`).
        row: String,
        /// Its residual.
        residual: f64,
        /// Its unit.
        unit: String,
    },
    /// The constraints' Jacobian is rank deficient.
    #[error("the {level} constraints are singular at this state: their Jacobian{over} has rank {rank} of {rows} (smallest singular value {smallest:.1e} against {largest:.1e}); {}", cause(*.held, rows_named))]
    Singular {
        /// `position` or `velocity`.
        level: &'static str,
        /// Rank found.
        rank: usize,
        /// Rows.
        rows: usize,
        /// The rows the deficiency involves, named.
        rows_named: String,
        /// Smallest singular value.
        smallest: f64,
        /// Largest singular value.
        largest: f64,
        /// " over the free coordinates" when an assembly held some.
        over: &'static str,
        /// Whether an assembly held coordinates (then holding too many is
        /// the likelier cause).
        held: bool,
    },
    /// An assembly held every coordinate the position rows depend on.
    #[error("every coordinate is held: none is left free to close {rows_named}")]
    NothingFree {
        /// The position rows, named.
        rows_named: String,
    },
    /// A value that is not finite.
    #[error("the constraints are not finite at this state ({0})")]
    NonFinite(String),
}

/// The likely causes of a rank loss, the likeliest first.
fn cause(held: bool, rows: &str) -> String {
    if held {
        format!("the coordinates held leave the loop unclosable (hold fewer), or {rows} are redundant, or the loop is at a singular pose (links aligned)")
    } else {
        format!("{rows} are redundant here, or the loop is at a singular pose (links aligned)")
    }
}

/// A model's constraints at fixed constants: residuals, projection, assembly.
pub struct ConstraintSet<'a> {
    system: &'a dyn System,
    info: &'a ModelInfo,
    layout: ConstraintLayout,
    x: Vec<f64>,
    scratch: Scratch,
    values: Vec<f64>,
    /// Per lock: `(dependent speed, coefficients over the speeds, constant)`,
    /// the lock's relation `u_d - Σ cₖ uₖ - c₀ = 0` as a velocity row.
    lock_rows: Vec<(usize, Vec<f64>, f64)>,
    /// Names of the velocity rows (the position rows are the configuration
    /// constraints' among them, in order).
    velocity_names: Vec<String>,
    velocity_units: Vec<String>,
    position_rows: Vec<usize>,
    /// Workspace of the per-step projection (it must not allocate).
    rows: Vec<f64>,
    residual: Vec<f64>,
    gram: Vec<f64>,
    weights: Vec<f64>,
}

impl<'a> ConstraintSet<'a> {
    /// The constraints of `system` at the constant vector `constants`.
    pub fn new(system: &'a dyn System, constants: &[f64]) -> ConstraintSet<'a> {
        let info = system.info();
        let layout = info.constraint_layout();
        let mut x = vec![0.0; info.n_inputs()];
        let c0 = info.constants_offset();
        x[c0..c0 + constants.len()].copy_from_slice(constants);
        let mut scratch = Scratch::for_system(system);
        // Lock relations are linear in the speeds with constant coefficients
        // (the model checker's invariant): read them off the lock values at
        // zero and at each unit speed.
        let (nq, nu) = (info.coordinates.len(), info.speeds.len());
        let aux_layout = info.aux_layout();
        let mut aux = vec![0.0; aux_layout.len];
        let mut xs = x.clone();
        xs[1..1 + nq].copy_from_slice(&info.initial_q);
        system.aux(&xs, &mut scratch, &mut aux);
        let base: Vec<f64> = (0..info.locks.len()).map(|l| aux[aux_layout.lock_values + l]).collect();
        let mut coefficients = vec![vec![0.0; nu]; info.locks.len()];
        for j in 0..nu {
            xs[1 + nq + j] = 1.0;
            system.aux(&xs, &mut scratch, &mut aux);
            for (l, c) in coefficients.iter_mut().enumerate() {
                c[j] = aux[aux_layout.lock_values + l] - base[l];
            }
            xs[1 + nq + j] = 0.0;
        }
        let lock_rows = info.locks.iter().zip(coefficients).zip(base).map(|((lock, c), b)| (lock.speed, c, b)).collect();
        let mut velocity_names = Vec::new();
        let mut velocity_units = Vec::new();
        let mut position_rows = Vec::new();
        for c in &info.constraints {
            for k in 0..c.rows {
                if c.configuration {
                    position_rows.push(velocity_names.len());
                }
                velocity_names.push(if c.rows == 1 { format!("`{}`", c.name) } else { format!("`{}` (component {})", c.name, k + 1) });
                velocity_units.push(c.unit.clone());
            }
        }
        let most_rows = layout.n_velocity + info.locks.len();
        ConstraintSet {
            system,
            info,
            layout,
            x,
            scratch,
            values: vec![0.0; layout.len],
            lock_rows,
            velocity_names,
            velocity_units,
            position_rows,
            rows: vec![0.0; most_rows * nq.max(nu)],
            residual: vec![0.0; most_rows],
            gram: vec![0.0; most_rows * most_rows],
            weights: vec![0.0; most_rows],
        }
    }

    /// Whether the model has no constraints.
    pub fn is_empty(&self) -> bool {
        self.layout.n_velocity == 0
    }

    /// The name of velocity row `row` (`` `TRAILGRIP` (component 2) ``).
    pub fn velocity_row_name(&self, row: usize) -> &str {
        &self.velocity_names[row]
    }

    /// The name of position row `row`.
    pub fn position_row_name(&self, row: usize) -> &str {
        &self.velocity_names[self.position_rows[row]]
    }

    /// The unit of position row `row` (the velocity row's is that per second,
    /// or the residual's own for a motion constraint).
    pub fn position_row_unit(&self, row: usize) -> &str {
        &self.velocity_units[self.position_rows[row]]
    }

    fn evaluate(&mut self, t: f64, y: &[f64]) {
        self.x[0] = t;
        self.x[1..1 + y.len()].copy_from_slice(y);
        self.system.constraints(&self.x, &mut self.scratch, &mut self.values);
    }

    /// The largest violations at `(t, y)`, `y = [q, u]`.
    pub fn residuals(&mut self, t: f64, y: &[f64]) -> Residuals {
        if self.is_empty() {
            return Residuals::default();
        }
        self.evaluate(t, y);
        let nq = self.info.coordinates.len();
        let l = self.layout;
        let mut r = Residuals::default();
        for i in 0..l.n_position {
            let v = self.values[l.position + i].abs();
            if r.position_row.is_none() || v > r.position || v.is_nan() {
                r.position = v;
                r.position_row = Some(i);
            }
        }
        let u = &y[nq..];
        for i in 0..l.n_velocity {
            let v = self.velocity_residual(i, u).abs();
            if r.velocity_row.is_none() || v > r.velocity || v.is_nan() {
                r.velocity = v;
                r.velocity_row = Some(i);
            }
        }
        r
    }

    /// The worst violation at `(t, y)` beyond [`CONSISTENCY_TOLERANCE`]
    /// (position rows first), if any: a state a run must not start from.
    pub fn violation(&mut self, t: f64, y: &[f64]) -> Option<Violation> {
        let r = self.residuals(t, y);
        let tol = CONSISTENCY_TOLERANCE;
        if let Some(row) = r.position_row.filter(|_| !(r.position <= tol)) {
            return Some(Violation { row: self.position_row_name(row).to_string(), level: "position", residual: r.position, unit: self.position_row_unit(row).to_string() });
        }
        r.velocity_row.filter(|_| !(r.velocity <= tol)).map(|row| Violation {
            row: self.velocity_row_name(row).to_string(),
            level: "velocity",
            residual: r.velocity,
            unit: "per second".to_string(),
        })
    }

    fn velocity_residual(&self, row: usize, u: &[f64]) -> f64 {
        let l = self.layout;
        let nu = u.len();
        let a = &self.values[l.velocity_matrix + row * nu..l.velocity_matrix + (row + 1) * nu];
        a.iter().zip(u).map(|(a, u)| a * u).sum::<f64>() + self.values[l.velocity_rest + row]
    }

    /// Projects `y` at `t` onto the constraints (every coordinate and speed
    /// free, the locks `held` kept); returns whether it moved. Newton stops at
    /// [`PROJECTION_TOLERANCE`] or after a few steps; the velocity rows are
    /// solved exactly.
    ///
    /// Each correction is `-Aᵀ (A Aᵀ)⁻¹ r`, through a Cholesky factorisation
    /// of the small Gram matrix in preallocated buffers (this runs after
    /// every accepted step); where that matrix is singular (a redundant or a
    /// singular loop), the SVD's least-squares step instead.
    pub fn project(&mut self, t: f64, y: &mut [f64], held: &[usize]) -> Result<Projection, ConstraintError> {
        if self.is_empty() {
            return Ok(Projection::default());
        }
        let l = self.layout;
        let (nq, nu) = (self.info.coordinates.len(), self.info.speeds.len());
        let largest = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let mut moved = false;
        self.evaluate(t, y);
        for _ in 0..PROJECTION_ITERATIONS {
            let np = l.n_position;
            if np == 0 || largest(&self.values[l.position..l.position + np]) <= PROJECTION_TOLERANCE {
                break;
            }
            if !largest(&self.values[l.position..l.position + np]).is_finite() {
                return Err(ConstraintError::NonFinite("position residual".into()));
            }
            self.rows[..np * nq].copy_from_slice(&self.values[l.jacobian..l.jacobian + np * nq]);
            self.residual[..np].copy_from_slice(&self.values[l.position..l.position + np]);
            if !self.correct(np, nq, &mut y[..nq]) {
                let all = vec![true; nq];
                self.solve_positions(t, y, &all, 1, false)?;
            }
            moved = true;
            self.evaluate(t, y);
        }
        let position_residual = largest(&self.values[l.position..l.position + l.n_position]);
        // The velocity rows and the held locks, at the final positions.
        let rows = self.fill_velocity_rows(&y[nq..], held);
        if largest(&self.residual[..rows]) > 0.0 {
            if !self.correct(rows, nu, &mut y[nq..]) {
                let all = vec![true; nu];
                self.solve_velocities(t, y, &all, held)?;
            }
            moved = true;
        }
        if y.iter().any(|v| !v.is_finite()) {
            return Err(ConstraintError::NonFinite("projected state".into()));
        }
        Ok(Projection { moved, position_residual })
    }

    /// `x -= Aᵀ (A Aᵀ)⁻¹ r` with `A` (`m × n`, row-major) in `self.rows` and
    /// `r` in `self.residual`: the smallest `δx` with `A δx = -r`. False (and
    /// `x` unchanged) when `A Aᵀ` is not numerically positive definite.
    fn correct(&mut self, m: usize, n: usize, x: &mut [f64]) -> bool {
        let (a, g, w) = (&self.rows[..m * n], &mut self.gram[..m * m], &mut self.weights[..m]);
        for i in 0..m {
            for j in 0..=i {
                let s: f64 = a[i * n..(i + 1) * n].iter().zip(&a[j * n..(j + 1) * n]).map(|(p, q)| p * q).sum();
                g[i * m + j] = s;
            }
        }
        let scale = (0..m).map(|i| g[i * m + i]).fold(0.0f64, f64::max);
        // Cholesky, lower triangle in place.
        for j in 0..m {
            let mut d = g[j * m + j];
            for k in 0..j {
                d -= g[j * m + k] * g[j * m + k];
            }
            if !(d > RANK_TOLERANCE * RANK_TOLERANCE * scale) {
                return false;
            }
            let d = d.sqrt();
            g[j * m + j] = d;
            for i in j + 1..m {
                let mut s = g[i * m + j];
                for k in 0..j {
                    s -= g[i * m + k] * g[j * m + k];
                }
                g[i * m + j] = s / d;
            }
        }
        // G w = r: forward, then back substitution.
        for i in 0..m {
            let mut s = self.residual[i];
            for k in 0..i {
                s -= g[i * m + k] * w[k];
            }
            w[i] = s / g[i * m + i];
        }
        for i in (0..m).rev() {
            let mut s = w[i];
            for k in i + 1..m {
                s -= g[k * m + i] * w[k];
            }
            w[i] = s / g[i * m + i];
        }
        for (c, xc) in x.iter_mut().enumerate().take(n) {
            let d: f64 = (0..m).map(|i| a[i * n + c] * w[i]).sum();
            *xc -= d;
        }
        true
    }

    /// A consistent state near the guess `y`: the position constraints
    /// solved over the free coordinates (damped Newton), then the velocity
    /// constraints and the locks `held` over the free speeds (least change).
    /// Fails when no solution is near, or the constraints are singular there.
    pub fn assemble(&mut self, t: f64, y: &mut [f64], free_q: &[bool], free_u: &[bool], held: &[usize]) -> Result<usize, ConstraintError> {
        if self.is_empty() {
            return Ok(0);
        }
        self.check_position_rank(t, y, free_q)?;
        let iterations = self.solve_positions(t, y, free_q, ASSEMBLY_ITERATIONS, true)?;
        self.check_position_rank(t, y, free_q)?;
        self.check_rank(t, y, held)?;
        self.solve_velocities(t, y, free_u, held)?;
        // Rows the free speeds cannot change must hold already.
        let nq = self.info.coordinates.len();
        let (a, rhs) = self.velocity_system(&y[nq..], held);
        if let Some(i) = (0..a.nrows()).max_by(|&i, &j| rhs[i].abs().total_cmp(&rhs[j].abs())) {
            if !(rhs[i].abs() <= PROJECTION_TOLERANCE.max(1e-10 * y[nq..].iter().fold(1.0f64, |m, v| m.max(v.abs())))) {
                let row = if i < self.layout.n_velocity { self.velocity_names[i].clone() } else { format!("lock `{}`", self.info.locks[held[i - self.layout.n_velocity]].name) };
                return Err(ConstraintError::NoConvergence {
                    iterations,
                    row: format!("{row} at the velocity level (the speeds left free cannot meet it)"),
                    residual: rhs[i].abs(),
                    unit: "per second".to_string(),
                });
            }
        }
        Ok(iterations)
    }

    /// Newton on the position rows over the free coordinates; returns the
    /// steps taken. With `strict`, failing to reach the tolerance is an
    /// error; a projection keeps the best it found.
    fn solve_positions(&mut self, t: f64, y: &mut [f64], free: &[bool], max_iterations: usize, strict: bool) -> Result<usize, ConstraintError> {
        let l = self.layout;
        let np = l.n_position;
        if np == 0 {
            return Ok(0);
        }
        let nq = self.info.coordinates.len();
        let cols: Vec<usize> = (0..nq).filter(|&j| free[j]).collect();
        let largest = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let length = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        self.evaluate(t, y);
        let mut r: Vec<f64> = self.values[l.position..l.position + np].to_vec();
        let mut iterations = 0;
        while largest(&r) > PROJECTION_TOLERANCE && iterations < max_iterations {
            if !largest(&r).is_finite() {
                return Err(ConstraintError::NonFinite(format!("position residual {}", largest(&r))));
            }
            iterations += 1;
            let j = DMatrix::from_fn(np, cols.len(), |i, c| self.values[l.jacobian + i * nq + cols[c]]);
            let step = min_norm_solve(j, DVector::from_iterator(np, r.iter().map(|v| -v)));
            // Damped: halve the step until the residual's length falls (a
            // guess far from the loop); a projection takes the full step.
            let before = length(&r);
            let q0: Vec<f64> = y[..nq].to_vec();
            let mut alpha = 1.0;
            loop {
                for (c, &k) in cols.iter().enumerate() {
                    y[k] = q0[k] + alpha * step[c];
                }
                self.evaluate(t, y);
                let trial = length(&self.values[l.position..l.position + np]);
                if trial < before || !strict || alpha < 1e-4 {
                    break;
                }
                alpha *= 0.5;
            }
            r.copy_from_slice(&self.values[l.position..l.position + np]);
            if strict && alpha < 1e-4 && length(&r) >= before {
                break;
            }
        }
        if strict && largest(&r) > PROJECTION_TOLERANCE {
            let row = (0..np).max_by(|&a, &b| r[a].abs().total_cmp(&r[b].abs())).unwrap_or(0);
            return Err(ConstraintError::NoConvergence {
                iterations,
                row: self.position_row_name(row).to_string(),
                residual: r[row].abs(),
                unit: self.position_row_unit(row).to_string(),
            });
        }
        Ok(iterations)
    }

    /// The velocity rows and the held locks, solved over the free speeds for
    /// the smallest change.
    fn solve_velocities(&mut self, t: f64, y: &mut [f64], free: &[bool], held: &[usize]) -> Result<(), ConstraintError> {
        let l = self.layout;
        let nq = self.info.coordinates.len();
        let nu = self.info.speeds.len();
        self.evaluate(t, y);
        let (a, rhs) = self.velocity_system(&y[nq..], held);
        let cols: Vec<usize> = (0..nu).filter(|&j| free[j]).collect();
        let rows = a.nrows();
        if rows == 0 || l.n_velocity == 0 {
            return Ok(());
        }
        let af = DMatrix::from_fn(rows, cols.len(), |i, c| a[(i, cols[c])]);
        let step = min_norm_solve(af, rhs);
        for (c, &k) in cols.iter().enumerate() {
            y[nq + k] += step[c];
        }
        if y[nq..].iter().any(|v| !v.is_finite()) {
            return Err(ConstraintError::NonFinite("velocity correction".into()));
        }
        Ok(())
    }

    /// The velocity rows `[A; lock rows]` and minus their residuals at `u`.
    fn velocity_system(&mut self, u: &[f64], held: &[usize]) -> (DMatrix<f64>, DVector<f64>) {
        let rows = self.fill_velocity_rows(u, held);
        let a = DMatrix::from_row_slice(rows, u.len(), &self.rows[..rows * u.len()]);
        let rhs = DVector::from_iterator(rows, self.residual[..rows].iter().map(|r| -r));
        (a, rhs)
    }

    /// The velocity rows, then one row per held lock (`u_d - Σ cₖ uₖ`), at
    /// speeds `u`: their coefficients into `rows` (row-major, one column per
    /// speed) and their residuals into `residual`, without allocating (the
    /// projection runs this after every step). Returns the number of rows.
    fn fill_velocity_rows(&mut self, u: &[f64], held: &[usize]) -> usize {
        let l = self.layout;
        let nu = u.len();
        for i in 0..l.n_velocity {
            self.residual[i] = self.velocity_residual(i, u);
            self.rows[i * nu..(i + 1) * nu].copy_from_slice(&self.values[l.velocity_matrix + i * nu..l.velocity_matrix + (i + 1) * nu]);
        }
        for (k, &lock) in held.iter().enumerate() {
            let (d, c, c0) = &self.lock_rows[lock];
            let i = l.n_velocity + k;
            let row = &mut self.rows[i * nu..(i + 1) * nu];
            for (r, c) in row.iter_mut().zip(c) {
                *r = -c;
            }
            row[*d] += 1.0;
            self.residual[i] = u[*d] - c.iter().zip(u).map(|(c, u)| c * u).sum::<f64>() - c0;
        }
        l.n_velocity + held.len()
    }

    /// Fails when the velocity rows with the held locks are rank deficient
    /// at `y`: redundant constraints, or a singular pose. The equations of
    /// motion, which solve for the constraints' multipliers and the holding
    /// torques together, would divide by zero there.
    pub fn check_rank(&mut self, t: f64, y: &[f64], held: &[usize]) -> Result<(), ConstraintError> {
        if self.is_empty() {
            return Ok(());
        }
        let nq = self.info.coordinates.len();
        self.evaluate(t, y);
        let (a, _) = self.velocity_system(&y[nq..], held);
        let mut names: Vec<String> = self.velocity_names.clone();
        names.extend(held.iter().map(|&k| format!("lock `{}`", self.info.locks[k].name)));
        rank_check(a, "velocity", &names, false)
    }

    /// Fails when the position Jacobian over the free coordinates is rank
    /// deficient at `y`: the coordinates left free cannot move the loop in
    /// every direction it must close in (or the constraints are redundant).
    pub fn check_position_rank(&mut self, t: f64, y: &[f64], free_q: &[bool]) -> Result<(), ConstraintError> {
        let l = self.layout;
        if l.n_position == 0 {
            return Ok(());
        }
        let nq = self.info.coordinates.len();
        self.evaluate(t, y);
        let cols: Vec<usize> = (0..nq).filter(|&j| free_q[j]).collect();
        let j = DMatrix::from_fn(l.n_position, cols.len(), |i, c| self.values[l.jacobian + i * nq + cols[c]]);
        let names: Vec<String> = (0..l.n_position).map(|i| self.position_row_name(i).to_string()).collect();
        let held = free_q.iter().any(|f| !f);
        rank_check(j, "position", &names, held)
    }
}

/// The smallest-norm solution of `a x = b` (least squares when `a` is rank
/// deficient), through the SVD.
fn min_norm_solve(a: DMatrix<f64>, b: DVector<f64>) -> DVector<f64> {
    let (rows, cols) = a.shape();
    if rows == 0 || cols == 0 {
        return DVector::zeros(cols);
    }
    let svd = a.svd(true, true);
    let largest = svd.singular_values.iter().copied().fold(0.0, f64::max);
    svd.solve(&b, RANK_TOLERANCE * largest).unwrap_or_else(|_| DVector::zeros(cols))
}

/// An error when `a` (rows named by `names`) has dependent rows.
fn rank_check(a: DMatrix<f64>, level: &'static str, names: &[String], held: bool) -> Result<(), ConstraintError> {
    let rows = a.nrows();
    if rows == 0 {
        return Ok(());
    }
    if a.iter().any(|v| !v.is_finite()) {
        return Err(ConstraintError::NonFinite(format!("{level} Jacobian")));
    }
    let over = if held { " over the free coordinates" } else { "" };
    if a.ncols() == 0 {
        // Everything held: no column to close the loop with.
        return Err(ConstraintError::NothingFree { rows_named: names.join(", ") });
    }
    // The rows' dependence shows in the SVD of the transpose: its right
    // singular vectors of small singular values combine rows.
    let svd = a.transpose().svd(false, true);
    let s = &svd.singular_values;
    let largest = s.iter().copied().fold(0.0, f64::max);
    let rank = s.iter().filter(|&&v| v > RANK_TOLERANCE * largest).count();
    if rank == rows && s.len() >= rows {
        return Ok(());
    }
    let smallest = if s.len() < rows { 0.0 } else { s.iter().copied().fold(f64::INFINITY, f64::min) };
    // Rows taking part in a null combination.
    let v_t = svd.v_t.expect("asked for");
    let mut involved = vec![false; rows];
    for (k, &sv) in s.iter().enumerate() {
        if sv <= RANK_TOLERANCE * largest {
            for (i, inv) in involved.iter_mut().enumerate() {
                if v_t[(k, i)].abs() > 1e-6 {
                    *inv = true;
                }
            }
        }
    }
    if s.len() < rows {
        // More rows than columns: every row is in some dependence.
        involved.iter_mut().for_each(|x| *x = true);
    }
    let rows_named: Vec<&str> = names.iter().zip(&involved).filter(|(_, i)| **i).map(|(n, _)| n.as_str()).collect();
    Err(ConstraintError::Singular { level, rank, rows, rows_named: rows_named.join(", "), smallest, largest, over, held })
}

/// The worst violation of `system`'s constraints at its initial values
/// (coordinates, speeds and constants as declared, t = 0), if any.
pub fn initial_violation(system: &dyn System) -> Option<Violation> {
    let info = system.info();
    let y: Vec<f64> = info.initial_q.iter().chain(&info.initial_u).copied().collect();
    ConstraintSet::new(system, &info.constant_defaults).violation(0.0, &y)
}

/// A consistent state found by [`assemble`].
#[derive(Clone, Debug, PartialEq)]
pub struct Assembly {
    /// `[t, q, u, constants, inputs]`, the guess's with `q` and `u` solved.
    pub x: Vec<f64>,
    /// Newton steps the positions took.
    pub iterations: usize,
    /// What is left.
    pub residuals: Residuals,
}

/// Why [`assemble`] found no state.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AssembleError {
    /// A held name that is no coordinate or speed of the model.
    #[error("unknown coordinate or speed `{name}` in --hold{hint}")]
    Unknown {
        /// The name.
        name: String,
        /// `; did you mean ...?` or nothing.
        hint: String,
    },
    /// The constraints cannot be met near the guess, or are singular there.
    #[error(transparent)]
    Constraints(#[from] ConstraintError),
}

/// Solves the configuration constraints and then the velocity constraints
/// (with the locks of `variant`) from the guess `x0 = [t, q, u, constants,
/// inputs]`, the coordinates and speeds named in `hold` kept; every
/// residual then ≤ [`PROJECTION_TOLERANCE`] in its unit.
pub fn assemble(system: &dyn System, x0: &[f64], hold: &[String], variant: usize) -> Result<Assembly, AssembleError> {
    let info = system.info();
    let (nq, nu) = (info.coordinates.len(), info.speeds.len());
    let mut free_q = vec![true; nq];
    let mut free_u = vec![true; nu];
    for name in hold {
        if let Some(i) = info.coordinates.iter().position(|c| c == name) {
            free_q[i] = false;
        } else if let Some(i) = info.speeds.iter().position(|c| c == name) {
            free_u[i] = false;
        } else {
            let hint = gsim_system::suggest(name, info.coordinates.iter().chain(&info.speeds).map(String::as_str))
                .map_or(String::new(), |s| format!("; did you mean `{s}`?"));
            return Err(AssembleError::Unknown { name: name.clone(), hint });
        }
    }
    let constants = &x0[info.constants_offset()..info.inputs_offset()];
    let mut set = ConstraintSet::new(system, constants);
    let mut y = x0[1..1 + nq + nu].to_vec();
    let held = &info.variants[variant].locks;
    let t = x0[0];
    let iterations = set.assemble(t, &mut y, &free_q, &free_u, held)?;
    let residuals = set.residuals(t, &y);
    let mut x = x0.to_vec();
    x[1..1 + nq + nu].copy_from_slice(&y);
    Ok(Assembly { x, iterations, residuals })
}
