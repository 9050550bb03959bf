//! Kane's equations of the free system (every lock released).
//!
//! With generalized speeds `u` (real) and `w` (auxiliary, zero in the motion),
//! each body's mass-centre velocity and angular velocity are linear in the
//! speeds, `v = Σ vᵣ uᵣ + …`, `ω = Σ ωᵣ uᵣ + …`. Kane's equations are
//!
//! ```text
//! Fᵣ + Fᵣ* = 0,   Fᵣ = Σ F·vᵣ + T·ωᵣ,   Fᵣ* = Σ -m a·vᵣ - (I·α + ω×I·ω)·ωᵣ
//! ```
//!
//! for every speed. Because `a = Σ vₛ u̇ₛ + a|u̇=0`, the real-speed equations
//! are `M u̇ = f` with the symmetric mass matrix `Mᵣₛ = Σ m vᵣ·vₛ + ωᵣ·I·ωₛ`
//! and `f = Fᵣ + Fᵣ*|u̇=0`. The auxiliary-speed equations, with `u̇` known,
//! are linear in the reactions and give them (Autolev's `KANE(...)`).

use crate::error::DeriveError;
use crate::expr::{ExprId, Sym};
use crate::kin::{Kin, dot3};
use crate::vector::{Vector, cross3, matvec};
use model_dsl::model::*;

/// The free system's equations, in the actual motion (auxiliary speeds zero).
#[derive(Debug)]
pub struct FreeEquations {
    /// Model indices of the real speeds, in state order.
    pub real: Vec<u32>,
    /// Model indices of the auxiliary speeds.
    pub aux: Vec<u32>,
    /// `q̇` per coordinate.
    pub qdot: Vec<ExprId>,
    /// Symmetric mass matrix over the real speeds (full, row-major).
    pub mass: Vec<Vec<ExprId>>,
    /// Forcing over the real speeds.
    pub forcing: Vec<ExprId>,
    /// `∂(F_a)/∂ρ_k` per auxiliary speed `a` and reaction `k`.
    pub reaction_matrix: Vec<Vec<ExprId>>,
    /// `(F_a + F_a*)` at zero reactions (contains the real `u̇`).
    pub reaction_rest: Vec<ExprId>,
}

/// Per-body kinematic data, every vector expressed once in one basis so that
/// the many dot products of Kane's method are three products each.
struct Moving {
    /// The basis (the body's frame, or N for a particle).
    frame: FrameId,
    mass: ExprId,
    /// Partial velocities per speed (all speeds, model order).
    v_r: Vec<[ExprId; 3]>,
    /// Inertia force `-m a`.
    force: [ExprId; 3],
    /// Body only: partial angular velocities, `I·ωₛ`, inertia torque.
    rot: Option<(Vec<[ExprId; 3]>, Vec<[ExprId; 3]>, [ExprId; 3])>,
}

/// Derives the free system's equations.
pub fn free_equations(k: &mut Kin<'_>) -> Result<FreeEquations, DeriveError> {
    let m = k.m;
    let ns = m.speeds.len();
    let real: Vec<u32> = (0..ns as u32).filter(|&i| !m.speeds[i as usize].auxiliary).collect();
    let aux: Vec<u32> = (0..ns as u32).filter(|&i| m.speeds[i as usize].auxiliary).collect();
    let qdot: Vec<ExprId> = k.td.qdot.clone().into_iter().map(|q| k.motion(q)).collect();
    let n = k.n;

    // Bodies and particles.
    let mut moving: Vec<Moving> = Vec::new();
    let mut cm_of: Vec<Option<usize>> = vec![None; m.points.len()];
    for b in 0..m.bodies.len() {
        crate::progress::report("Kane's equations: kinematics of body", b, m.bodies.len(), k.ar.len());
        k.ar.check_size()?;
        let body = &m.bodies[b];
        let f = body.frame;
        let mass = k.scalar(&body.mass)?;
        let v = k.velocity(body.mass_center)?;
        let w = k.omega(f);
        let v_r = { let ps = partials(k, &v, &body.name)?; express_all(k, &ps, f) };
        let w_r = { let ps = partials(k, &w, &body.name)?; express_all(k, &ps, f) };
        let v0 = k.motion_vec(&v);
        let w0 = k.motion_vec(&w);
        let a = k.dt_vec(&v0, n);
        let a = k.motion_vec(&a);
        let alpha = k.dt_vec(&w0, n);
        let alpha = k.motion_vec(&alpha);
        let a = k.frames.express(&mut k.ar, &a, f);
        let alpha = k.frames.express(&mut k.ar, &alpha, f);
        let w0 = k.frames.express(&mut k.ar, &w0, f);
        let neg_m = k.ar.neg(mass);
        let force = a.map(|x| k.ar.mul(neg_m, x));
        let inertia = k.body_inertia(BodyId(b as u32))?;
        let ia = matvec(&mut k.ar, &inertia, &alpha);
        let iw = matvec(&mut k.ar, &inertia, &w0);
        let gyro = cross3(&mut k.ar, &w0, &iw);
        let torque: [ExprId; 3] = std::array::from_fn(|i| {
            let t = k.ar.add(ia[i], gyro[i]);
            k.ar.neg(t)
        });
        let iw_s: Vec<[ExprId; 3]> = w_r.iter().map(|ws| matvec(&mut k.ar, &inertia, ws)).collect();
        cm_of[body.mass_center.index()] = Some(moving.len());
        moving.push(Moving { frame: f, mass, v_r, force, rot: Some((w_r, iw_s, torque)) });
    }
    for p in 0..m.points.len() {
        if let Some(mass) = &m.points[p].mass {
            let mass = k.scalar(mass)?;
            let v = k.velocity(PointId(p as u32))?;
            let v_r = { let ps = partials(k, &v, &m.points[p].name)?; express_all(k, &ps, n) };
            let v0 = k.motion_vec(&v);
            let a = k.dt_vec(&v0, n);
            let a = k.motion_vec(&a);
            let a = k.frames.express(&mut k.ar, &a, n);
            let neg_m = k.ar.neg(mass);
            let force = a.map(|x| k.ar.mul(neg_m, x));
            cm_of[p] = Some(moving.len());
            moving.push(Moving { frame: n, mass, v_r, force, rot: None });
        }
    }

    // Active forces: resultants per point and per frame, then one dot each,
    // in the basis the point's partial velocities are already in.
    let (point_forces, frame_torques) = resultant_loads(k)?;
    // Collected first and summed once, so that equal and opposite terms
    // (action and reaction) meet in one sum and cancel.
    let mut active_parts: Vec<Vec<ExprId>> = vec![Vec::new(); ns];
    for (p, f) in point_forces.iter().enumerate() {
        if f.is_zero() {
            continue;
        }
        let (frame, vp) = match cm_of[p] {
            Some(i) => (moving[i].frame, moving[i].v_r.clone()),
            None => {
                let frame = f.terms[0].0;
                let v = k.velocity(PointId(p as u32))?;
                (frame, { let ps = partials(k, &v, &m.points[p].name)?; express_all(k, &ps, frame) })
            }
        };
        let fx = k.frames.express(&mut k.ar, f, frame);
        for r in 0..ns {
            let d = dot3(&mut k.ar, &fx, &vp[r]);
            active_parts[r].push(d);
        }
    }
    for (x, t) in frame_torques.iter().enumerate() {
        if t.is_zero() {
            continue;
        }
        let frame = t.terms[0].0;
        let w = k.omega(FrameId(x as u32));
        let wp = { let ps = partials(k, &w, &m.frames[x].name)?; express_all(k, &ps, frame) };
        let tx = k.frames.express(&mut k.ar, t, frame);
        for r in 0..ns {
            let d = dot3(&mut k.ar, &tx, &wp[r]);
            active_parts[r].push(d);
        }
    }
    // Joint limits act on their coordinate: F_r += f ∂q̇/∂u_r.
    for l in &m.limits {
        let (f, _, _) = k.limit_terms(l)?;
        let qd = k.td.qdot[l.coordinate.index()];
        for (r, parts) in active_parts.iter_mut().enumerate() {
            let d = k.ar.diff(qd, Sym::Speed(r as u32));
            if !k.ar.is_zero(d) {
                parts.push(k.ar.mul(f, d));
            }
        }
    }
    let generalized_active: Vec<ExprId> = active_parts.into_iter().map(|p| k.ar.sum(p)).collect();

    // Generalized inertia forces and the mass matrix.
    let mut inertia_parts: Vec<Vec<ExprId>> = vec![Vec::new(); ns];
    for mv in &moving {
        for r in 0..ns {
            let d = dot3(&mut k.ar, &mv.force, &mv.v_r[r]);
            inertia_parts[r].push(d);
            if let Some((w_r, _, torque)) = &mv.rot {
                let e = dot3(&mut k.ar, torque, &w_r[r]);
                inertia_parts[r].push(e);
            }
        }
    }
    let inertia_force: Vec<ExprId> = inertia_parts.into_iter().map(|p| k.ar.sum(p)).collect();
    let nr = real.len();
    let mut mass = vec![vec![k.ar.zero(); nr]; nr];
    for i in 0..nr {
        crate::progress::report("Kane's equations: mass-matrix row", i, nr, k.ar.len());
        k.ar.check_size()?;
        for j in i..nr {
            let (r, s) = (real[i] as usize, real[j] as usize);
            let mut parts = Vec::new();
            for mv in &moving {
                let vv = dot3(&mut k.ar, &mv.v_r[r], &mv.v_r[s]);
                parts.push(k.ar.mul(mv.mass, vv));
                if let Some((w_r, iw_s, _)) = &mv.rot {
                    parts.push(dot3(&mut k.ar, &w_r[r], &iw_s[s]));
                }
            }
            let x = k.ar.sum(parts);
            mass[i][j] = x;
            mass[j][i] = x;
        }
    }
    // f = Fᵣ + Fᵣ*|u̇ = 0 for the real speeds (`motion` has already set the
    // auxiliary speeds and their rates to zero).
    let zero = k.ar.zero();
    let no_rates = move |s: Sym| match s {
        Sym::SpeedDot(_) => Some(zero),
        _ => None,
    };
    let mut memo = Default::default();
    let mut forcing = Vec::with_capacity(nr);
    for &r in &real {
        let fa = k.motion(generalized_active[r as usize]);
        let fi = k.motion(inertia_force[r as usize]);
        let fi0 = k.ar.subs(fi, &no_rates, &mut memo);
        forcing.push(k.ar.add(fa, fi0));
    }
    // Reactions must not act on the real motion: the forcing is linear in
    // them with zero coefficients, so setting them to zero is exact and
    // removes terms that cancel only numerically.
    for (ri, reaction) in m.reactions.iter().enumerate() {
        for &f in &forcing {
            let d = k.ar.diff(f, Sym::Reaction(ri as u32));
            if !k.ar.is_zero(d) {
                return Err(DeriveError::ReactionDoesWork { reaction: reaction.name.clone() });
            }
        }
    }
    let zero = k.ar.zero();
    let drop_reactions = |s: Sym| match s {
        Sym::Reaction(_) => Some(zero),
        _ => None,
    };
    let mut memo_r = Default::default();
    let forcing: Vec<ExprId> = forcing.into_iter().map(|f| k.ar.subs(f, &drop_reactions, &mut memo_r)).collect();
    // Auxiliary equations: R ρ + g = 0.
    let mut reaction_matrix = Vec::with_capacity(aux.len());
    let mut reaction_rest = Vec::with_capacity(aux.len());
    let zero = k.ar.zero();
    let no_reactions = |s: Sym| match s {
        Sym::Reaction(_) => Some(zero),
        _ => None,
    };
    let mut memo2 = Default::default();
    for &a in &aux {
        let fa = k.motion(generalized_active[a as usize]);
        let fi = k.motion(inertia_force[a as usize]);
        let total = k.ar.add(fa, fi);
        let row: Vec<ExprId> = (0..m.reactions.len()).map(|ri| k.ar.diff(total, Sym::Reaction(ri as u32))).collect();
        reaction_matrix.push(row);
        reaction_rest.push(k.ar.subs(total, &no_reactions, &mut memo2));
    }
    Ok(FreeEquations { real, aux, qdot, mass, forcing, reaction_matrix, reaction_rest })
}

/// Each vector's components in `frame`.
fn express_all(k: &mut Kin<'_>, vs: &[Vector], frame: FrameId) -> Vec<[ExprId; 3]> {
    vs.iter().map(|v| k.frames.express(&mut k.ar, v, frame)).collect()
}

/// Partial (angular) velocities with respect to every speed, checked to be
/// independent of the speeds (linearity).
fn partials(k: &mut Kin<'_>, v: &Vector, what: &str) -> Result<Vec<Vector>, DeriveError> {
    let ns = k.m.speeds.len();
    let mut out = Vec::with_capacity(ns);
    for r in 0..ns {
        let p = v.map(&mut k.ar, |ar, c| ar.diff(c, Sym::Speed(r as u32)));
        for (_, c) in &p.terms {
            for &x in c {
                for s in 0..ns {
                    if k.ar.may_depend(x, Sym::Speed(s as u32)) {
                        let d = k.ar.diff(x, Sym::Speed(s as u32));
                        if !k.ar.is_zero(d) {
                            return Err(DeriveError::NonlinearVelocity {
                                what: what.to_string(),
                                speed: k.m.speeds[s].name.clone(),
                            });
                        }
                    }
                }
            }
        }
        out.push(p);
    }
    Ok(out)
}

/// Resultant applied force per point and torque per frame (actual motion).
fn resultant_loads(k: &mut Kin<'_>) -> Result<(Vec<Vector>, Vec<Vector>), DeriveError> {
    let m = k.m;
    let mut forces = vec![Vector::zero(); m.points.len()];
    let mut torques = vec![Vector::zero(); m.frames.len()];
    let add_force = |k: &mut Kin<'_>, p: PointId, f: &Vector, forces: &mut Vec<Vector>| {
        forces[p.index()] = forces[p.index()].add(&mut k.ar, f);
    };
    if let Some(g) = &m.gravity {
        let g = k.vector(g)?;
        let g = k.motion_vec(&g);
        for b in &m.bodies {
            let mass = k.scalar(&b.mass)?;
            let f = g.scale(&mut k.ar, mass);
            add_force(k, b.mass_center, &f, &mut forces);
        }
        for (i, p) in m.points.iter().enumerate() {
            if let Some(mass) = &p.mass {
                let mass = k.scalar(mass)?;
                let f = g.scale(&mut k.ar, mass);
                add_force(k, PointId(i as u32), &f, &mut forces);
            }
        }
    }
    let m1 = k.ar.num(-1.0);
    for load in &m.loads {
        match load {
            Load::Force { point, reaction, force } => {
                let f = k.vector(force)?;
                let f = k.motion_vec(&f);
                add_force(k, *point, &f, &mut forces);
                if let Some(q) = reaction {
                    let nf = f.scale(&mut k.ar, m1);
                    add_force(k, *q, &nf, &mut forces);
                }
            }
            Load::Torque { frame, reaction, torque } => {
                let t = k.vector(torque)?;
                let t = k.motion_vec(&t);
                torques[frame.index()] = torques[frame.index()].add(&mut k.ar, &t);
                if let Some(r) = reaction {
                    let nt = t.scale(&mut k.ar, m1);
                    torques[r.index()] = torques[r.index()].add(&mut k.ar, &nt);
                }
            }
            Load::JointSpring { frame, stiffness, damping } => {
                let Some(Orientation { parent, rotation: Rotation::Simple { axis, angle, .. } }) = &m.frames[frame.index()].orientation
                else {
                    return Err(DeriveError::Unsupported("a joint spring needs a simple rotation".into()));
                };
                let theta = k.scalar(angle)?;
                let mut tau = k.ar.zero();
                if let Some(s) = stiffness {
                    let s = k.scalar(s)?;
                    let t = k.ar.mul(s, theta);
                    tau = k.ar.sub(tau, t);
                }
                if let Some(c) = damping {
                    let c = k.scalar(c)?;
                    let rate = k.td.dt(&mut k.ar, theta);
                    let rate = k.motion(rate);
                    let t = k.ar.mul(c, rate);
                    tau = k.ar.sub(tau, t);
                }
                let n = [k.scalar(&axis[0])?, k.scalar(&axis[1])?, k.scalar(&axis[2])?];
                let comps = n.map(|x| k.ar.mul(tau, x));
                let t = Vector::new(&k.ar, *parent, comps);
                torques[frame.index()] = torques[frame.index()].add(&mut k.ar, &t);
                let nt = t.scale(&mut k.ar, m1);
                torques[parent.index()] = torques[parent.index()].add(&mut k.ar, &nt);
            }
            Load::PointSpring { a, b, stiffness, free_length, damping } => {
                let r = k.position(*a, *b)?;
                let rb = k.frames.express(&mut k.ar, &r, k.n);
                let l2 = dot3(&mut k.ar, &rb, &rb);
                let l = k.ar.sqrt(l2);
                let mut f = k.ar.zero();
                if let Some(s) = stiffness {
                    let s = k.scalar(s)?;
                    let l0 = k.scalar(free_length)?;
                    let d = k.ar.sub(l, l0);
                    f = k.ar.mul(s, d);
                }
                if let Some(c) = damping {
                    let c = k.scalar(c)?;
                    let va = k.velocity(*a)?;
                    let vb = k.velocity(*b)?;
                    let rel = vb.sub(&mut k.ar, &va);
                    let rel = k.motion_vec(&rel);
                    let rr = k.frames.dot(&mut k.ar, &r, &rel);
                    let rate = k.ar.div(rr, l);
                    let t = k.ar.mul(c, rate);
                    f = k.ar.add(f, t);
                }
                // Tension f pulls b towards a.
                let fl = k.ar.div(f, l);
                let on_b = r.scale(&mut k.ar, fl);
                let on_b = on_b.scale(&mut k.ar, m1);
                let on_b = k.motion_vec(&on_b);
                add_force(k, *b, &on_b, &mut forces);
                let on_a = on_b.scale(&mut k.ar, m1);
                add_force(k, *a, &on_a, &mut forces);
            }
        }
    }
    Ok((forces, torques))
}
