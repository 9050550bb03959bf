//! Pass 2: each statement that survived `redefine`, resolved into the model.

use super::declare::{Key, VectorTarget};
use super::lower::{Value, literal_number};
use super::{Checker, DefState, Entity};
use crate::ast::{self, Arg, ExprKind, StmtKind};
use crate::model::*;
use crate::source::Span;
use crate::units::Dims;

/// What an expression depends on, with one example name per kind for messages.
#[derive(Default, Debug)]
pub(crate) struct Deps {
    pub(crate) coord: Option<String>,
    pub(crate) speed: Option<String>,
    pub(crate) aux: Option<String>,
    pub(crate) speed_dot: Option<String>,
    pub(crate) input: Option<String>,
    pub(crate) reaction: Option<String>,
    pub(crate) time: bool,
}

impl Deps {
    fn set(slot: &mut Option<String>, name: &str) {
        if slot.is_none() {
            *slot = Some(name.to_string());
        }
    }

    /// Constant: only numbers and constants.
    pub(crate) fn constant_violation(&self) -> Option<String> {
        if let Some(n) = &self.coord {
            return Some(format!("coordinate `{n}`"));
        }
        self.motion_violation().or_else(|| self.input.as_ref().map(|n| format!("input `{n}`"))).or_else(|| self.time.then(|| "time `t`".to_string()))
    }

    /// Configuration-level: no speeds, accelerations or reactions.
    pub(crate) fn motion_violation(&self) -> Option<String> {
        if let Some(n) = self.speed.as_ref().or(self.aux.as_ref()) {
            return Some(format!("speed `{n}`"));
        }
        self.acceleration_violation()
    }

    /// Kinematics (positions, orientations, velocities, kinematic equations,
    /// constraints): configuration- or velocity-level as `velocity` says,
    /// and no inputs. An input is an applied load; in the kinematics it would
    /// be prescribed motion, whose rates (`T'`) the equations cannot supply.
    pub(crate) fn kinematic_violation(&self, velocity: bool) -> Option<String> {
        let base = if velocity { self.acceleration_violation() } else { self.motion_violation() };
        base.or_else(|| {
            self.input.as_ref().map(|n| {
                format!("input `{n}`: specified inputs may appear only in loads (force, torque, gravity), outputs and the named quantities they use, not in positions, orientations, velocities, kinematic equations or constraints (prescribed motion is not supported)")
            })
        })
    }

    /// Velocity-level: no accelerations or reactions.
    pub(crate) fn acceleration_violation(&self) -> Option<String> {
        if let Some(n) = &self.speed_dot {
            return Some(format!("acceleration `{n}'`"));
        }
        self.reaction.as_ref().map(|n| format!("reaction `{n}`"))
    }
}

impl Checker<'_> {
    pub(super) fn statements(&mut self) {
        // Lock names first: variants may name locks written after them.
        for &i in &self.live.clone() {
            if let StmtKind::Lock { name, .. } = &self.stmts[i].kind {
                let id = LockId(self.lock_names.len() as u32);
                self.lock_names.insert(name.as_str().to_string(), id);
            }
        }
        self.model.locks = Vec::with_capacity(self.lock_names.len());
        for &i in &self.live.clone() {
            let stmt = &self.stmts[i];
            let before = self.diags.len();
            self.statement(stmt);
            // `mass A = .., B = ..` is recorded item by item (in `statement`).
            if self.diags.len() > before && !matches!(stmt.kind, StmtKind::Mass(_)) {
                let keys = self.keys(stmt);
                self.failed.extend(keys);
            }
        }
        // Lower named definitions nobody used, so their errors are reported too.
        let mut names: Vec<(Span, String, u8)> = Vec::new();
        names.extend(self.scalar_defs.iter().map(|(n, d)| (d.span, n.clone(), 0)));
        names.extend(self.vector_defs.iter().map(|(n, d)| (d.span, n.clone(), 1)));
        names.extend(self.dyadic_defs.iter().map(|(n, d)| (d.span, n.clone(), 2)));
        names.sort_by_key(|(s, _, _)| (s.file, s.start));
        // Still pending now: used by no statement (nor by another definition
        // that is). Such a definition does nothing, which is how a misspelt
        // kinematic name (`v_P_N>`) or an Autolev load (`FORCE_P>`) would
        // otherwise vanish without a word.
        let unused: Vec<(Span, String, u8)> = names
            .iter()
            .filter(|(_, n, kind)| match kind {
                0 => self.scalar_defs[n].state == DefState::Pending,
                1 => self.vector_defs[n].state == DefState::Pending,
                _ => self.dyadic_defs[n].state == DefState::Pending,
            })
            .cloned()
            .collect();
        for (span, n, kind) in names {
            let pending = match kind {
                0 => self.scalar_defs[&n].state == DefState::Pending,
                1 => self.vector_defs[&n].state == DefState::Pending,
                _ => self.dyadic_defs[&n].state == DefState::Pending,
            };
            if !pending {
                continue;
            }
            let stmt = &self.stmts[match kind {
                0 => self.scalar_defs[&n].stmt,
                1 => self.vector_defs[&n].stmt,
                _ => self.dyadic_defs[&n].stmt,
            }];
            let e = match &stmt.kind {
                StmtKind::AssignScalar(a) | StmtKind::AssignVector(a) | StmtKind::AssignDyadic(a) => ast::Expr {
                    kind: match kind {
                        0 => ExprKind::Name(a.name.clone()),
                        1 => ExprKind::Vector(a.name.clone()),
                        _ => ExprKind::Dyadic(a.name.clone()),
                    },
                    span,
                },
                _ => continue,
            };
            let _ = self.lower(&e);
        }
        self.unused = unused;
    }

    /// Warns about the definitions nothing uses; only for a model without
    /// errors, where they are not the noise of some statement that failed.
    pub(super) fn warn_unused(&mut self) {
        if self.incomplete || self.diags.has_errors() {
            return;
        }
        for (span, n, kind) in std::mem::take(&mut self.unused) {
            let (written, hint) = match kind {
                0 => (n.clone(), self.unused_scalar_hint(&n)),
                1 => (format!("{n}>"), self.unused_vector_hint(&n)),
                _ => (format!("{n}>>"), String::new()),
            };
            let name_span = match &self.stmts[match kind {
                0 => self.scalar_defs[&n].stmt,
                1 => self.vector_defs[&n].stmt,
                _ => self.dyadic_defs[&n].stmt,
            }]
            .kind
            {
                StmtKind::AssignScalar(a) | StmtKind::AssignVector(a) | StmtKind::AssignDyadic(a) => a.name.span,
                _ => span,
            };
            self.diags.push(crate::diag::Diagnostic::warning(name_span, format!("`{written}` is defined but never used{hint}")));
        }
    }

    /// Why an unused named vector may be a slip: a kinematic name in the
    /// wrong case, one whose points or frames do not exist, or Autolev's way
    /// of applying a load.
    fn unused_vector_hint(&self, n: &str) -> String {
        let upper = n.to_ascii_uppercase();
        for (autolev, command) in [("FORCE_", "force"), ("TORQUE_", "torque")] {
            if upper.starts_with(autolev) {
                let on = &n[autolev.len()..];
                return format!("; `{n}>` is Autolev's way to apply a load, here it is only a named vector: write `{command}({on}, ...)`");
            }
        }
        for prefix in ["ALF_", "P_", "V_", "A_", "W_"] {
            if !upper.starts_with(prefix) {
                continue;
            }
            let rest = &n[prefix.len()..];
            for candidate in [format!("{prefix}{rest}"), upper.clone()] {
                if candidate == n {
                    continue;
                }
                let name = crate::ast::Name::lit(candidate.clone(), Span::new(crate::FileId(0), 0, 0));
                if self.vector_target(&name) != VectorTarget::Named {
                    return format!("; did you mean `{candidate}>`? (kinematic names are case-sensitive; this one is only a named vector)");
                }
            }
            if n.starts_with(prefix) {
                let what = match prefix {
                    "P_" => "X and Y are points",
                    "V_" | "A_" => "X is a point and Y a frame",
                    _ => "X and Y are frames",
                };
                return format!("; `{prefix}X_Y>` is kinematic only when {what}, so this is only a named vector");
            }
        }
        String::new()
    }

    /// An unused named scalar that differs from a declared name only in case.
    fn unused_scalar_hint(&self, n: &str) -> String {
        let same = self.scope.iter().find(|(k, _)| k.as_str() != n && k.eq_ignore_ascii_case(n));
        match same {
            Some((k, (e, _))) => format!("; `{k}` is {} (names are case-sensitive)", e.kind()),
            None => String::new(),
        }
    }

    fn statement(&mut self, stmt: &ast::Stmt) {
        match &stmt.kind {
            StmtKind::Include(_) | StmtKind::For { .. } | StmtKind::Declare { .. } => {}
            StmtKind::Mass(items) => {
                for a in items {
                    let before = self.diags.len();
                    self.mass(a);
                    if self.diags.len() > before {
                        self.failed.insert(Key::Mass(a.name.as_str().to_string()));
                    }
                }
            }
            StmtKind::Inertia { body, values } => self.inertia(body, values, stmt.span),
            StmtKind::Command { name, args } => self.command(name, args, stmt.span),
            StmtKind::Kindiff { coord, order, value } => self.kindiff(coord, *order, value, stmt.span),
            StmtKind::AssignVector(a) => self.assign_vector(a, stmt.span),
            StmtKind::AssignDyadic(_) => {}
            StmtKind::AssignScalar(a) => {
                if let Some((e, _)) = self.scope.get(a.name.as_str()).copied() {
                    let n = a.name.as_str();
                    let hint = match e {
                        Entity::Constant(_) | Entity::Coord(_) | Entity::Speed(_) | Entity::Input(_) => {
                            format!("; give its value in the declaration (`{n} = ...` after its keyword)")
                        }
                        _ => String::new(),
                    };
                    self.error(a.name.span, format!("`{n}` is {} and cannot be assigned{hint}", e.kind()));
                }
            }
            StmtKind::Lock { name, speed, value, held_by } => self.lock(name, speed, value, held_by, stmt.span),
            StmtKind::Variant { name, locks } => self.variant(name, locks, stmt.span),
            StmtKind::InitialVariant(n) => self.initial_variant = Some((n.as_str().to_string(), n.span)),
            StmtKind::Output(items) => {
                for (n, e) in items {
                    self.output(n, e.as_ref(), stmt.span);
                }
            }
            StmtKind::Parameters { name, name_span, items } => self.parameters(name, *name_span, items),
            StmtKind::Constrain { name, lhs, rhs, frame } => self.constrain(name, lhs, rhs, frame.as_ref(), stmt.span),
            StmtKind::Limit { name, args } => self.limit(name, args, stmt.span),
            StmtKind::Actuator { name, args } => self.actuator(name, args, stmt.span),
        }
    }

    /// Dependencies of a model expression, through named definitions.
    pub(crate) fn deps(&self, e: &Expr) -> Deps {
        let mut d = Deps::default();
        self.deps_s(e, &mut d, 0);
        d
    }

    pub(crate) fn deps_vec(&self, e: &VecExpr) -> Deps {
        let mut d = Deps::default();
        self.deps_v(e, &mut d, 0);
        d
    }

    fn deps_s(&self, e: &Expr, d: &mut Deps, depth: u32) {
        if depth > 200 {
            return;
        }
        let m = &self.model;
        match e {
            Expr::Num(_) | Expr::Const(_) => {}
            Expr::Time => d.time = true,
            Expr::Coord(c) => Deps::set(&mut d.coord, &m.coordinates[c.index()].name),
            Expr::Speed(s) => {
                let sp = &m.speeds[s.index()];
                Deps::set(if sp.auxiliary { &mut d.aux } else { &mut d.speed }, &sp.name);
            }
            Expr::SpeedDot(s) => Deps::set(&mut d.speed_dot, &m.speeds[s.index()].name),
            Expr::Input(i) | Expr::InputDot(i, _) => Deps::set(&mut d.input, &m.inputs[i.index()].name),
            Expr::Reaction(r) => Deps::set(&mut d.reaction, &m.reactions[r.index()].name),
            Expr::ConstraintReaction { constraint, .. } => Deps::set(&mut d.reaction, &m.constraints[*constraint as usize].name),
            Expr::Scalar(s) => self.deps_s(&m.scalars[s.index()].expr, d, depth + 1),
            Expr::Neg(x) => self.deps_s(x, d, depth + 1),
            Expr::Add(a, b) | Expr::Sub(a, b) | Expr::Mul(a, b) | Expr::Div(a, b) | Expr::Pow(a, b) => {
                self.deps_s(a, d, depth + 1);
                self.deps_s(b, d, depth + 1);
            }
            Expr::Call(_, xs) => xs.iter().for_each(|x| self.deps_s(x, d, depth + 1)),
            Expr::Dt(x) => {
                let mut inner = Deps::default();
                self.deps_s(x, &mut inner, depth + 1);
                lift_dt(d, inner);
            }
            Expr::Dot(a, b) => {
                self.deps_v(a, d, depth + 1);
                self.deps_v(b, d, depth + 1);
            }
            Expr::Mag(v) => self.deps_v(v, d, depth + 1),
            Expr::DyadComponent(a, x, b) => {
                self.deps_v(a, d, depth + 1);
                self.deps_d(x, d, depth + 1);
                self.deps_v(b, d, depth + 1);
            }
            Expr::KineticEnergy => {
                Deps::set(&mut d.coord, "(kinetic energy)");
                Deps::set(&mut d.speed, "(kinetic energy)");
            }
            Expr::PotentialEnergy => Deps::set(&mut d.coord, "(potential energy)"),
            Expr::Power => {
                Deps::set(&mut d.coord, "(power)");
                Deps::set(&mut d.speed, "(power)");
                Deps::set(&mut d.input, "(power)");
            }
            Expr::TotalMass(_) => {}
            Expr::Principal(x, _) => self.deps_d(x, d, depth + 1),
        }
    }

    fn deps_v(&self, e: &VecExpr, d: &mut Deps, depth: u32) {
        if depth > 200 {
            return;
        }
        match e {
            VecExpr::Zero | VecExpr::Basis(..) => {}
            VecExpr::Named(v) => self.deps_v(&self.model.vectors[v.index()].expr, d, depth + 1),
            VecExpr::Scale(s, v) => {
                self.deps_s(s, d, depth + 1);
                self.deps_v(v, d, depth + 1);
            }
            VecExpr::Add(a, b) | VecExpr::Sub(a, b) | VecExpr::Cross(a, b) => {
                self.deps_v(a, d, depth + 1);
                self.deps_v(b, d, depth + 1);
            }
            VecExpr::Neg(v) | VecExpr::Unit(v) => self.deps_v(v, d, depth + 1),
            VecExpr::Position(a, b) => Deps::set(&mut d.coord, &format!("P_{}_{}>", self.model.points[a.index()].name, self.model.points[b.index()].name)),
            VecExpr::CenterOfMass(..) => Deps::set(&mut d.coord, "(centre of mass)"),
            VecExpr::Velocity(p, _) | VecExpr::Acceleration(p, _) => {
                let n = &self.model.points[p.index()].name;
                Deps::set(&mut d.coord, n);
                Deps::set(&mut d.speed, &format!("V_{n}>"));
                if matches!(e, VecExpr::Acceleration(..)) {
                    Deps::set(&mut d.speed_dot, &format!("A_{n}>"));
                }
            }
            VecExpr::AngularVelocity(f, _) | VecExpr::AngularAcceleration(f, _) => {
                let n = &self.model.frames[f.index()].name;
                Deps::set(&mut d.coord, n);
                Deps::set(&mut d.speed, &format!("W_{n}>"));
                if matches!(e, VecExpr::AngularAcceleration(..)) {
                    Deps::set(&mut d.speed_dot, &format!("ALF_{n}>"));
                }
            }
            VecExpr::Dt(v, _) => {
                let mut inner = Deps::default();
                self.deps_v(v, &mut inner, depth + 1);
                // A vector fixed in one frame changes in another through rotation.
                Deps::set(&mut inner.coord, "(frame rotation)");
                lift_dt(d, inner);
            }
            VecExpr::DyadDot(x, v) | VecExpr::DotDyad(v, x) => {
                self.deps_d(x, d, depth + 1);
                self.deps_v(v, d, depth + 1);
            }
        }
    }

    fn deps_d(&self, e: &DyadExpr, d: &mut Deps, depth: u32) {
        if depth > 200 {
            return;
        }
        match e {
            DyadExpr::Named(x) => self.deps_d(&self.model.dyadics[x.index()].expr, d, depth + 1),
            DyadExpr::Inertia(..) => Deps::set(&mut d.coord, "(inertia about a point)"),
            DyadExpr::Outer(a, b) => {
                self.deps_v(a, d, depth + 1);
                self.deps_v(b, d, depth + 1);
            }
            DyadExpr::Scale(s, x) => {
                self.deps_s(s, d, depth + 1);
                self.deps_d(x, d, depth + 1);
            }
            DyadExpr::Add(a, b) | DyadExpr::Sub(a, b) => {
                self.deps_d(a, d, depth + 1);
                self.deps_d(b, d, depth + 1);
            }
        }
    }

    /// Lowers a scalar that may depend only on constants.
    fn constant_scalar(&mut self, e: &ast::Expr, want: Dims, what: &str) -> Option<Expr> {
        let x = self.scalar_in(e, want, what)?;
        if let Some(v) = self.deps(&x).constant_violation() {
            self.error(e.span, format!("{what} must be constant, but it depends on {v}"));
            return None;
        }
        Some(x)
    }

    fn mass(&mut self, a: &ast::Assign) {
        let name = a.name.as_str();
        let target = self.geo.get(name).map(|(e, _)| *e);
        let value = self.constant_scalar(&a.value, Dims::MASS, "a mass");
        match target {
            Some(Entity::Body(b)) => {
                if let Some(v) = value {
                    self.model.bodies[b.index()].mass = v;
                    self.mass_at.insert(b, a.name.span);
                }
            }
            Some(Entity::Point(p)) if self.model.points[p.index()].mass.is_some() => {
                if let Some(v) = value {
                    self.model.points[p.index()].mass = Some(v);
                }
            }
            Some(e) => self.error(a.name.span, format!("only bodies and particles have mass; `{name}` is {}", e.kind())),
            None => {
                let hint = self.did_you_mean(name, |e| matches!(e, Entity::Body(_) | Entity::Point(_)));
                self.error(a.name.span, format!("unknown body `{name}`{hint}"));
            }
        }
    }

    fn inertia(&mut self, body: &ast::Name, values: &[ast::Expr], span: Span) {
        let name = body.as_str();
        let b = match self.geo.get(name).map(|(e, _)| *e) {
            Some(Entity::Body(b)) => b,
            Some(e) => return self.error(body.span, format!("only bodies have inertia; `{name}` is {}", e.kind())),
            None => {
                let hint = self.did_you_mean(name, |e| matches!(e, Entity::Body(_)));
                return self.error(body.span, format!("unknown body `{name}`{hint}"));
            }
        };
        if values.len() != 3 && values.len() != 6 {
            return self.error(
                span,
                format!("`inertia` takes a body and 3 principal moments, or 6 values (I11, I22, I33, I12, I23, I31); found {}", values.len()),
            );
        }
        let mut out: [Expr; 6] = std::array::from_fn(|_| Expr::Num(0.0));
        let mut ok = true;
        for (i, v) in values.iter().enumerate() {
            match self.constant_scalar(v, Dims::INERTIA, "a moment of inertia") {
                Some(x) => out[i] = x,
                None => ok = false,
            }
        }
        if ok {
            self.model.bodies[b.index()].inertia = out;
            self.inertia_at.insert(b, span);
        }
    }

    fn kindiff(&mut self, coord: &ast::Name, order: u8, value: &ast::Expr, span: Span) {
        let name = coord.as_str();
        let c = match self.scope.get(name).map(|(e, _)| *e) {
            Some(Entity::Coord(c)) => c,
            Some(Entity::Speed(_)) => {
                return self.error(coord.span, format!("`{name}'` is computed from the equations of motion; only coordinates get kinematic equations"));
            }
            Some(e) => return self.error(coord.span, format!("`{name}` is {}, not a coordinate", e.kind())),
            None => {
                let hint = self.did_you_mean(name, |e| matches!(e, Entity::Coord(_)));
                return self.error(coord.span, format!("unknown coordinate `{name}`{hint}"));
            }
        };
        if order != 1 {
            return self.error(coord.span, "a kinematic equation gives the first derivative: `Q' = ...`");
        }
        let want = self.model.coordinates[c.index()].dims.div(Dims::TIME);
        let Some(x) = self.scalar_in(value, want, &format!("`{name}'`")) else { return };
        if let Some(v) = self.deps(&x).kinematic_violation(true) {
            return self.error(value.span, format!("a kinematic equation cannot depend on {v}"));
        }
        self.model.coordinates[c.index()].qdot = Qdot::Given(x);
        self.kin_at.insert(c, span);
    }

    fn assign_vector(&mut self, a: &ast::Assign, span: Span) {
        let target = self.vector_target(&a.name);
        match target {
            VectorTarget::Named => {}
            VectorTarget::Position(from, to) => {
                let Some(v) = self.vector_in(&a.value, Dims::LENGTH, "a position") else { return };
                if let Some(x) = self.deps_vec(&v).kinematic_violation(false) {
                    return self.error(a.value.span, format!("a position cannot depend on {x}"));
                }
                if from == to {
                    return self.error(a.name.span, "a point's position relative to itself is always zero");
                }
                self.model.points[to.index()].position = Some((from, v));
                self.point_located_at.insert(to, span);
            }
            VectorTarget::Velocity(p, f) | VectorTarget::Acceleration(p, f) => {
                let vel = matches!(target, VectorTarget::Velocity(..));
                if Some(f) != self.newtonian {
                    let n = &self.model.frames[f.index()].name;
                    return self.error(a.name.span, format!("velocities and accelerations can be given in the Newtonian frame only, not in `{n}`"));
                }
                let (want, what) = if vel { (Dims::VELOCITY, "a velocity") } else { (Dims::ACCELERATION, "an acceleration") };
                let Some(v) = self.vector_in(&a.value, want, what) else { return };
                let deps = self.deps_vec(&v);
                let bad = if vel { deps.kinematic_violation(true) } else { deps.reaction.as_ref().map(|n| format!("reaction `{n}`")) };
                if let Some(x) = bad {
                    return self.error(a.value.span, format!("{what} cannot depend on {x}"));
                }
                let p = &mut self.model.points[p.index()];
                if vel { p.velocity = Some(v) } else { p.acceleration = Some(v) }
            }
            VectorTarget::AngularVelocity(fa, fb) => {
                let Some(v) = self.vector_in(&a.value, Dims::RATE, "an angular velocity") else { return };
                if let Some(x) = self.deps_vec(&v).kinematic_violation(true) {
                    return self.error(a.value.span, format!("an angular velocity cannot depend on {x}"));
                }
                self.given_angvel.push((fa, fb, a.name.span));
                self.model.frames[fa.index()].angular_velocity = Some(v);
            }
            VectorTarget::AngularAcceleration(..) => {
                self.error(a.name.span, "angular accelerations are derived from angular velocities; delete this line");
            }
        }
    }

    fn lock(&mut self, name: &ast::Name, speed: &ast::Expr, value: &ast::Expr, held_by: &ast::Name, span: Span) {
        let lock_name = name.as_str().to_string();
        let s = match &speed.kind {
            ExprKind::Name(n) => match self.scope.get(n.as_str()).map(|(e, _)| *e) {
                Some(Entity::Speed(s)) if !self.model.speeds[s.index()].auxiliary => Some(s),
                Some(Entity::Speed(_)) => {
                    self.error(speed.span, "an auxiliary speed is always zero; locks hold real speeds");
                    None
                }
                other => {
                    let hint = self.did_you_mean(n.as_str(), |e| matches!(e, Entity::Speed(_)));
                    // A name that is nothing at all is most likely a typo.
                    let found = match other {
                        None if !self.scalar_defs.contains_key(n.as_str()) => format!("unknown speed `{}`", n.as_str()),
                        _ => format!("the left side of a lock must be a speed, found `{}`", n.as_str()),
                    };
                    self.error(speed.span, format!("{found}{hint}"));
                    None
                }
            },
            _ => {
                self.error(speed.span, "the left side of a lock must be a single speed: `lock NAME: U2 = U1 held by T`");
                None
            }
        };
        let v = s.and_then(|s| {
            let dims = self.model.speeds[s.index()].dims;
            let v = self.scalar_in(value, dims, "the value of a locked speed")?;
            match self.linear_in_speeds(&v) {
                Some(terms) if terms.iter().any(|(t, _)| *t == s) => {
                    self.error(value.span, "a lock's value cannot contain the locked speed itself");
                    None
                }
                Some(_) => Some(v),
                None => {
                    self.error(value.span, "a lock's value must be linear in speeds with constant coefficients (e.g. `U1`, `0`, `2*U3 - U1`)");
                    None
                }
            }
        });
        let input = match self.scope.get(held_by.as_str()).map(|(e, _)| *e) {
            Some(Entity::Input(i)) => Some(i),
            Some(e) => {
                self.error(held_by.span, format!("a lock is held by a specified input (a joint torque); `{}` is {}", held_by.as_str(), e.kind()));
                None
            }
            None => {
                let hint = self.did_you_mean(held_by.as_str(), |e| matches!(e, Entity::Input(_)));
                self.error(held_by.span, format!("unknown torque `{}` in `held by`{hint}", held_by.as_str()));
                None
            }
        };
        // Keep ids aligned with `lock_names` even when this lock is broken.
        self.model.locks.push(Lock {
            name: lock_name,
            speed: s.unwrap_or(SpeedId(0)),
            value: v.clone().unwrap_or(Expr::Num(0.0)),
            held_by: input.unwrap_or(InputId(0)),
        });
        self.spans.locks.push(span);
        if s.is_none() || v.is_none() || input.is_none() {
            self.broken_locks.insert(self.model.locks.len() - 1);
        }
    }

    /// `value` as `sum c_k * speed_k` with constant `c_k`, or `None`.
    pub(crate) fn linear_in_speeds(&self, e: &Expr) -> Option<Vec<(SpeedId, f64)>> {
        let mut out = Vec::new();
        self.linear_terms(e, 1.0, &mut out)?;
        Some(out)
    }

    fn linear_terms(&self, e: &Expr, scale: f64, out: &mut Vec<(SpeedId, f64)>) -> Option<()> {
        match e {
            Expr::Num(v) if *v == 0.0 => Some(()),
            Expr::Speed(s) => {
                out.push((*s, scale));
                Some(())
            }
            Expr::Neg(x) => self.linear_terms(x, -scale, out),
            Expr::Add(a, b) => {
                self.linear_terms(a, scale, out)?;
                self.linear_terms(b, scale, out)
            }
            Expr::Sub(a, b) => {
                self.linear_terms(a, scale, out)?;
                self.linear_terms(b, -scale, out)
            }
            Expr::Mul(a, b) => match (self.const_value(a), self.const_value(b)) {
                (Some(k), _) => self.linear_terms(b, scale * k, out),
                (_, Some(k)) => self.linear_terms(a, scale * k, out),
                _ => None,
            },
            Expr::Div(a, b) => self.const_value(b).and_then(|k| self.linear_terms(a, scale / k, out)),
            Expr::Scalar(s) => self.linear_terms(&self.model.scalars[s.index()].expr, scale, out),
            _ => None,
        }
    }

    fn variant(&mut self, name: &ast::Name, locks: &[ast::Name], span: Span) {
        let mut ids = Vec::new();
        for l in locks {
            match self.lock_names.get(l.as_str()) {
                Some(id) if ids.contains(id) => self.error(l.span, format!("lock `{}` is listed twice", l.as_str())),
                Some(id) => ids.push(*id),
                None => {
                    let hint = match crate::diag::suggest(l.as_str(), self.lock_names.keys().map(String::as_str)) {
                        Some(s) => format!("; did you mean `{s}`?"),
                        None => String::new(),
                    };
                    self.error(l.span, format!("unknown lock `{}`{hint}", l.as_str()));
                }
            }
        }
        let id = VariantId(self.model.variants.len() as u32);
        self.variant_names.insert(name.as_str().to_string(), id);
        self.model.variants.push(Variant { name: name.as_str().to_string(), locks: ids });
        self.spans.variants.push(span);
    }

    fn output(&mut self, n: &ast::Name, e: Option<&ast::Expr>, span: Span) {
        let name = n.as_str();
        let lowered = match e {
            Some(e) => self.scalar(e),
            None => {
                let as_expr = ast::Expr { kind: ExprKind::Name(n.clone()), span: n.span };
                match self.lower(&as_expr) {
                    Some(Value::Scalar(x, d)) => Some((x, d)),
                    Some(other) => {
                        self.error(n.span, format!("outputs are scalars; `{name}` is {}", match other {
                            Value::Frame(_) => "a frame",
                            Value::Body(_) => "a body",
                            Value::Point(_) => "a point",
                            _ => "not a scalar",
                        }));
                        None
                    }
                    None => None,
                }
            }
        };
        if let Some((x, d)) = lowered {
            self.model.outputs.push(Output { name: name.to_string(), expr: x, dims: d });
            self.spans.outputs.push(span);
        }
    }

    fn parameters(&mut self, name: &str, name_span: Span, items: &[ast::Assign]) {
        let mut values = Vec::new();
        for a in items {
            let n = a.name.as_str();
            let c = match self.scope.get(n).map(|(e, _)| *e) {
                Some(Entity::Constant(c)) => c,
                Some(e) => {
                    self.error(a.name.span, format!("parameter sets give constants; `{n}` is {}", e.kind()));
                    continue;
                }
                None => {
                    let hint = self.did_you_mean(n, |e| matches!(e, Entity::Constant(_)));
                    self.error(a.name.span, format!("unknown constant `{n}`{hint}"));
                    continue;
                }
            };
            match super::declare::literal_value(&a.value) {
                Ok((v, d)) => {
                    let want = self.model.constants[c.index()].dims;
                    if d != want {
                        self.error(a.value.span, format!("units don't match: `{n}` is in {want} but this value is in {d}"));
                    } else if values.iter().any(|(x, _)| *x == c) {
                        self.error(a.name.span, format!("`{n}` is set twice in this parameter set"));
                    } else {
                        values.push((c, v));
                    }
                }
                Err(m) => self.error(a.value.span, m),
            }
        }
        let _ = name_span;
        self.model.parameter_sets.push(ParameterSet { name: name.to_string(), values });
    }

    fn constrain(&mut self, name: &ast::Name, lhs: &ast::Expr, rhs: &ast::Expr, frame: Option<&ast::Name>, span: Span) {
        let l = self.lower(lhs);
        let r = self.lower(rhs);
        let basis = match frame {
            None => Some(self.newtonian.unwrap_or(FrameId(0))),
            Some(f) => {
                let e = ast::Expr { kind: ExprKind::Name(f.clone()), span: f.span };
                self.frame_arg(&e)
            }
        };
        let (Some(l), Some(r), Some(basis)) = (l, r, basis) else { return };
        let (residuals, dims, vector) = match (l, r) {
            (Value::Scalar(a, da), Value::Scalar(b, db)) => {
                if da != db && !super::lower::is_zero_literal(lhs) && !super::lower::is_zero_literal(rhs) {
                    return self.error(span, format!("units don't match: {da} and {db}"));
                }
                if let Some(f) = frame {
                    return self.error(f.span, "a scalar constraint has no components: `in FRAME` resolves vector constraints");
                }
                let dims = if super::lower::is_zero_literal(lhs) { db } else { da };
                (vec![Expr::Sub(Box::new(a), Box::new(b))], dims, None)
            }
            (Value::Vector(a, da), Value::Vector(b, db)) => {
                if da != db && !matches!(a, VecExpr::Zero) && !matches!(b, VecExpr::Zero) {
                    return self.error(span, format!("units don't match: {da} and {db}"));
                }
                let dims = if matches!(a, VecExpr::Zero) { db } else { da };
                let diff = VecExpr::Sub(Box::new(a), Box::new(b));
                let residuals = (0..3).map(|k| Expr::Dot(Box::new(diff.clone()), Box::new(VecExpr::Basis(basis, k)))).collect();
                (residuals, dims, Some((diff, basis)))
            }
            _ => return self.error(span, "both sides of a constraint must be scalars, or both vectors"),
        };
        let deps: Vec<Deps> = residuals.iter().map(|r| self.deps(r)).collect();
        if let Some(v) = deps.iter().find_map(|d| d.kinematic_violation(true)) {
            return self.error(span, format!("a constraint cannot depend on {v}"));
        }
        let kind = if deps.iter().any(|d| d.speed.is_some() || d.aux.is_some()) {
            ConstraintKind::Motion
        } else {
            ConstraintKind::Configuration
        };
        // The multiplier's unit: the power of the reaction over the rate of
        // the residual it keeps at zero (a force for a length, a torque for
        // an angle).
        let rate = match kind {
            ConstraintKind::Configuration => dims.div(Dims::TIME),
            ConstraintKind::Motion => dims,
        };
        let reaction_dims = Dims::TORQUE.div(Dims::TIME).div(rate);
        let letter = if reaction_dims == Dims::FORCE {
            "F"
        } else if reaction_dims == Dims::TORQUE {
            "T"
        } else {
            "R"
        };
        let n = name.as_str();
        let reaction_outputs: Vec<String> = if residuals.len() == 1 {
            vec![format!("{n}_{letter}")]
        } else {
            (1..=residuals.len()).map(|k| format!("{n}_{letter}{k}")).collect()
        };
        let ci = self.model.constraints.len() as u32;
        for (k, out) in reaction_outputs.iter().enumerate() {
            self.model.outputs.push(Output { name: out.clone(), expr: Expr::ConstraintReaction { constraint: ci, row: k as u8 }, dims: reaction_dims });
            self.spans.outputs.push(span);
        }
        self.model.constraints.push(Constraint { name: n.to_string(), kind, residuals, dims, reaction_dims, reaction_outputs, vector });
        self.spans.constraints.push(span);
    }

    /// Every `key = value` of a statement is one of `keys`, once.
    fn check_settings(&mut self, what: &str, keys: &[&str], args: &[ast::Assign]) {
        for a in args {
            if !keys.contains(&a.name.as_str()) {
                let hint = match crate::diag::suggest(a.name.as_str(), keys.iter().copied()) {
                    Some(s) => format!("; did you mean `{s}`?"),
                    None => format!(" (known: {})", keys.join(", ")),
                };
                self.error(a.name.span, format!("unknown {what} setting `{}`{hint}", a.name.as_str()));
            }
            if args.iter().filter(|b| b.name.as_str() == a.name.as_str()).count() > 1 {
                self.error(a.name.span, format!("`{}` is given twice", a.name.as_str()));
            }
        }
    }

    fn limit(&mut self, name: &ast::Name, args: &[ast::Assign], span: Span) {
        const KEYS: &[&str] = &["coordinate", "lower", "upper", "stiffness", "damping"];
        let get = |k: &str| args.iter().find(|a| a.name.as_str() == k);
        self.check_settings("limit", KEYS, args);
        let (Some(coord_arg), Some(stiffness_arg)) = (get("coordinate"), get("stiffness")) else {
            return self.error(span, format!("limit `{}` needs `coordinate = ...` and `stiffness = ...`", name.as_str()));
        };
        if get("lower").is_none() && get("upper").is_none() {
            return self.error(span, format!("limit `{}` needs a bound: `lower = ...`, `upper = ...` or both", name.as_str()));
        }
        let coordinate = match &coord_arg.value.kind {
            ExprKind::Name(n) => match self.scope.get(n.as_str()).map(|(e, _)| *e) {
                Some(Entity::Coord(c)) => c,
                _ => {
                    let hint = self.did_you_mean(n.as_str(), |e| matches!(e, Entity::Coord(_)));
                    return self.error(coord_arg.value.span, format!("a limit stops a coordinate; `{}` is not one{hint}", n.as_str()));
                }
            },
            _ => return self.error(coord_arg.value.span, "`coordinate` must name a generalized coordinate"),
        };
        let q_dims = self.model.coordinates[coordinate.index()].dims;
        // Generalized force per unit of the coordinate: N*m/rad for an angle, N/m for a length.
        let force = Dims::TORQUE.div(q_dims);
        let lower = get("lower").map(|a| self.constant_scalar(&a.value, q_dims, "`lower`"));
        let upper = get("upper").map(|a| self.constant_scalar(&a.value, q_dims, "`upper`"));
        // Radians are dimensionless, so an angle's stiffness checks as a
        // torque; say so, or `must be in N*m` reads as a mistake.
        let angular = q_dims.is_none();
        let (k_what, c_what) = if angular { ("`stiffness` (N*m/rad, a torque per radian)", "`damping` (N*m*s/rad)") } else { ("`stiffness`", "`damping`") };
        let stiffness = self.constant_scalar(&stiffness_arg.value, force.div(q_dims), k_what);
        let damping = get("damping").map(|a| self.constant_scalar(&a.value, force.div(q_dims).mul(Dims::TIME), c_what));
        let (Some(stiffness), Some(lower), Some(upper), Some(damping)) = (
            stiffness,
            lower.map_or(Some(None), |x| x.map(Some)),
            upper.map_or(Some(None), |x| x.map(Some)),
            damping.map_or(Some(None), |x| x.map(Some)),
        ) else {
            return;
        };
        // At the declared values: a positive stiffness, a non-negative
        // damping, and a range that is not empty.
        let value = |c: &Self, e: &Expr| c.const_value(e);
        if let Some(k) = value(self, &stiffness) {
            if !(k > 0.0) {
                self.error(stiffness_arg.value.span, format!("a limit's stiffness must be positive, not {k}"));
            }
        }
        if let (Some(c), Some(a)) = (damping.as_ref().and_then(|d| value(self, d)), get("damping")) {
            if c < 0.0 {
                self.error(a.value.span, format!("a limit's damping must not be negative, not {c}"));
            }
        }
        if let (Some(lo), Some(hi)) = (lower.as_ref().and_then(|e| value(self, e)), upper.as_ref().and_then(|e| value(self, e))) {
            if lo >= hi {
                self.error(span, format!("limit `{}`: `lower` ({lo}) must be below `upper` ({hi})", name.as_str()));
            }
        }
        self.model.limits.push(Limit { name: name.as_str().to_string(), coordinate, lower, upper, stiffness, damping });
        self.spans.limits.push(span);
    }

    fn actuator(&mut self, name: &ast::Name, args: &[ast::Assign], span: Span) {
        const KEYS: &[&str] = &["input", "peak", "vmax", "rise", "shape", "velocity", "direction", "cutoff", "duration"];
        let get = |k: &str| args.iter().find(|a| a.name.as_str() == k);
        self.check_settings("actuator", KEYS, args);
        let mut missing = Vec::new();
        for k in ["input", "peak", "vmax", "rise", "shape", "velocity"] {
            if get(k).is_none() {
                missing.push(k);
            }
        }
        if !missing.is_empty() {
            return self.error(span, format!("actuator `{}` needs {}", name.as_str(), missing.iter().map(|m| format!("`{m} = ...`")).collect::<Vec<_>>().join(", ")));
        }
        let input_arg = get("input").expect("checked");
        let input = match &input_arg.value.kind {
            ExprKind::Name(n) => match self.scope.get(n.as_str()).map(|(e, _)| *e) {
                Some(Entity::Input(i)) => Some(i),
                _ => {
                    let hint = self.did_you_mean(n.as_str(), |e| matches!(e, Entity::Input(_)));
                    self.error(input_arg.value.span, format!("an actuator drives a specified input; `{}` is not one{hint}", n.as_str()));
                    None
                }
            },
            _ => {
                self.error(input_arg.value.span, "`input` must name a specified input");
                None
            }
        };
        let velocity = self.scalar(&get("velocity").expect("checked").value);
        if let Some((v, _)) = &velocity {
            if let Some(x) = self.deps(v).acceleration_violation() {
                self.error(get("velocity").expect("checked").value.span, format!("an actuator's velocity cannot depend on {x}"));
            }
        }
        let Some(input) = input else { return };
        let in_dims = self.model.inputs[input.index()].dims;
        let Some((velocity, vel_dims)) = velocity else { return };
        let peak = self.constant_scalar(&get("peak").expect("checked").value, in_dims, "`peak`");
        let vmax = self.constant_scalar(&get("vmax").expect("checked").value, vel_dims, "`vmax`");
        let rise = self.constant_scalar(&get("rise").expect("checked").value, Dims::RATE, "`rise`");
        let shape = self.constant_scalar(&get("shape").expect("checked").value, Dims::NONE, "`shape`");
        let direction = match get("direction") {
            None => Some(1.0),
            Some(a) => match literal_number(&a.value) {
                Some(d) if d == 1.0 || d == -1.0 => Some(d),
                _ => {
                    self.error(a.value.span, "`direction` is 1 or -1");
                    None
                }
            },
        };
        let cutoff = self.flag(get("cutoff"), true);
        let duration = self.flag(get("duration"), true);
        let (Some(peak), Some(vmax), Some(rise), Some(shape), Some(direction), Some(cutoff), Some(has_duration)) =
            (peak, vmax, rise, shape, direction, cutoff, duration)
        else {
            return;
        };
        if self.model.actuators.iter().any(|a| a.input == input) {
            return self.error(input_arg.value.span, format!("input `{}` is already driven by another actuator", self.model.inputs[input.index()].name));
        }
        self.model.actuators.push(Actuator {
            name: name.as_str().to_string(),
            input,
            peak,
            vmax,
            rise,
            shape,
            velocity,
            direction,
            cutoff,
            has_duration,
        });
        self.spans.actuators.push(span);
    }

    fn flag(&mut self, a: Option<&ast::Assign>, default: bool) -> Option<bool> {
        let Some(a) = a else { return Some(default) };
        match &a.value.kind {
            ExprKind::Name(n) if n.as_str() == "true" => Some(true),
            ExprKind::Name(n) if n.as_str() == "false" => Some(false),
            _ => {
                self.error(a.value.span, format!("`{}` is `true` or `false`", a.name.as_str()));
                None
            }
        }
    }

    fn command(&mut self, name: &ast::Name, args: &[Arg], span: Span) {
        if let Some(k) = args.iter().find_map(|a| a.keyword.as_ref()) {
            return self.error(k.span, format!("`{}` takes no keyword arguments", name.as_str()));
        }
        let n = name.as_str();
        match n {
            "simprot" => self.simprot(args, span),
            "dircos" => self.dircos(args, span),
            "kindiffs" => self.kindiffs(args, span),
            "gravity" => {
                if args.len() != 1 {
                    return self.error(span, format!("`gravity` takes 1 argument (the acceleration vector), found {}", args.len()));
                }
                let Some(g) = self.vector_in(&args[0].value, Dims::ACCELERATION, "gravity") else { return };
                if let Some(x) = self.deps_vec(&g).motion_violation() {
                    return self.error(args[0].value.span, format!("gravity cannot depend on {x}"));
                }
                self.model.gravity = Some(g);
                self.gravity_at = Some(span);
            }
            "force" | "torque" => self.force_or_torque(n == "force", args, span),
            "spring" | "damper" => self.spring(n == "spring", args, span),
            _ => {
                let known = ["simprot", "dircos", "kindiffs", "gravity", "force", "torque", "spring", "damper"];
                let hint = match crate::diag::suggest(n, known) {
                    Some(s) => format!("; did you mean `{s}`?"),
                    None if FUNCTION_NAMES.contains(&n) => format!("; `{n}(...)` is a function, use it in an expression"),
                    None => String::new(),
                };
                self.error(name.span, format!("unknown command `{n}`{hint}"));
            }
        }
    }

    fn two_frames(&mut self, args: &[Arg], usage: &str, span: Span, count: std::ops::RangeInclusive<usize>) -> Option<(FrameId, FrameId)> {
        if !count.contains(&args.len()) {
            let want = if count.start() == count.end() { count.start().to_string() } else { format!("{} to {}", count.start(), count.end()) };
            self.error(span, format!("{usage} takes {want} arguments, found {}", args.len()));
            return None;
        }
        let p = self.frame_arg(&args[0].value);
        let c = self.frame_arg(&args[1].value);
        let (p, c) = (p?, c?);
        if Some(c) == self.newtonian {
            self.error(args[1].value.span, "the Newtonian frame cannot be rotated");
            return None;
        }
        if p == c {
            self.error(args[1].value.span, "a frame cannot be rotated relative to itself");
            return None;
        }
        Some((p, c))
    }

    fn angle(&mut self, e: &ast::Expr) -> Option<Expr> {
        let a = self.scalar_in(e, Dims::NONE, "an angle (radians)")?;
        if let Some(x) = self.deps(&a).kinematic_violation(false) {
            self.error(e.span, format!("an orientation angle cannot depend on {x}; it is a function of coordinates and time"));
            return None;
        }
        Some(a)
    }

    fn simprot(&mut self, args: &[Arg], span: Span) {
        let Some((p, c)) = self.two_frames(args, "`simprot(parent, child, axis, angle)`", span, 4..=4) else { return };
        let angle = self.angle(&args[3].value);
        let axis_e = &args[2].value;
        let axis = match literal_number(axis_e) {
            Some(k) if [1.0, 2.0, 3.0, -1.0, -2.0, -3.0].contains(&k) => Some((None, Some((k.abs() as usize - 1, k < 0.0)))),
            Some(_) => {
                self.error(axis_e.span, "a rotation axis is 1, 2, 3 (or negative), or a unit vector");
                None
            }
            None => match self.vector(axis_e) {
                Some((v, _)) => self.axis_components(&v, p, c, axis_e.span).map(|comps| (Some(comps), None)),
                None => None,
            },
        };
        let (Some(angle), Some(axis)) = (angle, axis) else { return };
        let rotation = match axis {
            (_, Some((k, neg))) => {
                let angle = if neg { Expr::Neg(Box::new(angle)) } else { angle };
                let mut comps: [Expr; 3] = std::array::from_fn(|_| Expr::Num(0.0));
                comps[k] = Expr::Num(1.0);
                Rotation::Simple { axis: comps, basis: Some(k), angle }
            }
            (Some(comps), None) => {
                let basis = comps.iter().position(|x| matches!(x, Expr::Num(v) if *v == 1.0))
                    .filter(|&k| comps.iter().enumerate().all(|(i, x)| i == k || matches!(x, Expr::Num(v) if *v == 0.0)));
                Rotation::Simple { axis: comps, basis, angle }
            }
            _ => unreachable!(),
        };
        self.set_orientation(c, p, rotation, span);
    }

    /// Components, in the parent's basis, of a rotation axis written in the
    /// parent's or the child's basis with constant coefficients.
    fn axis_components(&mut self, v: &VecExpr, p: FrameId, c: FrameId, span: Span) -> Option<[Expr; 3]> {
        let mut comps: [Expr; 3] = std::array::from_fn(|_| Expr::Num(0.0));
        let mut ok = true;
        self.collect_axis(v, Expr::Num(1.0), p, c, &mut comps, &mut ok, span);
        if !ok {
            return None;
        }
        let vals: Vec<Option<f64>> = comps.iter().map(|x| self.const_value(x)).collect();
        if vals.iter().any(Option::is_none) {
            self.error(span, "a rotation axis must have constant components");
            return None;
        }
        let len = vals.iter().map(|v| v.unwrap_or(0.0).powi(2)).sum::<f64>().sqrt();
        if (len - 1.0).abs() > 1e-9 {
            self.error(span, format!("the rotation axis is not a unit vector (its length is {len:.6}); divide it by its magnitude"));
            return None;
        }
        Some(comps)
    }

    #[allow(clippy::too_many_arguments)]
    fn collect_axis(&mut self, v: &VecExpr, k: Expr, p: FrameId, c: FrameId, out: &mut [Expr; 3], ok: &mut bool, span: Span) {
        match v {
            VecExpr::Zero => {}
            VecExpr::Basis(f, i) if *f == p || *f == c => {
                let i = *i as usize;
                out[i] = Expr::Add(Box::new(std::mem::replace(&mut out[i], Expr::Num(0.0))), Box::new(k));
            }
            VecExpr::Scale(s, x) => {
                self.collect_axis(x, Expr::Mul(Box::new(k), s.clone()), p, c, out, ok, span)
            }
            VecExpr::Add(a, b) => {
                self.collect_axis(a, k.clone(), p, c, out, ok, span);
                self.collect_axis(b, k, p, c, out, ok, span);
            }
            VecExpr::Sub(a, b) => {
                self.collect_axis(a, k.clone(), p, c, out, ok, span);
                self.collect_axis(b, Expr::Neg(Box::new(k)), p, c, out, ok, span);
            }
            VecExpr::Neg(a) => self.collect_axis(a, Expr::Neg(Box::new(k)), p, c, out, ok, span),
            VecExpr::Named(id) => {
                let e = self.model.vectors[id.index()].expr.clone();
                self.collect_axis(&e, k, p, c, out, ok, span)
            }
            _ => {
                if *ok {
                    self.error(span, "a rotation axis must be written with the basis vectors of the parent or the child frame");
                }
                *ok = false;
            }
        }
    }

    /// Numeric value of a constant expression at the declared values.
    pub(crate) fn const_value(&self, e: &Expr) -> Option<f64> {
        self.eval_default(e, false)
    }

    /// Numeric value at the declared values; with `state`, coordinates, speeds
    /// and inputs take their initial values too.
    pub(crate) fn eval_default(&self, e: &Expr, state: bool) -> Option<f64> {
        let m = &self.model;
        let ev = |x: &Expr| self.eval_default(x, state);
        Some(match e {
            Expr::Num(v) => *v,
            Expr::Const(c) => m.constants[c.index()].value,
            Expr::Coord(c) if state => m.coordinates[c.index()].initial,
            Expr::Speed(s) if state => m.speeds[s.index()].initial,
            Expr::Input(i) if state => m.inputs[i.index()].default,
            Expr::Scalar(s) => ev(&m.scalars[s.index()].expr)?,
            Expr::Neg(x) => -ev(x)?,
            Expr::Add(a, b) => ev(a)? + ev(b)?,
            Expr::Sub(a, b) => ev(a)? - ev(b)?,
            Expr::Mul(a, b) => ev(a)? * ev(b)?,
            Expr::Div(a, b) => ev(a)? / ev(b)?,
            Expr::Pow(a, b) => ev(a)?.powf(ev(b)?),
            Expr::Call(f, xs) => {
                let x = ev(&xs[0])?;
                match f {
                    Func::Sin => x.sin(),
                    Func::Cos => x.cos(),
                    Func::Tan => x.tan(),
                    Func::Asin => x.asin(),
                    Func::Acos => x.acos(),
                    Func::Atan => x.atan(),
                    Func::Atan2 => x.atan2(ev(&xs[1])?),
                    Func::Sqrt => x.sqrt(),
                    Func::Exp => x.exp(),
                    Func::Log => x.ln(),
                    Func::Abs => x.abs(),
                    Func::Sign => {
                        if x > 0.0 {
                            1.0
                        } else if x < 0.0 {
                            -1.0
                        } else {
                            0.0
                        }
                    }
                }
            }
            Expr::TotalMass(list) => {
                let mut s = 0.0;
                for r in list {
                    s += match r {
                        MassRef::Body(b) => ev(&m.bodies[b.index()].mass)?,
                        MassRef::Particle(p) => ev(m.points[p.index()].mass.as_ref()?)?,
                    };
                }
                s
            }
            _ => return None,
        })
    }

    fn dircos(&mut self, args: &[Arg], span: Span) {
        let Some((p, c)) = self.two_frames(args, "`dircos(parent, child, body123, q1, q2, q3)` or `dircos(parent, child, [matrix])`", span, 3..=6) else { return };
        if args.len() == 3 {
            let Some(v) = self.lower(&args[2].value) else { return };
            let Value::Matrix(rows) = v else {
                return self.error(args[2].value.span, "expected a 3×3 matrix `[c11, c12, c13; c21, ...]` of direction cosines");
            };
            if rows.len() != 3 || rows.iter().any(|r| r.len() != 3) {
                return self.error(args[2].value.span, "direction cosines form a 3×3 matrix");
            }
            let mut m: [[Expr; 3]; 3] = std::array::from_fn(|_| std::array::from_fn(|_| Expr::Num(0.0)));
            for (i, r) in rows.into_iter().enumerate() {
                for (j, (x, d)) in r.into_iter().enumerate() {
                    if !d.is_none() {
                        return self.error(args[2].value.span, "direction cosines are dimensionless");
                    }
                    if let Some(v) = self.deps(&x).kinematic_violation(false) {
                        return self.error(args[2].value.span, format!("direction cosines cannot depend on {v}"));
                    }
                    m[i][j] = x;
                }
            }
            // Orthonormal at the initial state?
            let vals: Option<Vec<f64>> = m.iter().flatten().map(|x| self.eval_default(x, true)).collect();
            if let Some(v) = vals {
                let mut worst: f64 = 0.0;
                for i in 0..3 {
                    for j in 0..3 {
                        let dot: f64 = (0..3).map(|k| v[i * 3 + k] * v[j * 3 + k]).sum();
                        worst = worst.max((dot - f64::from(u8::from(i == j))).abs());
                    }
                }
                if worst > 1e-6 {
                    return self.error(args[2].value.span, format!("the direction cosine matrix is not orthonormal at the initial state (off by {worst:.3e})"));
                }
            }
            self.set_orientation(c, p, Rotation::Matrix(Box::new(m)), span);
            return;
        }
        if args.len() != 6 {
            return self.error(span, format!("`dircos(parent, child, body123, q1, q2, q3)` takes 6 arguments, found {}", args.len()));
        }
        let Some((axes, body_fixed)) = self.sequence(&args[2].value) else { return };
        let a1 = self.angle(&args[3].value);
        let a2 = self.angle(&args[4].value);
        let a3 = self.angle(&args[5].value);
        let (Some(a1), Some(a2), Some(a3)) = (a1, a2, a3) else { return };
        self.set_orientation(c, p, Rotation::Sequence { axes, body_fixed, angles: [a1, a2, a3] }, span);
    }

    fn sequence(&mut self, e: &ast::Expr) -> Option<([usize; 3], bool)> {
        let ExprKind::Name(n) = &e.kind else {
            self.error(e.span, "expected a rotation sequence such as `body123` or `space321`");
            return None;
        };
        let s = n.as_str().to_ascii_lowercase();
        let (digits, body) = if let Some(d) = s.strip_prefix("body") {
            (d, true)
        } else if let Some(d) = s.strip_prefix("space") {
            (d, false)
        } else {
            self.error(e.span, format!("unknown rotation sequence `{}`; use `bodyIJK` or `spaceIJK` (e.g. `body123`)", n.as_str()));
            return None;
        };
        let ax: Vec<usize> = digits.chars().filter_map(|c| c.to_digit(10)).map(|d| d as usize).collect();
        if digits.len() != 3 || ax.len() != 3 || ax.iter().any(|&d| !(1..=3).contains(&d)) || ax[0] == ax[1] || ax[1] == ax[2] {
            self.error(e.span, format!("`{}` is not a rotation sequence: three axes 1-3, no axis twice in a row", n.as_str()));
            return None;
        }
        Some(([ax[0] - 1, ax[1] - 1, ax[2] - 1], body))
    }

    fn set_orientation(&mut self, child: FrameId, parent: FrameId, rotation: Rotation, span: Span) {
        self.model.frames[child.index()].orientation = Some(Orientation { parent, rotation });
        self.frame_oriented_at.insert(child, span);
    }

    fn kindiffs(&mut self, args: &[Arg], span: Span) {
        let Some((p, c)) = self.two_frames(args, "`kindiffs(parent, child)`", span, 2..=6) else { return };
        self.pending_kindiffs.push((p, c, span));
    }

    fn force_or_torque(&mut self, force: bool, args: &[Arg], span: Span) {
        let what = if force { "force" } else { "torque" };
        if args.len() != 2 {
            let form = if force { "`force(P, vector)` or `force(P/Q, vector)`" } else { "`torque(A, vector)` or `torque(A/B, vector)`" };
            return self.error(span, format!("{form} takes 2 arguments, found {}", args.len()));
        }
        let (first, second) = match &args[0].value.kind {
            ExprKind::Binary(ast::BinOp::Div, a, b) => ((**a).clone(), Some((**b).clone())),
            _ => (args[0].value.clone(), None),
        };
        let dims = if force { Dims::FORCE } else { Dims::TORQUE };
        let v = self.vector_in(&args[1].value, dims, &format!("a {what}"));
        if let Some(v) = &v {
            if let Some(x) = self.deps_vec(v).speed_dot.as_ref() {
                return self.error(args[1].value.span, format!("a {what} cannot depend on acceleration `{x}'`"));
            }
        }
        let load = if force {
            let a = self.point_arg(&first);
            let b = second.as_ref().map(|b| self.point_arg(b));
            match (a, b, v) {
                (Some(a), None, Some(v)) => Load::Force { point: a, reaction: None, force: v },
                (Some(a), Some(Some(b)), Some(v)) => {
                    // Autolev's FORCE(P/Q, F): F acts on Q, -F on P.
                    Load::Force { point: b, reaction: Some(a), force: v }
                }
                _ => return,
            }
        } else {
            let a = self.frame_arg(&first);
            let b = second.as_ref().map(|b| self.frame_arg(b));
            match (a, b, v) {
                (Some(a), None, Some(v)) => Load::Torque { frame: a, reaction: None, torque: v },
                (Some(a), Some(Some(b)), Some(v)) => Load::Torque { frame: b, reaction: Some(a), torque: v },
                _ => return,
            }
        };
        self.model.loads.push(load);
        self.spans.loads.push(span);
    }

    fn spring(&mut self, spring: bool, args: &[Arg], span: Span) {
        let what = if spring { "spring" } else { "damper" };
        match &args.first().map(|a| &a.value.kind) {
            Some(ExprKind::Binary(ast::BinOp::Div, a, b)) => {
                let want = if spring { 3 } else { 2 };
                if args.len() != want {
                    let form = if spring { "`spring(P/Q, stiffness, free_length)`" } else { "`damper(P/Q, damping)`" };
                    return self.error(span, format!("{form} takes {want} arguments, found {}", args.len()));
                }
                let pa = self.point_arg(a);
                let pb = self.point_arg(b);
                let k_dims = if spring { Dims::FORCE.div(Dims::LENGTH) } else { Dims::FORCE.mul(Dims::TIME).div(Dims::LENGTH) };
                let k = self.constant_scalar(&args[1].value, k_dims, if spring { "a stiffness" } else { "a damping coefficient" });
                let l0 = if spring { self.constant_scalar(&args[2].value, Dims::LENGTH, "a free length") } else { Some(Expr::Num(0.0)) };
                let (Some(pa), Some(pb), Some(k), Some(l0)) = (pa, pb, k, l0) else { return };
                let (stiffness, damping) = if spring { (Some(k), None) } else { (None, Some(k)) };
                self.model.loads.push(Load::PointSpring { a: pa, b: pb, stiffness, free_length: l0, damping });
                self.spans.loads.push(span);
            }
            Some(ExprKind::Name(n)) => {
                if args.len() != 2 {
                    return self.error(span, format!("`{what}(Q, {})` takes 2 arguments, found {}", if spring { "stiffness" } else { "damping" }, args.len()));
                }
                let c = match self.scope.get(n.as_str()).map(|(e, _)| *e) {
                    Some(Entity::Coord(c)) => c,
                    _ => {
                        let hint = self.did_you_mean(n.as_str(), |e| matches!(e, Entity::Coord(_)));
                        return self.error(args[0].value.span, format!("a joint {what} acts on the coordinate of a simple rotation; `{}` is not a coordinate{hint}", n.as_str()));
                    }
                };
                let dims = if spring { Dims::TORQUE } else { Dims::TORQUE.mul(Dims::TIME) };
                let Some(k) = self.constant_scalar(&args[1].value, dims, if spring { "a rotational stiffness" } else { "a rotational damping" }) else { return };
                let (stiffness, damping) = if spring { (Some(k), None) } else { (None, Some(k)) };
                self.pending_joint_springs.push((self.model.loads.len(), c, args[0].value.span));
                self.model.loads.push(Load::JointSpring { frame: FrameId(0), stiffness, damping });
                self.spans.loads.push(span);
            }
            _ => self.error(span, format!("`{what}` acts on a coordinate (`{what}(QD3, ...)`) or between two points (`{what}(P/Q, ...)`)")),
        }
    }
}

/// Dependencies of a time derivative: a coordinate's rate involves speeds, a
/// speed's rate is an acceleration.
fn lift_dt(d: &mut Deps, inner: Deps) {
    if let Some(c) = &inner.coord {
        Deps::set(&mut d.coord, c);
        Deps::set(&mut d.speed, &format!("{c}'"));
    }
    if let Some(s) = inner.speed.as_ref().or(inner.aux.as_ref()) {
        Deps::set(&mut d.speed_dot, s);
    }
    for (slot, v) in [(&mut d.speed, inner.speed), (&mut d.aux, inner.aux), (&mut d.speed_dot, inner.speed_dot), (&mut d.input, inner.input), (&mut d.reaction, inner.reaction)] {
        if let Some(v) = v {
            Deps::set(slot, &v);
        }
    }
    d.time |= inner.time;
}

const FUNCTION_NAMES: &[&str] = &[
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sqrt", "exp", "log", "abs", "sign", "dot", "cross", "mag",
    "unitvec", "dt", "ke", "pe", "power", "mass", "cm", "inertia", "principal", "outer",
];

