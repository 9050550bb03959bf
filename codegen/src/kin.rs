//! Kinematics: direction cosines, angular velocities, positions, velocities
//! and accelerations of a model, and the lowering of its expressions into the
//! arena.
//!
//! Everything is derived at the velocity level *with* auxiliary speeds (so
//! that partial velocities with respect to them exist); the actual motion is
//! recovered by [`Kin::motion`], which sets auxiliary speeds and their rates
//! to zero. Time derivatives follow the kinematic differential equations.

use crate::diff::TimeDerivative;
use crate::error::DeriveError;
use crate::expr::{Arena, ExprId, F1, Sym};
use crate::vector::{Dyadic, Frames, Mat3, Vector, axis_rotation, cross3, matmul, matvec, rodrigues, transpose};
use model_dsl::model::*;
use rustc_hash::FxHashMap;

/// The kinematics of one model over one arena.
pub struct Kin<'m> {
    /// The model.
    pub m: &'m Model,
    /// The expressions.
    pub ar: Arena,
    /// Direction cosines.
    pub frames: Frames,
    /// `d/dt` with coordinate rates from the kinematic equations.
    pub td: TimeDerivative,
    omega_rel: Vec<Option<Vector>>,
    omega: Vec<Option<Vector>>,
    edge: Vec<Option<Vector>>,
    vel: Vec<Option<Vector>>,
    acc: Vec<Option<Vector>>,
    scalars: Vec<Option<ExprId>>,
    vectors: Vec<Option<Vector>>,
    dyadics: Vec<Option<Dyadic>>,
    motion_memo: FxHashMap<ExprId, ExprId>,
    /// Whether derived kinematics may be used yet (false while building them).
    ready: bool,
    /// The Newtonian frame.
    pub n: FrameId,
}

impl<'m> Kin<'m> {
    /// Builds the frame tree, kinematic equations and angular velocities.
    pub fn new(m: &'m Model) -> Result<Kin<'m>, DeriveError> {
        let nf = m.frames.len();
        let mut k = Kin {
            m,
            ar: Arena::new(),
            frames: Frames::new(vec![None], vec![]),
            td: TimeDerivative::new(Vec::new(), true),
            omega_rel: vec![None; nf],
            omega: vec![None; nf],
            edge: vec![None; m.points.len()],
            vel: vec![None; m.points.len()],
            acc: vec![None; m.points.len()],
            scalars: vec![None; m.scalars.len()],
            vectors: vec![None; m.vectors.len()],
            dyadics: vec![None; m.dyadics.len()],
            motion_memo: FxHashMap::default(),
            ready: false,
            n: FrameId(0),
        };
        // 1. Direction cosines of each frame relative to its parent.
        let mut parent = vec![None; nf];
        let mut to_parent = Vec::with_capacity(nf);
        for (i, f) in m.frames.iter().enumerate() {
            match &f.orientation {
                None => to_parent.push(crate::vector::identity(&k.ar)),
                Some(o) => {
                    parent[i] = Some(o.parent);
                    let c = k.rotation_dcm(&o.rotation)?;
                    to_parent.push(c);
                }
            }
        }
        k.frames = Frames::new(parent, to_parent);
        // 2. Given angular velocities relative to parents (no derived kinematics inside).
        for (i, f) in m.frames.iter().enumerate() {
            if let Some(w) = &f.angular_velocity {
                let v = k.vector(w)?;
                k.omega_rel[i] = Some(v);
            }
        }
        // 3. Kinematic differential equations.
        let mut qdot = Vec::with_capacity(m.coordinates.len());
        for c in &m.coordinates {
            let e = match &c.qdot {
                Qdot::Given(e) => k.scalar(e)?,
                Qdot::FromRotation { frame, index } => k.qdot_from_rotation(*frame, *index as usize, &c.name)?,
            };
            qdot.push(e);
        }
        k.td = TimeDerivative::new(qdot, true);
        // 4. Derived angular velocities, then all relative to N.
        for i in 0..nf {
            if k.omega_rel[i].is_none() {
                if let Some(o) = &m.frames[i].orientation {
                    let w = k.derived_angular_velocity(o)?;
                    k.omega_rel[i] = Some(w);
                }
            }
        }
        for i in 0..nf {
            k.omega_of(FrameId(i as u32));
        }
        k.ready = true;
        Ok(k)
    }

    /// Sets auxiliary speeds and their rates to zero: the actual motion.
    pub fn motion(&mut self, e: ExprId) -> ExprId {
        let m = self.m;
        let zero = self.ar.zero();
        let map = |s: Sym| match s {
            Sym::Speed(i) | Sym::SpeedDot(i) if m.speeds[i as usize].auxiliary => Some(zero),
            _ => None,
        };
        self.ar.subs(e, &map, &mut self.motion_memo)
    }

    /// [`Kin::motion`] of each component.
    pub fn motion_vec(&mut self, v: &Vector) -> Vector {
        let terms: Vec<(FrameId, [ExprId; 3])> =
            v.terms.iter().map(|(f, c)| (*f, [self.motion(c[0]), self.motion(c[1]), self.motion(c[2])])).collect();
        let mut out = Vector::zero();
        for (f, c) in terms {
            let part = Vector::new(&self.ar, f, c);
            out = out.add(&mut self.ar, &part);
        }
        out
    }

    fn rotation_dcm(&mut self, r: &Rotation) -> Result<Mat3, DeriveError> {
        Ok(match r {
            Rotation::Simple { basis: Some(k), angle, .. } => {
                let a = self.scalar(angle)?;
                axis_rotation(&mut self.ar, *k, a)
            }
            Rotation::Simple { axis, angle, basis: None } => {
                let a = self.scalar(angle)?;
                let n = [self.scalar(&axis[0])?, self.scalar(&axis[1])?, self.scalar(&axis[2])?];
                rodrigues(&mut self.ar, &n, a)
            }
            Rotation::Sequence { axes, body_fixed, angles } => {
                let mut r = Vec::with_capacity(3);
                for (k, a) in axes.iter().zip(angles) {
                    let a = self.scalar(a)?;
                    r.push(axis_rotation(&mut self.ar, *k, a));
                }
                let (first, second, third) = if *body_fixed { (&r[0], &r[1], &r[2]) } else { (&r[2], &r[1], &r[0]) };
                let t = matmul(&mut self.ar, first, second);
                matmul(&mut self.ar, &t, third)
            }
            Rotation::Matrix(m) => {
                let mut out = [[self.ar.zero(); 3]; 3];
                for i in 0..3 {
                    for j in 0..3 {
                        out[i][j] = self.scalar(&m[i][j])?;
                    }
                }
                out
            }
        })
    }

    /// For a rotation by angles, the axis of each angle in the parent's basis
    /// (`ω = Σ θᵢ' eᵢ`).
    fn angle_axes(&mut self, child: FrameId, o: &Orientation) -> Result<(Vec<ExprId>, Vec<[ExprId; 3]>), DeriveError> {
        let ar = &mut self.ar;
        match &o.rotation {
            Rotation::Simple { axis, angle, .. } => {
                let n = [self.scalar(&axis[0])?, self.scalar(&axis[1])?, self.scalar(&axis[2])?];
                let a = self.scalar(angle)?;
                Ok((vec![a], vec![n]))
            }
            Rotation::Sequence { axes, body_fixed, angles } => {
                let th = [self.scalar(&angles[0])?, self.scalar(&angles[1])?, self.scalar(&angles[2])?];
                let ar = &mut self.ar;
                let unit = |ar: &Arena, k: usize| {
                    let mut v = [ar.zero(); 3];
                    v[k] = ar.one();
                    v
                };
                let col = |m: &Mat3, k: usize| [m[0][k], m[1][k], m[2][k]];
                let (e1, e2, e3) = if *body_fixed {
                    let r1 = axis_rotation(ar, axes[0], th[0]);
                    let c = self.frames.dcm(ar, o.parent, child);
                    (unit(ar, axes[0]), col(&r1, axes[1]), col(&c, axes[2]))
                } else {
                    let r3 = axis_rotation(ar, axes[2], th[2]);
                    let r2 = axis_rotation(ar, axes[1], th[1]);
                    let r32 = matmul(ar, &r3, &r2);
                    (col(&r32, axes[0]), col(&r3, axes[1]), unit(ar, axes[2]))
                };
                Ok((th.to_vec(), vec![e1, e2, e3]))
            }
            Rotation::Matrix(_) => {
                let _ = ar;
                Err(DeriveError::Unsupported("rates of a rotation given as a matrix cannot be split into angle rates".into()))
            }
        }
    }

    fn qdot_from_rotation(&mut self, frame: FrameId, index: usize, coord: &str) -> Result<ExprId, DeriveError> {
        let f = &self.m.frames[frame.index()];
        let o = f.orientation.as_ref().ok_or_else(|| DeriveError::Unsupported(format!("`{coord}`: frame has no rotation")))?;
        let w = self.omega_rel[frame.index()].clone().ok_or_else(|| {
            DeriveError::Unsupported(format!("`{coord}`: kindiffs needs the given angular velocity of `{}`", f.name))
        })?;
        let (angles, axes) = self.angle_axes(frame, o)?;
        let wp = self.frames.express(&mut self.ar, &w, o.parent);
        let ar = &mut self.ar;
        let rate = if axes.len() == 1 {
            dot3(ar, &wp, &axes[0])
        } else {
            // Cramer's rule on ω = Σ θᵢ' eᵢ.
            let c23 = cross3(ar, &axes[1], &axes[2]);
            let c31 = cross3(ar, &axes[2], &axes[0]);
            let c12 = cross3(ar, &axes[0], &axes[1]);
            let det = dot3(ar, &axes[0], &c23);
            let num = dot3(ar, &wp, [&c23, &c31, &c12][index]);
            ar.div(num, det)
        };
        // The angle is the coordinate (checked by model-dsl), or its
        // negative where the axis is negative.
        let q = self.m.coordinates.iter().position(|c| c.name == coord).expect("coordinate exists") as u32;
        let sign = self.ar.diff(angles[index], Sym::Coord(q));
        match self.ar.as_num(sign) {
            Some(1.0) => Ok(rate),
            Some(-1.0) => Ok(self.ar.neg(rate)),
            _ => Err(DeriveError::Unsupported(format!("`{coord}` is not a plain angle of its rotation"))),
        }
    }

    fn derived_angular_velocity(&mut self, o: &Orientation) -> Result<Vector, DeriveError> {
        if let Rotation::Matrix(_) = o.rotation {
            // [ω]× = Ċ Cᵀ in the parent's basis.
            let child = (0..self.m.frames.len())
                .find(|&i| self.m.frames[i].orientation.as_ref().is_some_and(|x| std::ptr::eq(x, o)))
                .expect("orientation belongs to a frame");
            let c = self.frames.dcm(&mut self.ar, o.parent, FrameId(child as u32));
            let mut cd = c;
            for row in &mut cd {
                for x in row.iter_mut() {
                    *x = self.td.dt(&mut self.ar, *x);
                }
            }
            let w = matmul(&mut self.ar, &cd, &transpose(&c));
            return Ok(Vector::new(&self.ar, o.parent, [w[2][1], w[0][2], w[1][0]]));
        }
        let child = (0..self.m.frames.len())
            .find(|&i| self.m.frames[i].orientation.as_ref().is_some_and(|x| std::ptr::eq(x, o)))
            .expect("orientation belongs to a frame");
        let (angles, axes) = self.angle_axes(FrameId(child as u32), o)?;
        let mut w = Vector::zero();
        for (a, e) in angles.iter().zip(&axes) {
            let rate = self.td.dt(&mut self.ar, *a);
            let comps = e.map(|x| self.ar.mul(rate, x));
            let part = Vector::new(&self.ar, o.parent, comps);
            w = w.add(&mut self.ar, &part);
        }
        Ok(w)
    }

    fn omega_of(&mut self, f: FrameId) -> Vector {
        if let Some(w) = &self.omega[f.index()] {
            return w.clone();
        }
        // Kept in the frame's own basis, built from the parent's: each level
        // reuses the one above, and its time derivative reuses the parent's.
        let w = match self.frames.parent(f) {
            None => Vector::zero(),
            Some(p) => {
                let wp = self.omega_of(p);
                let rel = self.omega_rel[f.index()].clone().unwrap_or_default();
                let sum = wp.add(&mut self.ar, &rel);
                let c = self.frames.express(&mut self.ar, &sum, f);
                Vector::new(&self.ar, f, c)
            }
        };
        self.omega[f.index()] = Some(w.clone());
        w
    }

    /// Angular velocity of `f` in N (with auxiliary speeds).
    pub fn omega(&mut self, f: FrameId) -> Vector {
        self.omega_of(f)
    }

    /// Time derivative of a vector in frame `f`: `Σ ċᵢ xᵢ + ω_X/F × (X, c)`.
    pub fn dt_vec(&mut self, v: &Vector, f: FrameId) -> Vector {
        let mut out = Vector::zero();
        let wf = self.omega_of(f);
        for (x, c) in v.terms.clone() {
            let dc = [self.td.dt(&mut self.ar, c[0]), self.td.dt(&mut self.ar, c[1]), self.td.dt(&mut self.ar, c[2])];
            let part = Vector::new(&self.ar, x, dc);
            out = out.add(&mut self.ar, &part);
            let wx = self.omega_of(x);
            let wxf = wx.sub(&mut self.ar, &wf);
            if !wxf.is_zero() {
                let term = Vector::new(&self.ar, x, c);
                let cr = self.frames.cross(&mut self.ar, &wxf, &term);
                out = out.add(&mut self.ar, &cr);
            }
        }
        out
    }

    fn edge_of(&mut self, p: PointId) -> Result<Vector, DeriveError> {
        if let Some(e) = &self.edge[p.index()] {
            return Ok(e.clone());
        }
        let v = match &self.m.points[p.index()].position {
            None => Vector::zero(),
            Some((_, e)) => self.vector(e)?,
        };
        self.edge[p.index()] = Some(v.clone());
        Ok(v)
    }

    fn parent_point(&self, p: PointId) -> Option<PointId> {
        self.m.points[p.index()].position.as_ref().map(|(q, _)| *q)
    }

    /// Position of `b` relative to `a`, summed along the point tree.
    pub fn position(&mut self, a: PointId, b: PointId) -> Result<Vector, DeriveError> {
        let path = |mut p: PointId, k: &Kin<'_>| {
            let mut v = vec![p];
            while let Some(q) = k.parent_point(p) {
                if v.len() > k.m.points.len() {
                    break;
                }
                v.push(q);
                p = q;
            }
            v
        };
        let pa = path(a, self);
        let pb = path(b, self);
        let common = pb.iter().find(|x| pa.contains(x)).copied();
        let mut out = Vector::zero();
        for &x in &pb {
            if Some(x) == common {
                break;
            }
            let e = self.edge_of(x)?;
            out = out.add(&mut self.ar, &e);
        }
        for &x in &pa {
            if Some(x) == common {
                break;
            }
            let e = self.edge_of(x)?;
            out = out.sub(&mut self.ar, &e);
        }
        Ok(out)
    }

    /// Velocity of `p` in N (with auxiliary speeds).
    pub fn velocity(&mut self, p: PointId) -> Result<Vector, DeriveError> {
        if let Some(v) = &self.vel[p.index()] {
            return Ok(v.clone());
        }
        // Kept in one basis per point (see `home_frame`), built from the
        // parent's velocity, so accelerations reuse the parent's too.
        let home = self.home_frame(p)?;
        let v = if let Some(given) = &self.m.points[p.index()].velocity {
            self.vector(given)?
        } else {
            match self.parent_point(p) {
                None => Vector::zero(),
                Some(q) => {
                    let vq = self.velocity(q)?;
                    let e = self.edge_of(p)?;
                    let de = self.dt_vec(&e, self.n);
                    vq.add(&mut self.ar, &de)
                }
            }
        };
        let c = self.frames.express(&mut self.ar, &v, home);
        let v = Vector::new(&self.ar, home, c);
        self.vel[p.index()] = Some(v.clone());
        Ok(v)
    }

    /// The basis a point's velocity is kept in: its body's frame for a mass
    /// centre, else the frame its position is written in, else its parent's.
    fn home_frame(&mut self, p: PointId) -> Result<FrameId, DeriveError> {
        if let Some(b) = self.m.points[p.index()].body {
            return Ok(self.m.bodies[b.index()].frame);
        }
        let e = self.edge_of(p)?;
        if let Some((f, _)) = e.terms.first() {
            return Ok(*f);
        }
        match self.parent_point(p) {
            Some(q) => self.home_frame(q),
            None => Ok(self.n),
        }
    }

    /// Acceleration of `p` in N (with speed rates as symbols).
    pub fn acceleration(&mut self, p: PointId) -> Result<Vector, DeriveError> {
        if let Some(v) = &self.acc[p.index()] {
            return Ok(v.clone());
        }
        let a = if let Some(given) = &self.m.points[p.index()].acceleration {
            self.vector(given)?
        } else {
            let v = self.velocity(p)?;
            self.dt_vec(&v, self.n)
        };
        self.acc[p.index()] = Some(a.clone());
        Ok(a)
    }

    /// A body's central inertia matrix in its frame.
    pub fn body_inertia(&mut self, b: BodyId) -> Result<Mat3, DeriveError> {
        let body = &self.m.bodies[b.index()];
        let i: Vec<ExprId> = body.inertia.iter().map(|x| self.scalar(x)).collect::<Result<_, _>>()?;
        Ok([[i[0], i[3], i[5]], [i[3], i[1], i[4]], [i[5], i[4], i[2]]])
    }

    /// `I · ω` for body `b` (in its frame) for an angular velocity `w`.
    pub fn inertia_dot(&mut self, b: BodyId, w: &Vector) -> Result<Vector, DeriveError> {
        let f = self.m.bodies[b.index()].frame;
        let i = self.body_inertia(b)?;
        let wb = self.frames.express(&mut self.ar, w, f);
        let x = matvec(&mut self.ar, &i, &wb);
        Ok(Vector::new(&self.ar, f, x))
    }

    fn guard(&self, what: &str) -> Result<(), DeriveError> {
        if self.ready {
            Ok(())
        } else {
            Err(DeriveError::Unsupported(format!(
                "{what} cannot be used in an orientation, a kinematic equation or a given angular velocity (they define it)"
            )))
        }
    }

    /// Lowers a scalar model expression.
    pub fn scalar(&mut self, e: &Expr) -> Result<ExprId, DeriveError> {
        Ok(match e {
            Expr::Num(v) => self.ar.num(*v),
            Expr::Time => self.ar.sym(Sym::Time),
            Expr::Const(c) => self.ar.sym(Sym::Const(c.0)),
            Expr::Coord(c) => self.ar.sym(Sym::Coord(c.0)),
            Expr::Speed(s) => self.ar.sym(Sym::Speed(s.0)),
            Expr::SpeedDot(s) => self.ar.sym(Sym::SpeedDot(s.0)),
            Expr::Input(i) => self.ar.sym(Sym::Input(i.0)),
            Expr::InputDot(i, k) => self.ar.sym(Sym::InputDot(i.0, *k)),
            Expr::Reaction(r) => self.ar.sym(Sym::Reaction(r.0)),
            Expr::ConstraintReaction { constraint, row } => {
                let first: usize = self.m.constraints[..*constraint as usize].iter().map(|c| c.residuals.len()).sum();
                self.ar.sym(Sym::Multiplier((first + *row as usize) as u32))
            }
            Expr::Scalar(s) => {
                if let Some(x) = self.scalars[s.index()] {
                    return Ok(x);
                }
                let x = self.scalar(&self.m.scalars[s.index()].expr)?;
                self.scalars[s.index()] = Some(x);
                x
            }
            Expr::Neg(x) => {
                let x = self.scalar(x)?;
                self.ar.neg(x)
            }
            Expr::Add(a, b) | Expr::Sub(a, b) | Expr::Mul(a, b) | Expr::Div(a, b) | Expr::Pow(a, b) => {
                let (x, y) = (self.scalar(a)?, self.scalar(b)?);
                match e {
                    Expr::Add(..) => self.ar.add(x, y),
                    Expr::Sub(..) => self.ar.sub(x, y),
                    Expr::Mul(..) => self.ar.mul(x, y),
                    Expr::Div(..) => self.ar.div(x, y),
                    _ => self.ar.pow(x, y),
                }
            }
            Expr::Call(f, xs) => {
                let args: Vec<ExprId> = xs.iter().map(|x| self.scalar(x)).collect::<Result<_, _>>()?;
                let f1 = match f {
                    Func::Sin => F1::Sin,
                    Func::Cos => F1::Cos,
                    Func::Tan => F1::Tan,
                    Func::Asin => F1::Asin,
                    Func::Acos => F1::Acos,
                    Func::Atan => F1::Atan,
                    Func::Sqrt => F1::Sqrt,
                    Func::Exp => F1::Exp,
                    Func::Log => F1::Log,
                    Func::Abs => F1::Abs,
                    Func::Sign => F1::Sign,
                    Func::Atan2 => return Ok(self.ar.atan2(args[0], args[1])),
                };
                self.ar.f1(f1, args[0])
            }
            Expr::Dt(x) => {
                let x = self.scalar(x)?;
                self.td.dt(&mut self.ar, x)
            }
            Expr::Dot(a, b) => {
                let (u, v) = (self.vector(a)?, self.vector(b)?);
                self.frames.dot(&mut self.ar, &u, &v)
            }
            Expr::Mag(a) => {
                let u = self.vector(a)?;
                let d = self.frames.dot(&mut self.ar, &u, &u);
                self.ar.sqrt(d)
            }
            Expr::DyadComponent(a, d, b) => {
                let (u, dd, v) = (self.vector(a)?, self.dyadic(d)?, self.vector(b)?);
                let dv = self.frames.dyadic_dot(&mut self.ar, &dd, &v);
                self.frames.dot(&mut self.ar, &u, &dv)
            }
            Expr::KineticEnergy => {
                self.guard("kinetic energy")?;
                self.kinetic_energy()?
            }
            Expr::PotentialEnergy => {
                self.guard("potential energy")?;
                self.potential_energy()?
            }
            Expr::Power => {
                self.guard("power")?;
                self.nonconservative_power()?
            }
            Expr::TotalMass(list) => {
                let mut parts = Vec::new();
                for r in list {
                    parts.push(self.mass_of(*r)?);
                }
                self.ar.sum(parts)
            }
            Expr::Principal(d, k) => {
                let d = self.dyadic(d)?;
                let m = d.m;
                self.ar.eig3(*k, [m[0][0], m[1][1], m[2][2], m[0][1], m[1][2], m[2][0]])
            }
        })
    }

    fn mass_of(&mut self, r: MassRef) -> Result<ExprId, DeriveError> {
        match r {
            MassRef::Body(b) => self.scalar(&self.m.bodies[b.index()].mass),
            MassRef::Particle(p) => match &self.m.points[p.index()].mass {
                Some(x) => self.scalar(x),
                None => Ok(self.ar.zero()),
            },
        }
    }

    fn mass_center(&self, r: MassRef) -> PointId {
        match r {
            MassRef::Body(b) => self.m.bodies[b.index()].mass_center,
            MassRef::Particle(p) => p,
        }
    }

    /// Lowers a vector model expression.
    pub fn vector(&mut self, e: &VecExpr) -> Result<Vector, DeriveError> {
        Ok(match e {
            VecExpr::Zero => Vector::zero(),
            VecExpr::Basis(f, k) => Vector::basis(&self.ar, *f, *k as usize),
            VecExpr::Named(v) => {
                if let Some(x) = &self.vectors[v.index()] {
                    return Ok(x.clone());
                }
                let x = self.vector(&self.m.vectors[v.index()].expr)?;
                self.vectors[v.index()] = Some(x.clone());
                x
            }
            VecExpr::Scale(s, v) => {
                let s = self.scalar(s)?;
                let v = self.vector(v)?;
                v.scale(&mut self.ar, s)
            }
            VecExpr::Add(a, b) => {
                let (u, v) = (self.vector(a)?, self.vector(b)?);
                u.add(&mut self.ar, &v)
            }
            VecExpr::Sub(a, b) => {
                let (u, v) = (self.vector(a)?, self.vector(b)?);
                u.sub(&mut self.ar, &v)
            }
            VecExpr::Neg(a) => {
                let u = self.vector(a)?;
                let m1 = self.ar.num(-1.0);
                u.scale(&mut self.ar, m1)
            }
            VecExpr::Cross(a, b) => {
                let (u, v) = (self.vector(a)?, self.vector(b)?);
                self.frames.cross(&mut self.ar, &u, &v)
            }
            VecExpr::Unit(a) => {
                let u = self.vector(a)?;
                let d = self.frames.dot(&mut self.ar, &u, &u);
                let inv = self.ar.sqrt(d);
                let inv = self.ar.powi(inv, -1);
                u.scale(&mut self.ar, inv)
            }
            VecExpr::Position(a, b) => self.position(*a, *b)?,
            VecExpr::Velocity(p, f) => {
                self.guard("a velocity")?;
                let v = self.velocity(*p)?;
                if *f == self.n {
                    v
                } else {
                    let r = self.position(self.m.origin, *p)?;
                    let wf = self.omega_of(*f);
                    let c = self.frames.cross(&mut self.ar, &wf, &r);
                    v.sub(&mut self.ar, &c)
                }
            }
            VecExpr::Acceleration(p, f) => {
                self.guard("an acceleration")?;
                if *f == self.n {
                    self.acceleration(*p)?
                } else {
                    let r = self.position(self.m.origin, *p)?;
                    let dr = self.dt_vec(&r, *f);
                    self.dt_vec(&dr, *f)
                }
            }
            VecExpr::AngularVelocity(a, b) => {
                self.guard("an angular velocity")?;
                let (wa, wb) = (self.omega_of(*a), self.omega_of(*b));
                wa.sub(&mut self.ar, &wb)
            }
            VecExpr::AngularAcceleration(a, b) => {
                self.guard("an angular acceleration")?;
                let (wa, wb) = (self.omega_of(*a), self.omega_of(*b));
                let rel = wa.sub(&mut self.ar, &wb);
                self.dt_vec(&rel, *b)
            }
            VecExpr::Dt(v, f) => {
                self.guard("a time derivative of a vector")?;
                let v = self.vector(v)?;
                self.dt_vec(&v, *f)
            }
            VecExpr::CenterOfMass(p, list) => {
                let mut total = Vec::new();
                let mut sum = Vector::zero();
                for &r in list {
                    let mass = self.mass_of(r)?;
                    total.push(mass);
                    let pos = self.position(*p, self.mass_center(r))?;
                    let part = pos.scale(&mut self.ar, mass);
                    sum = sum.add(&mut self.ar, &part);
                }
                let t = self.ar.sum(total);
                let inv = self.ar.powi(t, -1);
                sum.scale(&mut self.ar, inv)
            }
            VecExpr::DyadDot(d, v) => {
                let (d, v) = (self.dyadic(d)?, self.vector(v)?);
                self.frames.dyadic_dot(&mut self.ar, &d, &v)
            }
            VecExpr::DotDyad(v, d) => {
                let (d, v) = (self.dyadic(d)?, self.vector(v)?);
                let t = Dyadic { frame: d.frame, m: transpose(&d.m) };
                self.frames.dyadic_dot(&mut self.ar, &t, &v)
            }
        })
    }

    /// Lowers a dyadic model expression.
    pub fn dyadic(&mut self, e: &DyadExpr) -> Result<Dyadic, DeriveError> {
        Ok(match e {
            DyadExpr::Named(d) => {
                if let Some(x) = &self.dyadics[d.index()] {
                    return Ok(x.clone());
                }
                let x = self.dyadic(&self.m.dyadics[d.index()].expr)?;
                self.dyadics[d.index()] = Some(x.clone());
                x
            }
            DyadExpr::Inertia(p, list) => {
                let frame = list
                    .iter()
                    .find_map(|r| if let MassRef::Body(b) = r { Some(self.m.bodies[b.index()].frame) } else { None })
                    .unwrap_or(self.n);
                let z = self.ar.zero();
                let mut acc = Dyadic { frame, m: [[z; 3]; 3] };
                for &r in list {
                    if let MassRef::Body(b) = r {
                        let i = self.body_inertia(b)?;
                        let d = Dyadic { frame: self.m.bodies[b.index()].frame, m: i };
                        acc = self.frames.dyadic_add(&mut self.ar, &acc, &d);
                    }
                    // Parallel axes: m (|r|² U - r r), r from p to the mass centre.
                    let mass = self.mass_of(r)?;
                    let pos = self.position(*p, self.mass_center(r))?;
                    let x = self.frames.express(&mut self.ar, &pos, frame);
                    let r2 = dot3(&mut self.ar, &x, &x);
                    let mut m = [[z; 3]; 3];
                    for i in 0..3 {
                        for j in 0..3 {
                            let rr = self.ar.mul(x[i], x[j]);
                            let t = if i == j { self.ar.sub(r2, rr) } else { self.ar.neg(rr) };
                            m[i][j] = self.ar.mul(mass, t);
                        }
                    }
                    let d = Dyadic { frame, m };
                    acc = self.frames.dyadic_add(&mut self.ar, &acc, &d);
                }
                acc
            }
            DyadExpr::Outer(a, b) => {
                let (u, v) = (self.vector(a)?, self.vector(b)?);
                let frame = u.terms.first().map_or(self.n, |(f, _)| *f);
                let x = self.frames.express(&mut self.ar, &u, frame);
                let y = self.frames.express(&mut self.ar, &v, frame);
                let mut m = [[self.ar.zero(); 3]; 3];
                for i in 0..3 {
                    for j in 0..3 {
                        m[i][j] = self.ar.mul(x[i], y[j]);
                    }
                }
                Dyadic { frame, m }
            }
            DyadExpr::Scale(s, d) => {
                let s = self.scalar(s)?;
                let mut d = self.dyadic(d)?;
                for row in &mut d.m {
                    for x in row.iter_mut() {
                        *x = self.ar.mul(s, *x);
                    }
                }
                d
            }
            DyadExpr::Add(a, b) | DyadExpr::Sub(a, b) => {
                let x = self.dyadic(a)?;
                let mut y = self.dyadic(b)?;
                if matches!(e, DyadExpr::Sub(..)) {
                    for row in &mut y.m {
                        for v in row.iter_mut() {
                            *v = self.ar.neg(*v);
                        }
                    }
                }
                self.frames.dyadic_add(&mut self.ar, &x, &y)
            }
        })
    }

    /// `Σ ½ m v·v + ½ ω·I·ω` over bodies and particles (actual motion).
    pub fn kinetic_energy(&mut self) -> Result<ExprId, DeriveError> {
        let mut parts = Vec::new();
        for b in 0..self.m.bodies.len() {
            let bid = BodyId(b as u32);
            let body = &self.m.bodies[b];
            let mass = self.scalar(&body.mass)?;
            let v = self.velocity(body.mass_center)?;
            let vv = self.frames.dot(&mut self.ar, &v, &v);
            let t = self.ar.mul(mass, vv);
            parts.push(self.ar.scale(0.5, t));
            let w = self.omega_of(body.frame);
            let iw = self.inertia_dot(bid, &w)?;
            let wiw = self.frames.dot(&mut self.ar, &w, &iw);
            parts.push(self.ar.scale(0.5, wiw));
        }
        for p in 0..self.m.points.len() {
            if let Some(mass) = &self.m.points[p].mass {
                let mass = self.scalar(mass)?;
                let v = self.velocity(PointId(p as u32))?;
                let vv = self.frames.dot(&mut self.ar, &v, &v);
                let t = self.ar.mul(mass, vv);
                parts.push(self.ar.scale(0.5, t));
            }
        }
        let ke = self.ar.sum(parts);
        Ok(self.motion(ke))
    }

    /// The rate in N of a vector expression with every position
    /// differentiated as the velocity of its points (auxiliary speeds
    /// included), and every basis vector as turning with its frame: in the
    /// actual motion it is the plain time derivative; its partials with
    /// respect to the auxiliary speeds are the virtual motions a constraint
    /// between those points sees (a reaction exposed by auxiliary speeds, such
    /// as the grip force, then includes the constraint's force).
    pub fn kinematic_rate(&mut self, e: &VecExpr) -> Result<Vector, DeriveError> {
        Ok(match e {
            VecExpr::Zero => Vector::zero(),
            VecExpr::Basis(f, k) => {
                let w = self.omega_of(*f);
                let b = Vector::basis(&self.ar, *f, *k as usize);
                self.frames.cross(&mut self.ar, &w, &b)
            }
            VecExpr::Named(v) => self.kinematic_rate(&self.m.vectors[v.index()].expr)?,
            VecExpr::Scale(s, v) => {
                let x = self.scalar(s)?;
                let dx = self.td.dt(&mut self.ar, x);
                let vv = self.vector(v)?;
                let rv = self.kinematic_rate(v)?;
                let a = vv.scale(&mut self.ar, dx);
                let b = rv.scale(&mut self.ar, x);
                a.add(&mut self.ar, &b)
            }
            VecExpr::Add(a, b) | VecExpr::Sub(a, b) => {
                let (ra, rb) = (self.kinematic_rate(a)?, self.kinematic_rate(b)?);
                if matches!(e, VecExpr::Add(..)) { ra.add(&mut self.ar, &rb) } else { ra.sub(&mut self.ar, &rb) }
            }
            VecExpr::Neg(a) => {
                let r = self.kinematic_rate(a)?;
                let m1 = self.ar.num(-1.0);
                r.scale(&mut self.ar, m1)
            }
            VecExpr::Cross(a, b) => {
                let (va, vb) = (self.vector(a)?, self.vector(b)?);
                let (ra, rb) = (self.kinematic_rate(a)?, self.kinematic_rate(b)?);
                let x = self.frames.cross(&mut self.ar, &ra, &vb);
                let y = self.frames.cross(&mut self.ar, &va, &rb);
                x.add(&mut self.ar, &y)
            }
            VecExpr::Position(a, b) => {
                let (va, vb) = (self.velocity(*a)?, self.velocity(*b)?);
                vb.sub(&mut self.ar, &va)
            }
            other => {
                let v = self.vector(other)?;
                self.dt_vec(&v, self.n)
            }
        })
    }

    /// The time derivative of a scalar model expression with every vector in
    /// it differentiated kinematically ([`Kin::kinematic_rate`]): positions
    /// as point velocities, so the rate sees the auxiliary speeds of the
    /// points it involves. The derivative through the kinematic equations
    /// (`TimeDerivative::dt` of the lowered expression) cannot: auxiliary
    /// speeds are in no coordinate's rate. Parts without vectors, and dyadic
    /// components, are differentiated through the kinematic equations.
    pub fn kinematic_rate_scalar(&mut self, e: &Expr) -> Result<ExprId, DeriveError> {
        Ok(match e {
            Expr::Scalar(s) => {
                let m = self.m;
                self.kinematic_rate_scalar(&m.scalars[s.index()].expr)?
            }
            Expr::Neg(x) => {
                let d = self.kinematic_rate_scalar(x)?;
                self.ar.neg(d)
            }
            Expr::Add(a, b) | Expr::Sub(a, b) => {
                let (da, db) = (self.kinematic_rate_scalar(a)?, self.kinematic_rate_scalar(b)?);
                if matches!(e, Expr::Add(..)) { self.ar.add(da, db) } else { self.ar.sub(da, db) }
            }
            Expr::Mul(a, b) => {
                let (x, y) = (self.scalar(a)?, self.scalar(b)?);
                let (dx, dy) = (self.kinematic_rate_scalar(a)?, self.kinematic_rate_scalar(b)?);
                let (p, q) = (self.ar.mul(dx, y), self.ar.mul(x, dy));
                self.ar.add(p, q)
            }
            Expr::Div(a, b) => {
                // (x/y)' = (x' - (x/y) y') / y
                let (x, y) = (self.scalar(a)?, self.scalar(b)?);
                let (dx, dy) = (self.kinematic_rate_scalar(a)?, self.kinematic_rate_scalar(b)?);
                let q = self.ar.div(x, y);
                let qdy = self.ar.mul(q, dy);
                let num = self.ar.sub(dx, qdy);
                self.ar.div(num, y)
            }
            Expr::Pow(a, b) => {
                let (x, y) = (self.scalar(a)?, self.scalar(b)?);
                let (dx, dy) = (self.kinematic_rate_scalar(a)?, self.kinematic_rate_scalar(b)?);
                // (x^y)' = y x^(y-1) x' + x^y ln(x) y'
                let one = self.ar.one();
                let ym1 = self.ar.sub(y, one);
                let xp = self.ar.pow(x, ym1);
                let t = self.ar.mul(y, xp);
                let first = self.ar.mul(t, dx);
                if self.ar.is_zero(dy) {
                    first
                } else {
                    let xy = self.ar.pow(x, y);
                    let ln = self.ar.f1(F1::Log, x);
                    let s = self.ar.mul(xy, ln);
                    let second = self.ar.mul(s, dy);
                    self.ar.add(first, second)
                }
            }
            Expr::Call(Func::Atan2, xs) => {
                let (y, x) = (self.scalar(&xs[0])?, self.scalar(&xs[1])?);
                let (dy, dx) = (self.kinematic_rate_scalar(&xs[0])?, self.kinematic_rate_scalar(&xs[1])?);
                let (a, b) = (self.ar.mul(x, dy), self.ar.mul(y, dx));
                let num = self.ar.sub(a, b);
                let (x2, y2) = (self.ar.powi(x, 2), self.ar.powi(y, 2));
                let den = self.ar.add(x2, y2);
                self.ar.div(num, den)
            }
            Expr::Call(_, xs) if xs.len() == 1 => {
                let fx = self.scalar(e)?;
                let x = self.scalar(&xs[0])?;
                let dx = self.kinematic_rate_scalar(&xs[0])?;
                let f = match &self.ar.node(fx) {
                    crate::expr::Node::F1(f, _) => Some(*f),
                    _ => None,
                };
                match f {
                    Some(f) => {
                        let outer = self.ar.f1_derivative(f, x, fx);
                        self.ar.mul(outer, dx)
                    }
                    // Folded to a number or a simpler form: differentiate that.
                    None => self.td.dt(&mut self.ar, fx),
                }
            }
            Expr::Dot(a, b) => {
                let (u, v) = (self.vector(a)?, self.vector(b)?);
                let (du, dv) = (self.kinematic_rate(a)?, self.kinematic_rate(b)?);
                let p = self.frames.dot(&mut self.ar, &du, &v);
                let q = self.frames.dot(&mut self.ar, &u, &dv);
                self.ar.add(p, q)
            }
            Expr::Mag(a) => {
                // |u|' = u·u' / |u|
                let u = self.vector(a)?;
                let du = self.kinematic_rate(a)?;
                let d = self.frames.dot(&mut self.ar, &u, &du);
                let n = self.scalar(e)?;
                self.ar.div(d, n)
            }
            other => {
                let x = self.scalar(other)?;
                self.td.dt(&mut self.ar, x)
            }
        })
    }

    /// The generalized force of a joint limit on its coordinate, its spring
    /// energy and the power of its damping (actual motion): beyond a bound
    /// `b` by `δ = max(0, ±(q - b))`, force `∓k δ - c q' [δ > 0]`, energy
    /// `k δ²/2`, power `-c q'² [δ > 0]` (on the bound, `δ = 0`, the damper acts
    /// only when `q'` moves into the stop). The kinks (`max`, the step) are
    /// written with `abs` and `sign`, so the runtime restarts its integration
    /// where `q` crosses a bound (the bounds are in the auxiliary values).
    pub fn limit_terms(&mut self, l: &Limit) -> Result<(ExprId, ExprId, ExprId), DeriveError> {
        let q = self.ar.sym(Sym::Coord(l.coordinate.0));
        let qd = self.td.qdot[l.coordinate.index()];
        let qd = self.motion(qd);
        let k = self.scalar(&l.stiffness)?;
        let c = match &l.damping {
            Some(c) => Some(self.scalar(c)?),
            None => None,
        };
        let (mut force, mut energy, mut power) = (Vec::new(), Vec::new(), Vec::new());
        for (bound, side) in [(&l.upper, 1.0), (&l.lower, -1.0)] {
            let Some(b) = bound else { continue };
            let b = self.scalar(b)?;
            // Penetration beyond the bound, positive when engaged.
            let d = self.ar.sub(q, b);
            let d = self.ar.scale(side, d);
            let ad = self.ar.f1(F1::Abs, d);
            let sum = self.ar.add(d, ad);
            let pen = self.ar.scale(0.5, sum);
            // Engaged beyond the bound, and on it only when moving into the
            // stop: the runtime restarts exactly on a bound, and a damper half
            // on there (the `(1 + sign δ)/2` midpoint) would dissipate during
            // the first stage of a step that leaves the stop.
            let sg = self.ar.f1(F1::Sign, d);
            let beyond = self.positive_part_indicator(sg);
            let asg = self.ar.f1(F1::Abs, sg);
            let one = self.ar.one();
            let on_bound = self.ar.sub(one, asg);
            let rate = self.ar.scale(side, qd);
            let sv = self.ar.f1(F1::Sign, rate);
            let entering = self.positive_part_indicator(sv);
            let entering_on_bound = self.ar.mul(on_bound, entering);
            let engaged = self.ar.add(beyond, entering_on_bound);
            let kp = self.ar.mul(k, pen);
            force.push(self.ar.scale(-side, kp));
            let p2 = self.ar.powi(pen, 2);
            let e = self.ar.mul(k, p2);
            energy.push(self.ar.scale(0.5, e));
            if let Some(c) = c {
                let cq = self.ar.mul(c, qd);
                let f = self.ar.mul(cq, engaged);
                force.push(self.ar.neg(f));
                let p = self.ar.mul(f, qd);
                power.push(self.ar.neg(p));
            }
        }
        Ok((self.ar.sum(force), self.ar.sum(energy), self.ar.sum(power)))
    }

    /// `1` where `sign(x) > 0`, else `0` (also at `x = 0`), from `sign(x)`.
    fn positive_part_indicator(&mut self, sign: ExprId) -> ExprId {
        let a = self.ar.f1(F1::Abs, sign);
        let s = self.ar.add(sign, a);
        self.ar.scale(0.5, s)
    }

    /// Gravitational potential (relative to the origin) plus spring energy.
    pub fn potential_energy(&mut self) -> Result<ExprId, DeriveError> {
        let mut parts = Vec::new();
        if let Some(g) = &self.m.gravity {
            let g = self.vector(g)?;
            let mut masses: Vec<(ExprId, PointId)> = Vec::new();
            for b in &self.m.bodies {
                masses.push((self.scalar(&b.mass)?, b.mass_center));
            }
            for (i, p) in self.m.points.iter().enumerate() {
                if let Some(mass) = &p.mass {
                    masses.push((self.scalar(mass)?, PointId(i as u32)));
                }
            }
            for (mass, p) in masses {
                let r = self.position(self.m.origin, p)?;
                let gr = self.frames.dot(&mut self.ar, &g, &r);
                let t = self.ar.mul(mass, gr);
                parts.push(self.ar.neg(t));
            }
        }
        for load in &self.m.loads {
            match load {
                Load::JointSpring { frame, stiffness: Some(k), .. } => {
                    let Some(Orientation { rotation: Rotation::Simple { angle, .. }, .. }) = &self.m.frames[frame.index()].orientation else {
                        continue;
                    };
                    let (k, a) = (self.scalar(k)?, self.scalar(angle)?);
                    let a2 = self.ar.powi(a, 2);
                    let t = self.ar.mul(k, a2);
                    parts.push(self.ar.scale(0.5, t));
                }
                Load::PointSpring { a, b, stiffness: Some(k), free_length, .. } => {
                    let r = self.position(*a, *b)?;
                    let l2 = self.frames.dot(&mut self.ar, &r, &r);
                    let l = self.ar.sqrt(l2);
                    let l0 = self.scalar(free_length)?;
                    let d = self.ar.sub(l, l0);
                    let d2 = self.ar.powi(d, 2);
                    let k = self.scalar(k)?;
                    let t = self.ar.mul(k, d2);
                    parts.push(self.ar.scale(0.5, t));
                }
                _ => {}
            }
        }
        for l in &self.m.limits {
            let (_, e, _) = self.limit_terms(l)?;
            parts.push(e);
        }
        let pe = self.ar.sum(parts);
        Ok(self.motion(pe))
    }
}

impl Kin<'_> {
    /// Power of the loads that are not in the potential energy: forces and
    /// torques (action and reaction), dampers. Along a solution,
    /// `d(KE + PE)/dt` equals it (actual motion).
    pub fn nonconservative_power(&mut self) -> Result<ExprId, DeriveError> {
        let m = self.m;
        let mut parts = Vec::new();
        for load in &m.loads {
            match load {
                Load::Force { point, reaction, force } => {
                    let f = self.vector(force)?;
                    let mut v = self.velocity(*point)?;
                    if let Some(q) = reaction {
                        let vq = self.velocity(*q)?;
                        v = v.sub(&mut self.ar, &vq);
                    }
                    parts.push(self.frames.dot(&mut self.ar, &f, &v));
                }
                Load::Torque { frame, reaction, torque } => {
                    let t = self.vector(torque)?;
                    let mut w = self.omega_of(*frame);
                    if let Some(r) = reaction {
                        let wr = self.omega_of(*r);
                        w = w.sub(&mut self.ar, &wr);
                    }
                    parts.push(self.frames.dot(&mut self.ar, &t, &w));
                }
                Load::JointSpring { frame, damping: Some(c), .. } => {
                    let Some(Orientation { rotation: Rotation::Simple { angle, .. }, .. }) = &m.frames[frame.index()].orientation
                    else {
                        continue;
                    };
                    let a = self.scalar(angle)?;
                    let rate = self.td.dt(&mut self.ar, a);
                    let r2 = self.ar.powi(rate, 2);
                    let c = self.scalar(c)?;
                    let p = self.ar.mul(c, r2);
                    parts.push(self.ar.neg(p));
                }
                Load::PointSpring { a, b, damping: Some(c), .. } => {
                    let r = self.position(*a, *b)?;
                    let l2 = self.frames.dot(&mut self.ar, &r, &r);
                    let l = self.ar.sqrt(l2);
                    let rate = self.td.dt(&mut self.ar, l);
                    let r2 = self.ar.powi(rate, 2);
                    let c = self.scalar(c)?;
                    let p = self.ar.mul(c, r2);
                    parts.push(self.ar.neg(p));
                }
                _ => {}
            }
        }
        for l in &m.limits {
            let (_, _, p) = self.limit_terms(l)?;
            parts.push(p);
        }
        let p = self.ar.sum(parts);
        Ok(self.motion(p))
    }
}

/// `a · b` of component triples.
pub fn dot3(ar: &mut Arena, a: &[ExprId; 3], b: &[ExprId; 3]) -> ExprId {
    let p: Vec<ExprId> = (0..3).map(|k| ar.mul(a[k], b[k])).collect();
    ar.sum(p)
}
