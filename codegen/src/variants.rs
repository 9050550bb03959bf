//! Equations of each constraint variant.
//!
//! A variant holds some locks `u_d = Σ cₖ uₖ`, each kept by a specified input
//! `τ` (a joint torque applied as the model applies it, reaction included).
//! With the dependent speeds eliminated (replaced by their values, so the
//! equations are those of the independent speeds) the free system reads
//!
//! ```text
//! M u̇ = f₀ + B τ + Gᵀ λ,     A u̇ = c
//! ```
//!
//! where the columns of `B` are the generalized forces of the holding inputs
//! (`∂f/∂τ`), the rows of `A` are the locks and the workless constraints, and
//! `λ` are the constraints' multipliers. Then `u̇ = M⁻¹f₀ + M⁻¹[B Gᵀ] μ` with
//! `(A M⁻¹ [B Gᵀ]) μ = c - A M⁻¹ f₀`: one Cholesky factorization of the SPD
//! mass matrix and a small QR solve. The holding torques `τ` fed back into the
//! free system give the same accelerations and satisfy the locks: that is the
//! definition, not an approximation.

use crate::error::DeriveError;
use crate::expr::{ExprId, Sym};
use crate::kane::FreeEquations;
use crate::kin::Kin;
use crate::program::{Builder, Program};
use model_dsl::model::*;
use rustc_hash::FxHashMap;

/// One variant's program and the layout of its outputs.
#[derive(Clone, Debug)]
pub struct VariantProgram {
    /// Variant name.
    pub name: String,
    /// `[q̇ (all coordinates), u̇ (real speeds), holding torques]`, then
    /// `[reactions, outputs]`.
    pub program: Program,
    /// How many outputs the right-hand side needs (the first group).
    pub rhs_len: usize,
    /// Inputs held (their values are unknowns here), in lock order.
    pub held: Vec<u32>,
}

/// Builds the program of each variant.
pub fn variant_programs(k: &mut Kin<'_>, free: &FreeEquations, outputs: &[ExprId]) -> Result<Vec<VariantProgram>, DeriveError> {
    let m = k.m;
    let aux_rows = constraint_aux_rows(k, free)?;
    let mut out = Vec::with_capacity(m.variants.len());
    for v in &m.variants {
        out.push(variant_program(k, free, outputs, &aux_rows, v)?);
    }
    Ok(out)
}

/// Per constraint row, its partial velocity with respect to each auxiliary
/// speed (actual motion): how the constraint's force enters the equations
/// of the auxiliary speeds, and so the reactions they expose. A vector
/// constraint is differentiated kinematically ([`Kin::kinematic_rate`]), so
/// a point joined by it that moves with an auxiliary speed (the club's grip
/// point, with the grip's slip speeds) sees its force; so is a scalar one
/// ([`Kin::kinematic_rate_scalar`]), through the vectors it is written with
/// (`dot(P_GROUNDPIN_C>, N1>)` moves with C's auxiliary speeds).
fn constraint_aux_rows(k: &mut Kin<'_>, free: &FreeEquations) -> Result<Vec<Vec<ExprId>>, DeriveError> {
    let m = k.m;
    let mut rows = Vec::new();
    for c in &m.constraints {
        for (ri, r) in c.residuals.iter().enumerate() {
            let rate = match (&c.vector, c.kind) {
                (_, ConstraintKind::Motion) => k.scalar(r)?,
                (Some((diff, frame)), ConstraintKind::Configuration) => {
                    // d/dt (d · fₖ) = ḋ · fₖ + d · (ω_F × fₖ).
                    let d = k.vector(diff)?;
                    let dd = k.kinematic_rate(diff)?;
                    let basis = VecExpr::Basis(*frame, ri as u8);
                    let f = k.vector(&basis)?;
                    let df = k.kinematic_rate(&basis)?;
                    let a = k.frames.dot(&mut k.ar, &dd, &f);
                    let b = k.frames.dot(&mut k.ar, &d, &df);
                    k.ar.add(a, b)
                }
                (None, ConstraintKind::Configuration) => k.kinematic_rate_scalar(r)?,
            };
            let mut row = Vec::with_capacity(free.aux.len());
            for &a in &free.aux {
                let d = k.ar.diff(rate, Sym::Speed(a));
                row.push(k.motion(d));
            }
            rows.push(row);
        }
    }
    Ok(rows)
}

fn variant_program(
    k: &mut Kin<'_>,
    free: &FreeEquations,
    outputs: &[ExprId],
    con_aux: &[Vec<ExprId>],
    v: &Variant,
) -> Result<VariantProgram, DeriveError> {
    let m = k.m;
    let n = free.real.len();
    let state_of = |speed: u32| free.real.iter().position(|&r| r == speed).expect("a real speed");
    // Dependent speeds and their rates, eliminated.
    let mut sigma: FxHashMap<Sym, ExprId> = FxHashMap::default();
    let mut lock_rows: Vec<Vec<ExprId>> = Vec::new();
    let mut held: Vec<u32> = Vec::new();
    for &lid in &v.locks {
        let lock = &m.locks[lid.index()];
        let value = k.scalar(&lock.value)?;
        let rate = k.td.dt(&mut k.ar, value);
        sigma.insert(Sym::Speed(lock.speed.0), value);
        sigma.insert(Sym::SpeedDot(lock.speed.0), rate);
        // Row: e_d - Σ cₖ eₖ.
        let mut row = vec![k.ar.zero(); n];
        row[state_of(lock.speed.0)] = k.ar.one();
        for j in 0..n {
            let c = k.ar.diff(value, Sym::Speed(free.real[j]));
            row[j] = k.ar.sub(row[j], c);
        }
        lock_rows.push(row);
        held.push(lock.held_by.0);
    }
    let zero = k.ar.zero();
    let held_set = held.clone();
    let sub_sigma = |k: &mut Kin<'_>, e: ExprId, memo: &mut FxHashMap<ExprId, ExprId>| {
        let map = |s: Sym| sigma.get(&s).copied();
        k.ar.subs(e, &map, memo)
    };
    let mut memo = FxHashMap::default();
    let qdot: Vec<ExprId> = free.qdot.iter().map(|&q| sub_sigma(k, q, &mut memo)).collect();
    let forcing: Vec<ExprId> = free.forcing.iter().map(|&f| sub_sigma(k, f, &mut memo)).collect();
    // Holding columns and the forcing without them.
    let mut b_cols: Vec<Vec<ExprId>> = Vec::new();
    for (li, &h) in held.iter().enumerate() {
        let col: Vec<ExprId> = forcing.iter().map(|&f| k.ar.diff(f, Sym::Input(h))).collect();
        for &c in &col {
            if k.ar.may_depend(c, Sym::Input(h)) && { let d = k.ar.diff(c, Sym::Input(h)); !k.ar.is_zero(d) } {
                return Err(DeriveError::Unsupported(format!(
                    "the equations are not linear in holding input `{}`",
                    m.inputs[h as usize].name
                )));
            }
        }
        // The input must act along its lock.
        let row = &lock_rows[li];
        let mut parts = Vec::new();
        for j in 0..n {
            let p = k.ar.mul(row[j], col[j]);
            parts.push(p);
        }
        let along = k.ar.sum(parts);
        if col.iter().all(|&c| k.ar.is_zero(c)) || k.ar.is_zero(along) && col.iter().zip(row).all(|(&c, &r)| k.ar.is_zero(c) || k.ar.is_zero(r)) {
            return Err(DeriveError::InactiveLock {
                lock: m.locks[v.locks[li].index()].name.clone(),
                input: m.inputs[h as usize].name.clone(),
                variant: v.name.clone(),
            });
        }
        b_cols.push(col);
    }
    let no_hold = |s: Sym| match s {
        Sym::Input(i) if held_set.contains(&i) => Some(zero),
        _ => None,
    };
    let mut memo0 = FxHashMap::default();
    let f0: Vec<ExprId> = forcing.iter().map(|&f| k.ar.subs(f, &no_hold, &mut memo0)).collect();
    // Workless constraints: rows ∂g/∂u, right side -dg/dt|u̇=0, both with
    // the dependent speeds eliminated (the constraint as the variant's
    // independent speeds see it); and the constraint's generalized force
    // `λ ∂g/∂u` over every speed, dependent ones included — the force the
    // closure really applies, which the holding torques then balance. (With
    // the eliminated rows instead, the part of that force along a lock would
    // vanish and the holding torques would come out wrong.)
    let mut con_rows: Vec<Vec<ExprId>> = Vec::new();
    let mut con_force: Vec<Vec<ExprId>> = Vec::new();
    let mut con_rhs: Vec<ExprId> = Vec::new();
    for c in &m.constraints {
        for r in &c.residuals {
            let g0 = k.scalar(r)?;
            let g = match c.kind {
                ConstraintKind::Configuration => k.td.dt(&mut k.ar, g0),
                ConstraintKind::Motion => g0,
            };
            let g = k.motion(g);
            let force: Vec<ExprId> = free.real.iter().map(|&s| k.ar.diff(g, Sym::Speed(s))).collect();
            let g = sub_sigma(k, g, &mut memo);
            let row: Vec<ExprId> = free.real.iter().map(|&s| k.ar.diff(g, Sym::Speed(s))).collect();
            for &x in &row {
                for &s in &free.real {
                    if k.ar.may_depend(x, Sym::Speed(s)) && { let d = k.ar.diff(x, Sym::Speed(s)); !k.ar.is_zero(d) } {
                        return Err(DeriveError::NonlinearConstraint { constraint: c.name.clone() });
                    }
                }
            }
            let gd = k.td.dt(&mut k.ar, g);
            let gd = sub_sigma(k, gd, &mut memo);
            let zero = k.ar.zero();
            let real = free.real.clone();
            let no_rates = |s: Sym| match s {
                Sym::SpeedDot(i) if real.contains(&i) => Some(zero),
                _ => None,
            };
            let mut mm = FxHashMap::default();
            let rest = k.ar.subs(gd, &no_rates, &mut mm);
            con_rows.push(row);
            con_force.push(force.into_iter().map(|f| sub_sigma(k, f, &mut memo)).collect());
            con_rhs.push(k.ar.neg(rest));
        }
    }

    // The program.
    let mut b = Builder::new(&mut k.ar, Vec::new());
    let mut mass = free.mass.clone();
    for i in 0..n {
        for j in 0..=i {
            let x = b.bind(mass[i][j]);
            mass[i][j] = x;
            mass[j][i] = x;
        }
    }
    let f0: Vec<ExprId> = f0.into_iter().map(|f| b.bind(f)).collect();
    let (l, inv) = b.cholesky(&mass);
    let y0 = b.cholesky_solve(&l, &inv, &f0);
    // G = [B, Aᶜᵀ], A = [A_lock; A_con].
    let mut g_cols: Vec<Vec<ExprId>> = b_cols.iter().map(|c| c.iter().map(|&x| b.bind(x)).collect()).collect();
    g_cols.extend(con_force.iter().map(|c| c.iter().map(|&x| b.bind(x)).collect::<Vec<_>>()));
    let rows: Vec<Vec<ExprId>> = lock_rows.iter().chain(&con_rows).cloned().collect();
    let rhs_c: Vec<ExprId> = lock_rows.iter().map(|_| b.ar.zero()).chain(con_rhs.iter().copied()).collect();
    let mut udot = y0.clone();
    let mut mu: Vec<ExprId> = Vec::new();
    if !rows.is_empty() {
        let ys: Vec<Vec<ExprId>> = g_cols.iter().map(|g| b.cholesky_solve(&l, &inv, g)).collect();
        let mm = rows.len();
        let mut s = vec![vec![b.ar.zero(); mm]; mm];
        let mut r = vec![b.ar.zero(); mm];
        for i in 0..mm {
            for j in 0..mm {
                let x = b.dot_pub(&rows[i], &ys[j]);
                s[i][j] = b.bind(x);
            }
            let ay = b.dot_pub(&rows[i], &y0);
            let x = b.ar.sub(rhs_c[i], ay);
            r[i] = b.bind(x);
        }
        let sol = b.qr_solve(&s, &[r]);
        mu = sol.into_iter().next().expect("one right-hand side");
        for i in 0..n {
            let mut parts = vec![udot[i]];
            for (j, y) in ys.iter().enumerate() {
                parts.push(b.ar.mul(y[i], mu[j]));
            }
            let x = b.ar.sum(parts);
            udot[i] = b.bind(x);
        }
    }
    let tau: Vec<ExprId> = mu.iter().take(held.len()).copied().collect();
    // A dependent speed's rate is exactly the one its lock implies.
    let mut rate_map: FxHashMap<Sym, ExprId> = FxHashMap::default();
    for (i, &s) in free.real.iter().enumerate() {
        if !sigma.contains_key(&Sym::Speed(s)) {
            rate_map.insert(Sym::SpeedDot(s), udot[i]);
        }
    }
    for (i, &s) in free.real.iter().enumerate() {
        if let Some(&rate) = sigma.get(&Sym::SpeedDot(s)) {
            let map = |x: Sym| rate_map.get(&x).copied();
            let mut mm = FxHashMap::default();
            let r = b.ar.subs(rate, &map, &mut mm);
            udot[i] = b.bind(r);
        }
    }
    for (i, &s) in free.real.iter().enumerate() {
        rate_map.insert(Sym::SpeedDot(s), udot[i]);
    }
    for (li, &h) in held.iter().enumerate() {
        rate_map.insert(Sym::Input(h), tau[li]);
    }
    // The constraints' multipliers, by row.
    for (r, &lambda) in mu.iter().skip(held.len()).enumerate() {
        rate_map.insert(Sym::Multiplier(r as u32), lambda);
    }
    let mut outs: Vec<ExprId> = Vec::new();
    outs.extend(qdot.iter().copied());
    outs.extend(udot.iter().copied());
    outs.extend(tau.iter().copied());
    let rhs_len = outs.len();
    // Reactions: R ρ = -g, with u̇ and τ known.
    let after = |b: &mut Builder<'_>, e: ExprId, memo_s: &mut FxHashMap<ExprId, ExprId>, memo_r: &mut FxHashMap<ExprId, ExprId>| {
        let map_s = |s: Sym| sigma.get(&s).copied();
        let e = b.ar.subs(e, &map_s, memo_s);
        let map_r = |s: Sym| rate_map.get(&s).copied();
        b.ar.subs(e, &map_r, memo_r)
    };
    let (mut ms, mut mr) = (FxHashMap::default(), FxHashMap::default());
    let mut reactions: Vec<ExprId> = Vec::new();
    if !free.aux.is_empty() {
        let na = free.aux.len();
        let mut rm = vec![vec![b.ar.zero(); na]; na];
        let mut rhs = vec![b.ar.zero(); na];
        for a in 0..na {
            for j in 0..na {
                let x = after(&mut b, free.reaction_matrix[a][j], &mut ms, &mut mr);
                rm[a][j] = b.bind(x);
            }
            // The auxiliary speed's equation, with the constraints' forces
            // on the points it moves.
            let mut parts = vec![free.reaction_rest[a]];
            for (r, row) in con_aux.iter().enumerate() {
                if !b.ar.is_zero(row[a]) {
                    let lambda = b.ar.sym(Sym::Multiplier(r as u32));
                    parts.push(b.ar.mul(row[a], lambda));
                }
            }
            let rest = b.ar.sum(parts);
            let g = after(&mut b, rest, &mut ms, &mut mr);
            let g = b.ar.neg(g);
            rhs[a] = b.bind(g);
        }
        reactions = b.qr_solve(&rm, &[rhs]).into_iter().next().expect("one right-hand side");
        outs.extend(reactions.iter().copied());
    }
    let react_map: FxHashMap<Sym, ExprId> = reactions.iter().enumerate().map(|(i, &r)| (Sym::Reaction(i as u32), r)).collect();
    let mut mrx = FxHashMap::default();
    for &o in outputs {
        let e = after(&mut b, o, &mut ms, &mut mr);
        let map = |s: Sym| react_map.get(&s).copied();
        let e = b.ar.subs(e, &map, &mut mrx);
        outs.push(e);
    }
    let bindings = b.bindings;
    Ok(VariantProgram { name: v.name.clone(), program: Program { bindings, outputs: outs }, rhs_len, held })
}

impl Builder<'_> {
    /// `Σ a[i]·b[i]`.
    pub fn dot_pub(&mut self, a: &[ExprId], b: &[ExprId]) -> ExprId {
        let mut parts = Vec::with_capacity(a.len());
        for (&x, &y) in a.iter().zip(b) {
            let p = self.ar.mul(x, y);
            if !self.ar.is_zero(p) {
                parts.push(p);
            }
        }
        self.ar.sum(parts)
    }
}
