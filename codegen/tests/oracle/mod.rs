//! An independent derivation to check the symbolic engine against.
//!
//! For tree models built from simple rotations by one coordinate each (the
//! golfer, pendulums), this computes the equations of motion numerically:
//! recursive kinematics (rotation matrices, `ω`, `α`, `v`, `a` along the tree,
//! as in recursive Newton–Euler), partial velocities as velocities at unit
//! speeds, Kane's equations summed numerically, locks solved as one augmented
//! LU system, grip reactions by Newton–Euler on the club. It shares nothing
//! with `codegen` but the parsed model.

use model_dsl::model::*;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

pub(crate) struct Oracle<'m> {
    pub(crate) m: &'m Model,
    pub(crate) consts: Vec<f64>,
}

#[derive(Clone, Debug)]
pub(crate) struct State {
    pub(crate) t: f64,
    pub(crate) q: Vec<f64>,
    /// Model speeds (auxiliary ones zero).
    pub(crate) u: Vec<f64>,
    pub(crate) udot: Vec<f64>,
    pub(crate) inputs: Vec<f64>,
}

pub(crate) struct Kinematics {
    pub(crate) rot: Vec<Matrix3<f64>>,
    pub(crate) omega: Vec<Vector3<f64>>,
    pub(crate) alpha: Vec<Vector3<f64>>,
    pub(crate) pos: Vec<Vector3<f64>>,
    pub(crate) vel: Vec<Vector3<f64>>,
    pub(crate) acc: Vec<Vector3<f64>>,
}

pub(crate) struct Solution {
    pub(crate) udot: Vec<f64>,
    pub(crate) holding: Vec<f64>,
    pub(crate) kin: Kinematics,
    pub(crate) state: State,
}

impl<'m> Oracle<'m> {
    pub(crate) fn new(m: &'m Model) -> Self {
        Oracle { m, consts: m.constants.iter().map(|c| c.value).collect() }
    }

    /// Why the oracle cannot derive `m`'s equations, if it cannot: it knows
    /// trees of simple rotations by one coordinate or a constant each, with
    /// `Q' = U`, forces, torques and joint spring–dampers, and no
    /// configuration constraints, joint limits, point springs or particles.
    /// (Unsupported expressions it meets while evaluating panic with a
    /// message that starts `oracle:`.)
    pub(crate) fn cannot_read(m: &Model) -> Option<String> {
        if !m.constraints.is_empty() {
            return Some("configuration constraints".into());
        }
        if !m.limits.is_empty() {
            return Some("joint limits".into());
        }
        if m.loads.iter().any(|l| matches!(l, Load::PointSpring { .. })) {
            return Some("point springs".into());
        }
        if m.points.iter().any(|p| p.mass.is_some()) {
            return Some("particles".into());
        }
        for f in &m.frames[1..] {
            match &f.orientation {
                Some(o) if matches!(o.rotation, Rotation::Simple { .. }) => {}
                Some(_) => return Some(format!("frame {}: a rotation by several angles", f.name)),
                None => return Some(format!("frame {}: no orientation", f.name)),
            }
        }
        for c in &m.coordinates {
            if !matches!(&c.qdot, Qdot::Given(Expr::Speed(_))) {
                return Some(format!("coordinate {}: a kinematic equation other than Q' = U", c.name));
            }
        }
        None
    }

    pub(crate) fn scalar(&self, e: &Expr, s: &State) -> f64 {
        let f = |x: &Expr| self.scalar(x, s);
        match e {
            Expr::Num(v) => *v,
            Expr::Time => s.t,
            Expr::Const(c) => self.consts[c.index()],
            Expr::Coord(c) => s.q[c.index()],
            Expr::Speed(c) => s.u[c.index()],
            Expr::SpeedDot(c) => s.udot[c.index()],
            Expr::Input(i) => s.inputs[i.index()],
            // Reactions do no work on the real motion.
            Expr::Reaction(_) => 0.0,
            Expr::Scalar(x) => f(&self.m.scalars[x.index()].expr),
            Expr::Neg(x) => -f(x),
            Expr::Add(a, b) => f(a) + f(b),
            Expr::Sub(a, b) => f(a) - f(b),
            Expr::Mul(a, b) => f(a) * f(b),
            Expr::Div(a, b) => f(a) / f(b),
            Expr::Pow(a, b) => f(a).powf(f(b)),
            Expr::Call(Func::Sin, x) => f(&x[0]).sin(),
            Expr::Call(Func::Cos, x) => f(&x[0]).cos(),
            Expr::Call(Func::Acos, x) => f(&x[0]).acos(),
            other => panic!("oracle: unsupported scalar {other:?}"),
        }
    }

    fn vector(&self, e: &VecExpr, s: &State, k: &Kinematics) -> Vector3<f64> {
        match e {
            VecExpr::Zero => Vector3::zeros(),
            VecExpr::Basis(f, i) => k.rot[f.index()].column(*i as usize).into(),
            VecExpr::Scale(a, v) => self.scalar(a, s) * self.vector(v, s, k),
            VecExpr::Add(a, b) => self.vector(a, s, k) + self.vector(b, s, k),
            VecExpr::Sub(a, b) => self.vector(a, s, k) - self.vector(b, s, k),
            VecExpr::Neg(a) => -self.vector(a, s, k),
            VecExpr::Named(v) => self.vector(&self.m.vectors[v.index()].expr, s, k),
            other => panic!("oracle: unsupported vector {other:?}"),
        }
    }

    /// `(axis in parent components, sign, coordinate or constant angle)`.
    fn joint(&self, f: usize) -> Option<(Vector3<f64>, Option<(usize, f64)>, f64, FrameId)> {
        let o = self.m.frames[f].orientation.as_ref()?;
        let Rotation::Simple { axis, angle, .. } = &o.rotation else { panic!("oracle: simple rotations only") };
        let dummy = State { t: 0.0, q: vec![], u: vec![], udot: vec![], inputs: vec![] };
        let n = Vector3::new(self.scalar(&axis[0], &dummy), self.scalar(&axis[1], &dummy), self.scalar(&axis[2], &dummy));
        let (coord, fixed) = match angle {
            Expr::Coord(c) => (Some((c.index(), 1.0)), 0.0),
            Expr::Neg(x) => match **x {
                Expr::Coord(c) => (Some((c.index(), -1.0)), 0.0),
                _ => (None, -self.scalar(x, &dummy)),
            },
            other => (None, self.scalar(other, &dummy)),
        };
        Some((n, coord, fixed, o.parent))
    }

    /// Speed index driving coordinate `c` (`Q' = U`).
    fn speed_of(&self, c: usize) -> usize {
        match &self.m.coordinates[c].qdot {
            Qdot::Given(Expr::Speed(s)) => s.index(),
            other => panic!("oracle: kinematic equations must be `Q' = U`, found {other:?}"),
        }
    }

    pub(crate) fn kinematics(&self, s: &State) -> Kinematics {
        let nf = self.m.frames.len();
        let mut rot = vec![Matrix3::identity(); nf];
        let mut omega = vec![Vector3::zeros(); nf];
        let mut alpha = vec![Vector3::zeros(); nf];
        let mut done = vec![false; nf];
        done[0] = true;
        while done.iter().any(|d| !d) {
            for f in 1..nf {
                if done[f] {
                    continue;
                }
                let (n, coord, fixed, parent) = self.joint(f).expect("oriented");
                let p = parent.index();
                if !done[p] {
                    continue;
                }
                let (theta, rate, acc) = match coord {
                    Some((c, sign)) => {
                        let sp = self.speed_of(c);
                        (sign * s.q[c], sign * s.u[sp], sign * s.udot[sp])
                    }
                    None => (fixed, 0.0, 0.0),
                };
                let rel = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(n), theta).into_inner();
                rot[f] = rot[p] * rel;
                let axis_n = rot[p] * n;
                omega[f] = omega[p] + rate * axis_n;
                alpha[f] = alpha[p] + acc * axis_n + omega[p].cross(&(rate * axis_n));
                done[f] = true;
            }
        }
        let np = self.m.points.len();
        let mut pos = vec![Vector3::zeros(); np];
        let mut vel = vec![Vector3::zeros(); np];
        let mut acc = vec![Vector3::zeros(); np];
        let mut pd = vec![false; np];
        let k0 = Kinematics { rot: rot.clone(), omega: omega.clone(), alpha: alpha.clone(), pos: vec![], vel: vec![], acc: vec![] };
        while pd.iter().any(|d| !d) {
            for p in 0..np {
                if pd[p] {
                    continue;
                }
                match &self.m.points[p].position {
                    None => pd[p] = true,
                    Some((q, e)) => {
                        if !pd[q.index()] {
                            continue;
                        }
                        // Edge fixed in one frame: find it from the expression's basis.
                        let r = self.vector(e, s, &k0);
                        let frame = basis_frame(e).unwrap_or(0);
                        let (w, a) = (omega[frame], alpha[frame]);
                        let q = q.index();
                        pos[p] = pos[q] + r;
                        vel[p] = vel[q] + w.cross(&r);
                        acc[p] = acc[q] + a.cross(&r) + w.cross(&w.cross(&r));
                        pd[p] = true;
                    }
                }
            }
        }
        Kinematics { rot, omega, alpha, pos, vel, acc }
    }

    /// Applied forces per point and torques per frame (in N).
    fn loads(&self, s: &State, k: &Kinematics) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let mut fp = vec![Vector3::zeros(); self.m.points.len()];
        let mut tf = vec![Vector3::zeros(); self.m.frames.len()];
        if let Some(g) = &self.m.gravity {
            let g = self.vector(g, s, k);
            for b in &self.m.bodies {
                fp[b.mass_center.index()] += self.scalar(&b.mass, s) * g;
            }
        }
        for l in &self.m.loads {
            match l {
                Load::Force { point, reaction, force } => {
                    let f = self.vector(force, s, k);
                    fp[point.index()] += f;
                    if let Some(r) = reaction {
                        fp[r.index()] -= f;
                    }
                }
                Load::Torque { frame, reaction, torque } => {
                    let t = self.vector(torque, s, k);
                    tf[frame.index()] += t;
                    if let Some(r) = reaction {
                        tf[r.index()] -= t;
                    }
                }
                Load::JointSpring { frame, stiffness, damping } => {
                    let (n, coord, _, parent) = self.joint(frame.index()).expect("joint");
                    let (c, sign) = coord.expect("a coordinate joint");
                    let theta = sign * s.q[c];
                    let rate = sign * s.u[self.speed_of(c)];
                    let mut tau = 0.0;
                    if let Some(x) = stiffness {
                        tau -= self.scalar(x, s) * theta;
                    }
                    if let Some(x) = damping {
                        tau -= self.scalar(x, s) * rate;
                    }
                    let axis = k.rot[parent.index()] * n;
                    tf[frame.index()] += tau * axis;
                    tf[parent.index()] -= tau * axis;
                }
                Load::PointSpring { .. } => panic!("oracle: point springs unsupported"),
            }
        }
        (fp, tf)
    }

    /// Generalized forces (active + inertia) at the state, for real speeds.
    fn generalized(&self, s: &State, real: &[usize]) -> (DVector<f64>, DMatrix<f64>) {
        let k = self.kinematics(s);
        let (fp, tf) = self.loads(s, &k);
        let n = real.len();
        let mut f = DVector::zeros(n);
        let mut mm = DMatrix::zeros(n, n);
        // Partial velocities: kinematics at unit speeds, no rates.
        let partials: Vec<Kinematics> = real
            .iter()
            .map(|&r| {
                let mut u = vec![0.0; s.u.len()];
                u[r] = 1.0;
                self.kinematics(&State { u, udot: vec![0.0; s.u.len()], ..s.clone() })
            })
            .collect();
        for (i, pk) in partials.iter().enumerate() {
            let mut x = 0.0;
            for p in 0..fp.len() {
                x += fp[p].dot(&pk.vel[p]);
            }
            for fr in 0..tf.len() {
                x += tf[fr].dot(&pk.omega[fr]);
            }
            for (bi, b) in self.m.bodies.iter().enumerate() {
                let _ = bi;
                let mass = self.scalar(&b.mass, s);
                let rot = k.rot[b.frame.index()];
                let iv: Vec<f64> = b.inertia.iter().map(|e| self.scalar(e, s)).collect();
                let ib = Matrix3::new(iv[0], iv[3], iv[5], iv[3], iv[1], iv[4], iv[5], iv[4], iv[2]);
                let inn = rot * ib * rot.transpose();
                let (w, al, a) = (k.omega[b.frame.index()], k.alpha[b.frame.index()], k.acc[b.mass_center.index()]);
                let rstar = -mass * a;
                let tstar = -(inn * al + w.cross(&(inn * w)));
                x += rstar.dot(&pk.vel[b.mass_center.index()]) + tstar.dot(&pk.omega[b.frame.index()]);
                for (j, pj) in partials.iter().enumerate() {
                    mm[(i, j)] += mass * pk.vel[b.mass_center.index()].dot(&pj.vel[b.mass_center.index()])
                        + pk.omega[b.frame.index()].dot(&(inn * pj.omega[b.frame.index()]));
                }
            }
            f[i] = x;
        }
        (f, mm)
    }

    /// The equations of `variant` at a state as one linear system
    /// `[M  -B; A 0] [u̇; τ] = [f0; 0]` in the real speeds' accelerations and
    /// the holding torques, with the state whose dependent speeds (of the
    /// variant's locks) are replaced by their values.
    fn augmented(&self, variant: usize, s: &State) -> (DMatrix<f64>, DVector<f64>, State, Vec<usize>) {
        let real: Vec<usize> = (0..self.m.speeds.len()).filter(|&i| !self.m.speeds[i].auxiliary).collect();
        let n = real.len();
        let mut s = s.clone();
        let locks: Vec<&Lock> = self.m.variants[variant].locks.iter().map(|l| &self.m.locks[l.index()]).collect();
        // Linear lock coefficients by evaluation at unit speeds.
        let coeffs: Vec<Vec<f64>> = locks
            .iter()
            .map(|l| {
                real.iter()
                    .map(|&r| {
                        let mut u = vec![0.0; s.u.len()];
                        u[r] = 1.0;
                        self.scalar(&l.value, &State { u, ..s.clone() })
                    })
                    .collect()
            })
            .collect();
        for (l, c) in locks.iter().zip(&coeffs) {
            s.u[l.speed.index()] = real.iter().zip(c).map(|(&r, ci)| ci * s.u[r]).sum();
        }
        for l in &locks {
            s.inputs[l.held_by.index()] = 0.0;
        }
        s.udot = vec![0.0; s.u.len()];
        let (f0, mm) = self.generalized(&s, &real);
        let ml = locks.len();
        let mut bcols = DMatrix::zeros(n, ml);
        for (j, l) in locks.iter().enumerate() {
            let mut s1 = s.clone();
            s1.inputs[l.held_by.index()] = 1.0;
            let (f1, _) = self.generalized(&s1, &real);
            bcols.set_column(j, &(f1 - &f0));
        }
        // [M  -B; A 0] [u̇; τ] = [f0; 0]
        let mut big = DMatrix::zeros(n + ml, n + ml);
        big.view_mut((0, 0), (n, n)).copy_from(&mm);
        big.view_mut((0, n), (n, ml)).copy_from(&(-&bcols));
        let mut rhs = DVector::zeros(n + ml);
        rhs.rows_mut(0, n).copy_from(&f0);
        for (j, (l, c)) in locks.iter().zip(&coeffs).enumerate() {
            let d = real.iter().position(|&r| r == l.speed.index()).expect("real");
            big[(n + j, d)] = 1.0;
            for (i, ci) in c.iter().enumerate() {
                big[(n + j, i)] -= ci;
            }
        }
        (big, rhs, s, real)
    }

    /// How far accelerations and holding torques (in the oracle's order)
    /// are from satisfying the equations of `variant` at a state: the
    /// componentwise backward error `max_i |r_i| / (Σ_j |A_ij||x_j| + |b_i|)`
    /// of the linear system (Oettli–Prager). A backward-stable solve of
    /// this system keeps it near `eps` however ill-conditioned the system;
    /// codegen solves another, equivalent one (see [`Oracle::roundoff`]).
    pub(crate) fn backward_error(&self, variant: usize, s: &State, udot: &[f64], holding: &[f64]) -> f64 {
        let (big, rhs, _, _) = self.augmented(variant, s);
        let x = DVector::from_iterator(udot.len() + holding.len(), udot.iter().chain(holding).copied());
        let r = &big * &x - &rhs;
        (0..r.len())
            .map(|i| {
                let scale: f64 = (0..x.len()).map(|j| (big[(i, j)] * x[j]).abs()).sum::<f64>() + rhs[i].abs();
                r[i].abs() / scale.max(1e-300)
            })
            .fold(0.0, f64::max)
    }

    /// The relative roundoff that codegen's way of solving a variant
    /// (range space: `u̇ = M⁻¹f₀ + M⁻¹Bτ`, see codegen/src/variants.rs) may
    /// leave in its accelerations and holding torques at a state, relative
    /// to their largest: `4·eps·κ(M)·ρ`, with `κ(M)` the condition number of
    /// the full mass matrix and `ρ ≥ 1` how much larger the free
    /// accelerations `M⁻¹f₀` are than the locked ones (the cancellation
    /// when the loads a lock holds are large, as the springs of a rigid
    /// club bent at random). Measured: at most a third of this over the
    /// bundled models; a wrong term is off by orders of magnitude more.
    pub(crate) fn roundoff(&self, variant: usize, s: &State) -> f64 {
        let (big, rhs, st, real) = self.augmented(variant, s);
        let (f0, mm) = self.generalized(&st, &real);
        let sv = mm.clone().singular_values();
        let free = mm.lu().solve(&f0).expect("nonsingular mass matrix").amax();
        let locked = big.lu().solve(&rhs).expect("nonsingular").rows(0, real.len()).amax();
        let rho = (free / locked.max(1e-300)).max(1.0);
        4.0 * f64::EPSILON * (sv.max() / sv.min()) * rho
    }

    /// Solves the equations of `variant` at a state (dependent speeds of the
    /// variant's locks are replaced by their values first).
    pub(crate) fn solve(&self, variant: usize, s: &State) -> Solution {
        let (big, rhs, s, real) = self.augmented(variant, s);
        let n = real.len();
        let locks: Vec<&Lock> = self.m.variants[variant].locks.iter().map(|l| &self.m.locks[l.index()]).collect();
        let ml = locks.len();
        let x = big.lu().solve(&rhs).expect("nonsingular");
        let mut udot = vec![0.0; s.u.len()];
        for (i, &r) in real.iter().enumerate() {
            udot[r] = x[i];
        }
        let holding: Vec<f64> = (0..ml).map(|j| x[n + j]).collect();
        let mut s2 = s.clone();
        for (l, h) in locks.iter().zip(&holding) {
            s2.inputs[l.held_by.index()] = *h;
        }
        s2.udot = udot.clone();
        let kin = self.kinematics(&s2);
        Solution { udot: real.iter().map(|&r| udot[r]).collect(), holding, kin, state: s2 }
    }

    /// Kinetic energy.
    pub(crate) fn kinetic(&self, s: &State) -> f64 {
        let k = self.kinematics(s);
        self.m
            .bodies
            .iter()
            .map(|b| {
                let mass = self.scalar(&b.mass, s);
                let rot = k.rot[b.frame.index()];
                let iv: Vec<f64> = b.inertia.iter().map(|e| self.scalar(e, s)).collect();
                let ib = Matrix3::new(iv[0], iv[3], iv[5], iv[3], iv[1], iv[4], iv[5], iv[4], iv[2]);
                let w = k.omega[b.frame.index()];
                let v = k.vel[b.mass_center.index()];
                0.5 * mass * v.dot(&v) + 0.5 * w.dot(&(rot * ib * rot.transpose() * w))
            })
            .sum()
    }

    /// Force and torque (about `grip`) that the rest of the model exerts on
    /// the bodies `club`, excluding `known` torque (from inputs) — Newton–Euler.
    pub(crate) fn grip_loads(&self, sol: &Solution, club: &[usize], grip: usize) -> (Vector3<f64>, Vector3<f64>) {
        let k = &sol.kin;
        let s = &sol.state;
        let g = self.m.gravity.as_ref().map_or(Vector3::zeros(), |g| self.vector(g, s, k));
        let mut f = Vector3::zeros();
        let mut t = Vector3::zeros();
        let o = k.pos[grip];
        for &bi in club {
            let b = &self.m.bodies[bi];
            let mass = self.scalar(&b.mass, s);
            let rot = k.rot[b.frame.index()];
            let iv: Vec<f64> = b.inertia.iter().map(|e| self.scalar(e, s)).collect();
            let ib = Matrix3::new(iv[0], iv[3], iv[5], iv[3], iv[1], iv[4], iv[5], iv[4], iv[2]);
            let inn = rot * ib * rot.transpose();
            let (w, al, a) = (k.omega[b.frame.index()], k.alpha[b.frame.index()], k.acc[b.mass_center.index()]);
            let r = k.pos[b.mass_center.index()] - o;
            let net = mass * a - mass * g;
            f += net;
            t += r.cross(&net) + inn * al + w.cross(&(inn * w));
        }
        (f, t)
    }
}

/// The frame whose basis an edge expression is written in.
fn basis_frame(e: &VecExpr) -> Option<usize> {
    match e {
        VecExpr::Basis(f, _) => Some(f.index()),
        VecExpr::Scale(_, v) | VecExpr::Neg(v) => basis_frame(v),
        VecExpr::Add(a, b) | VecExpr::Sub(a, b) => basis_frame(a).or_else(|| basis_frame(b)),
        _ => None,
    }
}
