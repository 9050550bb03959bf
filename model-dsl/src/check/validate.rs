//! Pass 3: whole-model structure and physics.
//!
//! Structure: the frame tree (every frame oriented, no cycles), the point tree
//! (one origin, every other point located, no cycles), one kinematic equation
//! per coordinate, every speed used, reactions matching auxiliary speeds, locks
//! and variants consistent. Physics, at the declared values: positive masses,
//! inertias that are positive semi-definite and obey the triangle inequality,
//! unit rotation axes (checked where they are written).

use super::Checker;
use super::declare::Key;
use crate::diag::Diagnostic;
use crate::model::*;
use std::collections::HashSet;

impl Checker<'_> {
    pub(super) fn validate(&mut self) {
        let Some(newtonian) = self.newtonian else { return };
        self.validate_frames(newtonian);
        self.validate_angular_velocities();
        self.resolve_kindiffs();
        self.resolve_joint_springs();
        self.validate_coordinates();
        self.validate_points();
        self.validate_bodies();
        self.validate_speeds();
        self.validate_reactions();
        self.validate_variants();
        self.validate_output_names();
    }

    /// A constraint's reaction outputs (`NAME_F1`...) share the namespace of
    /// the outputs the model writes: a clash is an error where the reaction
    /// outputs are made (clashes between written outputs are found earlier).
    fn validate_output_names(&mut self) {
        let is_reaction = |o: &Output| matches!(o.expr, Expr::ConstraintReaction { .. });
        let mut seen: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
        for i in 0..self.model.outputs.len() {
            let name = self.model.outputs[i].name.clone();
            match seen.get(&name) {
                Some(&first) if is_reaction(&self.model.outputs[first]) || is_reaction(&self.model.outputs[i]) => {
                    let at = if is_reaction(&self.model.outputs[i]) { i } else { first };
                    self.error(
                        self.spans.outputs[at],
                        format!(
                            "output `{name}` is defined twice: a constraint reports its reaction as `NAME_F1`... (a force), `NAME_T1`... (a torque) or `NAME_R`; rename the constraint or the output"
                        ),
                    );
                }
                Some(_) => {}
                None => {
                    seen.insert(name, i);
                }
            }
        }
    }

    fn validate_frames(&mut self, newtonian: FrameId) {
        for i in 0..self.model.frames.len() {
            let f = FrameId(i as u32);
            if f == newtonian {
                continue;
            }
            if self.model.frames[i].orientation.is_none() {
                let n = self.model.frames[i].name.clone();
                if self.incomplete || self.failed.contains(&Key::Orient(n.clone())) {
                    continue; // its simprot/dircos has its own error
                }
                self.error(self.spans.frames[i], format!("frame `{n}` has no orientation; add `simprot(PARENT, {n}, axis, angle)` or `dircos(...)`"));
                continue;
            }
            // Follow parents; a cycle never reaches N.
            let mut seen = HashSet::new();
            let mut cur = f;
            while cur != newtonian {
                if !seen.insert(cur) {
                    let n = self.model.frames[i].name.clone();
                    let span = self.frame_oriented_at.get(&f).copied().unwrap_or(self.spans.frames[i]);
                    self.error(span, format!("the orientation of `{n}` is defined in a cycle that never reaches the Newtonian frame"));
                    break;
                }
                match &self.model.frames[cur.index()].orientation {
                    Some(o) => cur = o.parent,
                    None => break,
                }
            }
        }
    }

    fn validate_angular_velocities(&mut self) {
        for (fa, fb, span) in self.given_angvel.clone() {
            let parent = self.model.frames[fa.index()].orientation.as_ref().map(|o| o.parent);
            if parent.is_some() && parent != Some(fb) {
                let (a, b) = (&self.model.frames[fa.index()].name, &self.model.frames[fb.index()].name);
                let p = &self.model.frames[parent.expect("checked").index()].name;
                let msg = format!("give the angular velocity of `{a}` relative to its parent `{p}` (`W_{a}_{p}>`), not relative to `{b}`; the rest is composed along the frame tree");
                self.error(span, msg);
                self.model.frames[fa.index()].angular_velocity = None;
            }
        }
    }

    fn resolve_kindiffs(&mut self) {
        for (p, child, span) in self.pending_kindiffs.clone() {
            let frame = &self.model.frames[child.index()];
            let name = frame.name.clone();
            let Some(o) = &frame.orientation else { continue };
            if o.parent != p {
                let pn = &self.model.frames[o.parent.index()].name;
                self.error(span, format!("`{name}` is oriented relative to `{pn}`, so its kinematic equations are `kindiffs({pn}, {name})`"));
                self.failed.insert(Key::Kindiffs(name));
                continue;
            }
            if frame.angular_velocity.is_none() {
                self.error(span, format!("`kindiffs` derives coordinate rates from a given angular velocity; give `W_{name}_{}>`", self.model.frames[p.index()].name));
                self.failed.insert(Key::Kindiffs(name));
                continue;
            }
            let angles: Vec<Expr> = match &o.rotation {
                Rotation::Simple { angle, .. } => vec![angle.clone()],
                Rotation::Sequence { angles, .. } => angles.to_vec(),
                Rotation::Matrix(_) => {
                    self.error(span, "`kindiffs` needs a rotation by angles (simprot or a dircos sequence), not a matrix");
                    continue;
                }
            };
            for (k, a) in angles.iter().enumerate() {
                let c = match a {
                    Expr::Coord(q) => *q,
                    Expr::Neg(x) if matches!(**x, Expr::Coord(_)) => {
                        let Expr::Coord(q) = **x else { unreachable!() };
                        q
                    }
                    _ => {
                        self.error(span, format!("angle {} of `{name}` is not a plain coordinate, so `kindiffs` cannot give it an equation", k + 1));
                        continue;
                    }
                };
                if let Some(prev) = self.kin_at.get(&c) {
                    let qn = &self.model.coordinates[c.index()].name;
                    let d = Diagnostic::error(span, format!("`{qn}` already has a kinematic equation")).with_note(*prev, "given here");
                    self.diags.push(d);
                    continue;
                }
                self.model.coordinates[c.index()].qdot = Qdot::FromRotation { frame: child, index: k as u8 };
                self.kin_at.insert(c, span);
            }
        }
    }

    fn resolve_joint_springs(&mut self) {
        for (load, coord, span) in self.pending_joint_springs.clone() {
            let found = self.model.frames.iter().position(|f| match &f.orientation {
                Some(Orientation { rotation: Rotation::Simple { angle, .. }, .. }) => match angle {
                    Expr::Coord(q) => *q == coord,
                    Expr::Neg(x) => matches!(**x, Expr::Coord(q) if q == coord),
                    _ => false,
                },
                _ => false,
            });
            match found {
                Some(i) => {
                    if let Load::JointSpring { frame, .. } = &mut self.model.loads[load] {
                        *frame = FrameId(i as u32);
                    }
                }
                None => {
                    let n = self.model.coordinates[coord.index()].name.clone();
                    self.error(span, format!("a joint spring or damper needs a frame rotated by `{n}` alone: `simprot(PARENT, CHILD, axis, {n})`"));
                }
            }
        }
    }

    fn validate_coordinates(&mut self) {
        for i in 0..self.model.coordinates.len() {
            if let Qdot::Given(Expr::Num(v)) = &self.model.coordinates[i].qdot {
                if v.is_nan() {
                    let n = self.model.coordinates[i].name.clone();
                    if self.incomplete || self.failed.contains(&Key::Kin(n.clone())) {
                        continue; // its `Q' = ...` has its own error
                    }
                    self.error(self.spans.coordinates[i], format!("coordinate `{n}` has no kinematic equation; add `{n}' = ...` (e.g. a speed)"));
                }
            }
        }
    }

    fn validate_points(&mut self) {
        let n = self.model.points.len();
        if self.model.bodies.is_empty() && !self.model.points.iter().any(|p| p.mass.is_some()) {
            if self.incomplete {
                return;
            }
            let span = self.spans.frames.first().copied().unwrap_or(crate::Span::new(crate::FileId(0), 0, 0));
            self.error(span, "the model has no bodies or particles, so it has no dynamics");
            return;
        }
        // A point whose position statement failed is neither the origin nor
        // reported as unlocated: its statement's own error says why.
        let unlocated: Vec<usize> = (0..n)
            .filter(|&i| self.model.points[i].position.is_none())
            .filter(|&i| !self.failed.contains(&Key::Pos(self.model.points[i].name.clone())))
            .collect();
        // The origin: preferably a plain point (not a mass centre or particle).
        let origin = unlocated
            .iter()
            .copied()
            .find(|&i| self.model.points[i].body.is_none() && self.model.points[i].mass.is_none())
            .or(unlocated.first().copied());
        match origin {
            Some(o) => self.model.origin = PointId(o as u32),
            None => {
                if n > 0 && !self.incomplete {
                    self.error(self.spans.points[0], "every point is located relative to another, in a cycle: one point must be the origin, fixed in N");
                }
                return;
            }
        }
        let origin_name = self.model.points[self.model.origin.index()].name.clone();
        for &i in &unlocated {
            if i == self.model.origin.index() || self.incomplete {
                continue;
            }
            let p = self.model.points[i].name.clone();
            let what = if self.model.points[i].body.is_some() { "the mass centre" } else { "point" };
            self.error(self.spans.points[i], format!("{what} `{p}` is not located; give its position, e.g. `P_{origin_name}_{p}> = ...` (only the origin `{origin_name}` needs none)"));
        }
        for i in 0..n {
            let mut seen = HashSet::new();
            let mut cur = PointId(i as u32);
            while let Some((parent, _)) = &self.model.points[cur.index()].position {
                if !seen.insert(cur) {
                    let p = self.model.points[i].name.clone();
                    let span = self.point_located_at.get(&PointId(i as u32)).copied().unwrap_or(self.spans.points[i]);
                    self.error(span, format!("the position of `{p}` is defined in a cycle of points"));
                    break;
                }
                cur = *parent;
            }
        }
    }

    fn validate_bodies(&mut self) {
        for i in 0..self.model.bodies.len() {
            let b = BodyId(i as u32);
            let name = self.model.bodies[i].name.clone();
            let span = self.spans.bodies[i];
            if !self.mass_at.contains_key(&b) {
                if !self.incomplete && !self.failed.contains(&Key::Mass(name.clone())) {
                    self.error(span, format!("body `{name}` has no mass; add `mass {name} = ...`"));
                }
            } else if let Some(m) = self.const_value(&self.model.bodies[i].mass) {
                let at = self.mass_at[&b];
                if m < 0.0 {
                    self.error(at, format!("the mass of `{name}` is negative ({m} kg)"));
                } else if m == 0.0 || !m.is_finite() {
                    self.error(at, format!("the mass of `{name}` must be positive and finite, found {m} kg"));
                }
            }
            if !self.inertia_at.contains_key(&b) {
                if self.incomplete || self.failed.contains(&Key::Inertia(name.clone())) {
                    continue;
                }
                self.error(span, format!("body `{name}` has no inertia; add `inertia {name}, I1, I2, I3` (use a particle for a point mass)"));
                continue;
            }
            let vals: Option<Vec<f64>> = self.model.bodies[i].inertia.iter().map(|x| self.const_value(x)).collect();
            let Some(v) = vals else { continue };
            let at = self.inertia_at[&b];
            let m = [[v[0], v[3], v[5]], [v[3], v[1], v[4]], [v[5], v[4], v[2]]];
            let eig = gsim_system::sym3_eigenvalues(m);
            let scale = eig.iter().map(|e| e.abs()).fold(0.0_f64, f64::max).max(f64::MIN_POSITIVE);
            if v.iter().any(|x| !x.is_finite()) {
                self.error(at, format!("the inertia of `{name}` is not finite"));
            } else if eig[0] < -1e-12 * scale {
                self.error(at, format!("the inertia of `{name}` is not positive definite (principal moments {:.6e}, {:.6e}, {:.6e} kg*m^2)", eig[0], eig[1], eig[2]));
            } else if eig[2] > (eig[0] + eig[1]) * (1.0 + 1e-9) && self.rotation_axes(self.model.bodies[i].frame) > 1 {
                self.error(
                    at,
                    format!(
                        "the inertia of `{name}` breaks the triangle inequality: its largest principal moment {:.6e} exceeds the sum of the others {:.6e} kg*m^2",
                        eig[2],
                        eig[0] + eig[1]
                    ),
                );
            }
        }
        for i in 0..self.model.points.len() {
            if let Some(m) = &self.model.points[i].mass {
                if let Some(v) = self.const_value(m) {
                    let p = self.model.points[i].name.clone();
                    if (v <= 0.0 || !v.is_finite()) && !self.failed.contains(&Key::Mass(p.clone())) {
                        self.error(self.spans.points[i], format!("the mass of particle `{p}` must be positive, found {v} kg (set it with `mass {p} = ...`)"));
                    }
                }
            }
        }
    }

    /// How many independent rotation axes orient `frame` in N: 0 when it is
    /// fixed, 1 when every varying rotation on the way from N turns about
    /// one and the same direction (a torso turning about N3, even through a
    /// pelvis turning about N3 too), 2 otherwise. Only bodies with more than
    /// one are bound by the triangle inequality: a body turning about one
    /// axis feels only the moment about it. Parallelism is checked at the
    /// initial configuration, which is exact: rotations about a direction
    /// leave vectors parallel to it unchanged.
    fn rotation_axes(&self, frame: FrameId) -> usize {
        let mut chain = Vec::new();
        let mut cur = frame;
        while let Some(o) = &self.model.frames[cur.index()].orientation {
            chain.push((cur, o.clone()));
            cur = o.parent;
            if chain.len() > self.model.frames.len() {
                return 2;
            }
        }
        chain.reverse();
        let mut rot = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let mut axis: Option<[f64; 3]> = None;
        for (_, o) in &chain {
            let varying = |e: &Expr| self.const_value(e).is_none();
            let (local, varies_about) = match &o.rotation {
                Rotation::Simple { axis: a, angle, .. } => {
                    let n: Option<Vec<f64>> = a.iter().map(|x| self.const_value(x)).collect();
                    let (Some(n), Some(th)) = (n, self.eval_default(angle, true)) else { return 2 };
                    let n = [n[0], n[1], n[2]];
                    (rodrigues(n, th), varying(angle).then_some(n))
                }
                Rotation::Sequence { angles, .. } if angles.iter().all(|a| !varying(a)) => {
                    let Some(m) = self.sequence_matrix(&o.rotation) else { return 2 };
                    (m, None)
                }
                Rotation::Matrix(m) if m.iter().flatten().all(|x| !varying(x)) => {
                    let mut out = [[0.0; 3]; 3];
                    for i in 0..3 {
                        for j in 0..3 {
                            let Some(v) = self.eval_default(&m[i][j], true) else { return 2 };
                            out[i][j] = v;
                        }
                    }
                    (out, None)
                }
                _ => return 2,
            };
            if let Some(n) = varies_about {
                let d = [0, 1, 2].map(|i| rot[i][0] * n[0] + rot[i][1] * n[1] + rot[i][2] * n[2]);
                match axis {
                    None => axis = Some(d),
                    Some(a) => {
                        let c = [a[1] * d[2] - a[2] * d[1], a[2] * d[0] - a[0] * d[2], a[0] * d[1] - a[1] * d[0]];
                        if c.iter().map(|x| x * x).sum::<f64>() > 1e-18 {
                            return 2;
                        }
                    }
                }
            }
            rot = matmul3(&rot, &local);
        }
        usize::from(axis.is_some())
    }

    /// Direction cosines of a rotation sequence with constant angles.
    fn sequence_matrix(&self, r: &Rotation) -> Option<[[f64; 3]; 3]> {
        let Rotation::Sequence { axes, body_fixed, angles } = r else { return None };
        let mut ms = Vec::new();
        for (k, a) in axes.iter().zip(angles) {
            let mut n = [0.0; 3];
            n[*k] = 1.0;
            ms.push(rodrigues(n, self.eval_default(a, true)?));
        }
        let (a, b, c) = if *body_fixed { (&ms[0], &ms[1], &ms[2]) } else { (&ms[2], &ms[1], &ms[0]) };
        Some(matmul3(&matmul3(a, b), c))
    }

    fn validate_speeds(&mut self) {
        // A speed may be unused only because the kinematic equation or the
        // velocity that uses it failed to check; that error is enough.
        if self.incomplete || self.failed.iter().any(|k| matches!(k, Key::Kin(_) | Key::Kindiffs(_) | Key::AngVel(_) | Key::Vel(_))) {
            return;
        }
        let mut used: HashSet<SpeedId> = HashSet::new();
        let collect = |e: &Expr, used: &mut HashSet<SpeedId>| collect_speeds(&self.model, e, used);
        for c in &self.model.coordinates {
            if let Qdot::Given(e) = &c.qdot {
                collect(e, &mut used);
            }
        }
        let mut vec_used = HashSet::new();
        for f in &self.model.frames {
            if let Some(w) = &f.angular_velocity {
                collect_speeds_vec(&self.model, w, &mut vec_used);
            }
        }
        for p in &self.model.points {
            if let Some(v) = &p.velocity {
                collect_speeds_vec(&self.model, v, &mut vec_used);
            }
        }
        // A kindiffs coordinate's rate comes from its frame's angular velocity.
        let kindiff_frames: HashSet<FrameId> = self
            .model
            .coordinates
            .iter()
            .filter_map(|c| if let Qdot::FromRotation { frame, .. } = c.qdot { Some(frame) } else { None })
            .collect();
        for f in kindiff_frames {
            if let Some(w) = &self.model.frames[f.index()].angular_velocity {
                collect_speeds_vec(&self.model, w, &mut used);
            }
        }
        for (i, s) in self.model.speeds.iter().enumerate() {
            let id = SpeedId(i as u32);
            if s.auxiliary {
                if !vec_used.contains(&id) {
                    self.diags.error(
                        self.spans.speeds[i],
                        format!("auxiliary speed `{}` appears in no given angular velocity or velocity, so it measures no reaction", s.name),
                    );
                }
            } else if !used.contains(&id) {
                self.diags.error(
                    self.spans.speeds[i],
                    format!("speed `{}` has no kinematic equation: no coordinate's rate (`Q' = ...`) depends on it", s.name),
                );
            }
        }
    }

    fn validate_reactions(&mut self) {
        let aux = self.model.speeds.iter().filter(|s| s.auxiliary).count();
        let r = self.model.reactions.len();
        if r != aux && !self.incomplete {
            // Point at the first one left over: the reaction without an
            // auxiliary speed, or the auxiliary speed without a reaction (not at
            // the Newtonian frame, which has nothing to do with it).
            let span = if r > aux {
                let name = &self.model.reactions[aux].name;
                self.scope.get(name).map(|(_, sp)| *sp)
            } else {
                self.spans.speeds.iter().zip(&self.model.speeds).filter(|(_, s)| s.auxiliary).nth(r).map(|(sp, _)| *sp)
            };
            let span = span.or(self.spans.frames.first().copied()).expect("the model has a frame");
            self.error(
                span,
                format!("{aux} auxiliary speed{} but {r} reaction{}: each auxiliary speed's equation determines one reaction", if aux == 1 { "" } else { "s" }, if r == 1 { "" } else { "s" }),
            );
        }
    }

    fn validate_variants(&mut self) {
        if self.model.variants.is_empty() {
            self.model.variants.push(Variant { name: "FREE".to_string(), locks: Vec::new() });
            self.spans.variants.push(self.spans.frames.first().copied().expect("the model has a frame"));
        }
        for v in 0..self.model.variants.len() {
            let locks = self.model.variants[v].locks.clone();
            let span = self.spans.variants[v];
            let vname = self.model.variants[v].name.clone();
            if locks.iter().any(|l| self.broken_locks.contains(&l.index())) {
                continue;
            }
            for (a, la) in locks.iter().enumerate() {
                for lb in &locks[a + 1..] {
                    let (x, y) = (self.model.locks[la.index()].clone(), self.model.locks[lb.index()].clone());
                    if x.held_by == y.held_by {
                        let t = self.model.inputs[x.held_by.index()].name.clone();
                        self.error(span, format!("in variant `{vname}`, locks `{}` and `{}` are both held by `{t}`", x.name, y.name));
                    }
                    if x.speed == y.speed {
                        let s = self.model.speeds[x.speed.index()].name.clone();
                        self.error(span, format!("in variant `{vname}`, locks `{}` and `{}` both fix `{s}`", x.name, y.name));
                    }
                }
                for lb in &locks {
                    if la == lb {
                        continue;
                    }
                    let x = self.model.locks[la.index()].clone();
                    let y = self.model.locks[lb.index()].clone();
                    let terms = self.linear_in_speeds(&x.value).unwrap_or_default();
                    if terms.iter().any(|(s, _)| *s == y.speed) {
                        let s = self.model.speeds[y.speed.index()].name.clone();
                        self.error(span, format!("in variant `{vname}`, lock `{}` uses `{s}`, which lock `{}` eliminates; write it in terms of free speeds", x.name, y.name));
                    }
                }
            }
        }
        // Locks held by inputs that do not act in the model are caught in codegen,
        // where the input's generalized force is known.
        self.model.initial_variant = match self.initial_variant.clone() {
            None => VariantId(0),
            Some((name, span)) => match self.variant_names.get(&name) {
                Some(id) => *id,
                None => {
                    let hint = match crate::diag::suggest(&name, self.variant_names.keys().map(String::as_str)) {
                        Some(s) => format!("; did you mean `{s}`?"),
                        None => String::new(),
                    };
                    self.error(span, format!("unknown variant `{name}`{hint}"));
                    VariantId(0)
                }
            },
        };
    }
}

fn collect_speeds(m: &Model, e: &Expr, out: &mut HashSet<SpeedId>) {
    match e {
        Expr::Speed(s) => {
            out.insert(*s);
        }
        Expr::Scalar(s) => collect_speeds(m, &m.scalars[s.index()].expr, out),
        Expr::Neg(x) | Expr::Dt(x) => collect_speeds(m, x, out),
        Expr::Add(a, b) | Expr::Sub(a, b) | Expr::Mul(a, b) | Expr::Div(a, b) | Expr::Pow(a, b) => {
            collect_speeds(m, a, out);
            collect_speeds(m, b, out);
        }
        Expr::Call(_, xs) => xs.iter().for_each(|x| collect_speeds(m, x, out)),
        Expr::Dot(a, b) => {
            collect_speeds_vec(m, a, out);
            collect_speeds_vec(m, b, out);
        }
        Expr::Mag(v) => collect_speeds_vec(m, v, out),
        _ => {}
    }
}

fn collect_speeds_vec(m: &Model, e: &VecExpr, out: &mut HashSet<SpeedId>) {
    match e {
        VecExpr::Scale(s, v) => {
            collect_speeds(m, s, out);
            collect_speeds_vec(m, v, out);
        }
        VecExpr::Add(a, b) | VecExpr::Sub(a, b) | VecExpr::Cross(a, b) => {
            collect_speeds_vec(m, a, out);
            collect_speeds_vec(m, b, out);
        }
        VecExpr::Neg(v) | VecExpr::Unit(v) | VecExpr::Dt(v, _) => collect_speeds_vec(m, v, out),
        VecExpr::Named(v) => collect_speeds_vec(m, &m.vectors[v.index()].expr, out),
        _ => {}
    }
}

/// Rotation by `th` about the unit axis `n`: `C_parent_child`.
fn rodrigues(n: [f64; 3], th: f64) -> [[f64; 3]; 3] {
    let (s, c) = th.sin_cos();
    let mut m = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] = (1.0 - c) * n[i] * n[j] + if i == j { c } else { 0.0 };
        }
    }
    m[0][1] -= s * n[2];
    m[0][2] += s * n[1];
    m[1][0] += s * n[2];
    m[1][2] -= s * n[0];
    m[2][0] -= s * n[1];
    m[2][1] += s * n[0];
    m
}

fn matmul3(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut m = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    m
}
