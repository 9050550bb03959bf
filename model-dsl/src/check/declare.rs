//! Pass 1: declarations, definition keys and `redefine`.
//!
//! Declarations are order-independent: all names are known before any
//! expression is resolved. Every other statement defines something (a frame's
//! orientation, a point's position, a named scalar, an output...) or adds to
//! something (loads). Two statements defining the same thing are an error,
//! unless the later one says `redefine`, which replaces the earlier one — the
//! mechanism by which a file that includes `golfer6.gmodel` re-hangs the torso
//! on a new pelvis.

use super::{Checker, DefState, Entity, PendingDef};
use crate::ast::{Assign, BinOp, DeclItem, DeclKind, Expr as AstExpr, ExprKind, Name, Stmt, StmtKind};
use crate::model::*;
use crate::source::Span;
use crate::units::{Dims, unit_value};
use std::collections::HashMap;

/// Names that cannot be declared.
const RESERVED: &[&str] = &[
    "t", "pi", "end", "for", "include", "redefine", "held", "by", "true", "false", "mass", "inertia", "lock",
    "variant", "initial", "output", "parameters", "constrain", "actuator", "limit", "newtonian", "frames", "bodies",
    "points", "particles", "constants", "coordinates", "speeds", "auxiliary", "specified", "reactions",
];

#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub(crate) enum Key {
    Orient(String),
    AngVel(String),
    Kin(String),
    Kindiffs(String),
    Pos(String),
    Vel(String),
    Acc(String),
    Mass(String),
    Inertia(String),
    Scalar(String),
    Vector(String),
    Dyadic(String),
    Output(String),
    Lock(String),
    Variant(String),
    Actuator(String),
    Constraint(String),
    Limit(String),
    Params(String),
    InitialVariant,
    Gravity,
}

impl Key {
    fn describe(&self) -> String {
        match self {
            Key::Orient(f) => format!("the orientation of `{f}`"),
            Key::AngVel(f) => format!("the angular velocity of `{f}`"),
            Key::Kin(q) => format!("the kinematic equation of `{q}`"),
            Key::Kindiffs(f) => format!("the kinematic equations of `{f}`"),
            Key::Pos(p) => format!("the position of `{p}`"),
            Key::Vel(p) => format!("the velocity of `{p}`"),
            Key::Acc(p) => format!("the acceleration of `{p}`"),
            Key::Mass(b) => format!("the mass of `{b}`"),
            Key::Inertia(b) => format!("the inertia of `{b}`"),
            Key::Scalar(n) | Key::Vector(n) | Key::Dyadic(n) => format!("`{n}`"),
            Key::Output(n) => format!("output `{n}`"),
            Key::Lock(n) => format!("lock `{n}`"),
            Key::Variant(n) => format!("variant `{n}`"),
            Key::Actuator(n) => format!("actuator `{n}`"),
            Key::Constraint(n) => format!("constraint `{n}`"),
            Key::Limit(n) => format!("limit `{n}`"),
            Key::Params(n) => format!("parameter set `{n}`"),
            Key::InitialVariant => "the initial variant".to_string(),
            Key::Gravity => "gravity".to_string(),
        }
    }
}

/// What a vector name on the left of `=` defines.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum VectorTarget {
    Position(PointId, PointId),
    Velocity(PointId, FrameId),
    Acceleration(PointId, FrameId),
    AngularVelocity(FrameId, FrameId),
    AngularAcceleration(FrameId, FrameId),
    Named,
}

impl Checker<'_> {
    pub(super) fn declare(&mut self) {
        // 1a. declarations (all of them first, so that order does not matter;
        // the Newtonian frame first of all, so that it is frame 0).
        for newtonian_pass in [true, false] {
            for stmt in self.stmts {
                if let StmtKind::Declare { kind, items } = &stmt.kind {
                    if (*kind == DeclKind::Newtonian) == newtonian_pass {
                        for item in items {
                            self.declare_item(*kind, item, stmt.redefine);
                        }
                    }
                }
            }
        }
        if self.newtonian.is_none() && !self.incomplete {
            let span = self.stmts.first().map_or(Span::new(crate::FileId(0), 0, 0), |s| s.span);
            self.error(span, "no Newtonian frame; declare one with `newtonian N`");
        }
        // 1b. definition keys.
        let mut defined: HashMap<Key, usize> = HashMap::new();
        let mut live: Vec<Option<usize>> = Vec::new();
        for (i, stmt) in self.stmts.iter().enumerate() {
            if matches!(stmt.kind, StmtKind::Declare { .. }) {
                continue;
            }
            let keys = self.keys(stmt);
            if keys.is_empty() {
                if stmt.redefine {
                    self.error(stmt.span, "`redefine` can only replace a definition; this statement adds to the model");
                }
                live.push(Some(i));
                continue;
            }
            let mut replaced = false;
            for key in &keys {
                match defined.get(key) {
                    Some(&prev) if !stmt.redefine => {
                        let prev_span = self.stmts[prev].span;
                        let d = crate::diag::Diagnostic::error(
                            stmt.span,
                            format!("{} is already defined{}", key.describe(), duplicate_hint(key)),
                        )
                        .with_note(prev_span, "first defined here; write `redefine` to replace it");
                        self.diags.push(d);
                    }
                    Some(&prev) => {
                        if let Some(slot) = live.iter_mut().find(|s| **s == Some(prev)) {
                            *slot = None;
                        }
                        replaced = true;
                    }
                    None => {
                        if stmt.redefine {
                            self.error(stmt.span, format!("nothing to redefine: {} is not defined before", key.describe()));
                        }
                    }
                }
            }
            let _ = replaced;
            let dup = keys.iter().any(|k| defined.get(k).is_some_and(|_| !stmt.redefine));
            if !dup {
                for key in keys {
                    defined.insert(key, i);
                }
                live.push(Some(i));
            }
        }
        self.live = live.into_iter().flatten().collect();
        // Named definitions, now that redefinitions are settled.
        for &i in &self.live.clone() {
            let stmt = &self.stmts[i];
            let (map, name) = match &stmt.kind {
                StmtKind::AssignScalar(a) if !self.is_builtin_assign(a) => (&mut self.scalar_defs, a.name.as_str()),
                StmtKind::AssignVector(a) if self.vector_target(&a.name) == VectorTarget::Named => {
                    (&mut self.vector_defs, a.name.as_str())
                }
                StmtKind::AssignDyadic(a) => (&mut self.dyadic_defs, a.name.as_str()),
                _ => continue,
            };
            map.insert(name.to_string(), PendingDef { stmt: i, span: stmt.span, state: DefState::Pending });
        }
        // A named scalar shares the expression namespace.
        let names: Vec<(String, Span)> = self.scalar_defs.iter().map(|(n, d)| (n.clone(), d.span)).collect();
        for (n, span) in names {
            if let Some((e, prev)) = self.scope.get(&n) {
                let d = crate::diag::Diagnostic::error(
                    span,
                    format!("`{n}` is already declared as {}; a named scalar needs a name of its own", e.kind()),
                )
                .with_note(*prev, "declared here");
                self.diags.push(d);
            }
        }
    }

    /// Assignments to declared names: `QA3 = ...` is not a definition but a
    /// mistake (values go in declarations); reported in the statement pass.
    fn is_builtin_assign(&self, a: &Assign) -> bool {
        self.scope.contains_key(a.name.as_str())
    }

    pub(crate) fn keys(&self, stmt: &Stmt) -> Vec<Key> {
        let s = |n: &Name| n.as_str().to_string();
        match &stmt.kind {
            StmtKind::Mass(items) => items.iter().map(|a| Key::Mass(s(&a.name))).collect(),
            StmtKind::Inertia { body, .. } => vec![Key::Inertia(s(body))],
            StmtKind::Lock { name, .. } => vec![Key::Lock(s(name))],
            StmtKind::Variant { name, .. } => vec![Key::Variant(s(name))],
            StmtKind::InitialVariant(_) => vec![Key::InitialVariant],
            StmtKind::Output(items) => items.iter().map(|(n, _)| Key::Output(s(n))).collect(),
            StmtKind::Parameters { name, .. } => vec![Key::Params(name.clone())],
            StmtKind::Constrain { name, .. } => vec![Key::Constraint(s(name))],
            StmtKind::Actuator { name, .. } => vec![Key::Actuator(s(name))],
            StmtKind::Limit { name, .. } => vec![Key::Limit(s(name))],
            StmtKind::Kindiff { coord, .. } => vec![Key::Kin(s(coord))],
            StmtKind::AssignScalar(a) => vec![Key::Scalar(s(&a.name))],
            StmtKind::AssignDyadic(a) => vec![Key::Dyadic(s(&a.name))],
            StmtKind::AssignVector(a) => {
                let name = s(&a.name);
                vec![match self.vector_target(&a.name) {
                    VectorTarget::Position(_, b) => Key::Pos(self.model.points[b.index()].name.clone()),
                    VectorTarget::Velocity(p, _) => Key::Vel(self.model.points[p.index()].name.clone()),
                    VectorTarget::Acceleration(p, _) => Key::Acc(self.model.points[p.index()].name.clone()),
                    VectorTarget::AngularVelocity(f, _) => Key::AngVel(self.model.frames[f.index()].name.clone()),
                    VectorTarget::AngularAcceleration(f, _) => Key::AngVel(format!("alf:{}", self.model.frames[f.index()].name)),
                    VectorTarget::Named => Key::Vector(name),
                }]
            }
            StmtKind::Command { name, args } => match name.as_str() {
                "simprot" | "dircos" => match args.get(1).map(|a| &a.value.kind) {
                    Some(ExprKind::Name(child)) => vec![Key::Orient(self.frame_key(child.as_str()))],
                    _ => Vec::new(),
                },
                "kindiffs" => match args.get(1).map(|a| &a.value.kind) {
                    Some(ExprKind::Name(child)) => vec![Key::Kindiffs(self.frame_key(child.as_str()))],
                    _ => Vec::new(),
                },
                "gravity" => vec![Key::Gravity],
                _ => Vec::new(),
            },
            StmtKind::Include(_) | StmtKind::For { .. } | StmtKind::Declare { .. } => Vec::new(),
        }
    }

    /// Frames are keyed by frame name; a body name stands for its frame.
    fn frame_key(&self, name: &str) -> String {
        name.to_string()
    }

    /// Classifies `NAME` of `NAME> = ...` by the Autolev naming convention.
    pub(crate) fn vector_target(&self, name: &Name) -> VectorTarget {
        let n = name.as_str();
        let two = |rest: &str| -> Vec<(String, String)> {
            rest.match_indices('_').map(|(i, _)| (rest[..i].to_string(), rest[i + 1..].to_string())).collect()
        };
        if let Some(rest) = n.strip_prefix("P_") {
            for (a, b) in two(rest) {
                if let (Some(pa), Some(pb)) = (self.point_named(&a), self.point_named(&b)) {
                    return VectorTarget::Position(pa, pb);
                }
            }
        }
        for (prefix, kind) in [("V_", 0), ("A_", 1)] {
            if let Some(rest) = n.strip_prefix(prefix) {
                for (a, b) in two(rest) {
                    if let (Some(p), Some(f)) = (self.point_named(&a), self.frame_named(&b)) {
                        return if kind == 0 { VectorTarget::Velocity(p, f) } else { VectorTarget::Acceleration(p, f) };
                    }
                }
            }
        }
        for (prefix, kind) in [("W_", 0), ("ALF_", 1)] {
            if let Some(rest) = n.strip_prefix(prefix) {
                for (a, b) in two(rest) {
                    if let (Some(fa), Some(fb)) = (self.frame_named(&a), self.frame_named(&b)) {
                        return if kind == 0 {
                            VectorTarget::AngularVelocity(fa, fb)
                        } else {
                            VectorTarget::AngularAcceleration(fa, fb)
                        };
                    }
                }
            }
        }
        VectorTarget::Named
    }

    pub(crate) fn point_named(&self, n: &str) -> Option<PointId> {
        match self.geo.get(n) {
            Some((Entity::Point(p), _)) => Some(*p),
            _ => None,
        }
    }

    pub(crate) fn frame_named(&self, n: &str) -> Option<FrameId> {
        match self.geo.get(n) {
            Some((Entity::Frame(f) | Entity::Newtonian(f), _)) => Some(*f),
            Some((Entity::Body(b), _)) => Some(self.model.bodies[b.index()].frame),
            _ => None,
        }
    }

    fn bind(&mut self, name: &str, entity: Entity, span: Span) -> bool {
        if RESERVED.contains(&name) {
            self.error(span, format!("`{name}` is a reserved word and cannot be declared"));
            return false;
        }
        let geometric = matches!(entity, Entity::Newtonian(_) | Entity::Frame(_) | Entity::Body(_) | Entity::Point(_));
        let map = if geometric { &mut self.geo } else { &mut self.scope };
        if let Some((prev, prev_span)) = map.get(name) {
            let d = crate::diag::Diagnostic::error(span, format!("`{name}` is already declared as {}", prev.kind()))
                .with_note(*prev_span, "first declared here");
            self.diags.push(d);
            return false;
        }
        map.insert(name.to_string(), (entity, span));
        true
    }

    fn declare_item(&mut self, kind: DeclKind, item: &DeclItem, redefine: bool) {
        let name = item.name.as_str().to_string();
        let span = item.name.span;
        if redefine {
            self.redeclare(kind, item);
            return;
        }
        let mut value = match &item.value {
            Some(v) => match literal_value(v) {
                Ok(x) => Some(x),
                Err(msg) => {
                    self.error(v.span, msg);
                    return;
                }
            },
            None => None,
        };
        let annotated = match &item.unit {
            Some(u) => match unit_value(&u.factors) {
                Ok(x) => Some(x),
                Err(msg) => {
                    self.error(u.span, msg);
                    return;
                }
            },
            None => None,
        };
        // `IC1 : kg*m^2 = 0.0006287`: a bare number is in the declared unit.
        if let (Some((scale, d)), Some((v, vd))) = (annotated, value) {
            if vd.is_none() && !item.value.as_ref().is_some_and(has_unit) {
                value = Some((v * scale, d));
            }
        }
        let annotated = annotated.map(|(_, d)| d);
        if let (Some(d), Some((_, vd))) = (annotated, value) {
            if d != vd {
                self.error(
                    item.value.as_ref().map_or(span, |v| v.span),
                    format!("units don't match: `{name}` is declared in {d} but its value is in {vd}"),
                );
                return;
            }
        }
        let dims = annotated.or(value.map(|v| v.1));
        let v = value.map(|v| v.0);
        match kind {
            DeclKind::Newtonian => {
                if let Some(prev) = self.newtonian {
                    let prev_span = self.spans.frames[prev.index()];
                    let d = crate::diag::Diagnostic::error(span, "only one Newtonian frame is allowed")
                        .with_note(prev_span, "the Newtonian frame is declared here");
                    self.diags.push(d);
                    return;
                }
                if self.no_value(item, kind) {
                    return;
                }
                let id = FrameId(self.model.frames.len() as u32);
                if self.bind(&name, Entity::Newtonian(id), span) {
                    self.model.frames.push(Frame { name, orientation: None, angular_velocity: None, body: None });
                    self.spans.frames.push(span);
                    self.newtonian = Some(id);
                }
            }
            DeclKind::Frames => {
                if self.no_value(item, kind) {
                    return;
                }
                let id = FrameId(self.model.frames.len() as u32);
                if self.bind(&name, Entity::Frame(id), span) {
                    self.model.frames.push(Frame { name, orientation: None, angular_velocity: None, body: None });
                    self.spans.frames.push(span);
                }
            }
            DeclKind::Bodies => {
                if self.no_value(item, kind) {
                    return;
                }
                let fid = FrameId(self.model.frames.len() as u32);
                let bid = BodyId(self.model.bodies.len() as u32);
                let pid = PointId(self.model.points.len() as u32);
                let cm = format!("{name}O");
                if !self.bind(&name, Entity::Body(bid), span) {
                    return;
                }
                if !self.bind(&cm, Entity::Point(pid), span) {
                    return;
                }
                self.model.frames.push(Frame { name: name.clone(), orientation: None, angular_velocity: None, body: Some(bid) });
                self.spans.frames.push(span);
                self.model.points.push(Point {
                    name: cm,
                    position: None,
                    velocity: None,
                    acceleration: None,
                    mass: None,
                    body: Some(bid),
                });
                self.spans.points.push(span);
                self.model.bodies.push(Body {
                    name,
                    frame: fid,
                    mass_center: pid,
                    mass: Expr::Num(0.0),
                    inertia: std::array::from_fn(|_| Expr::Num(0.0)),
                });
                self.spans.bodies.push(span);
            }
            DeclKind::Points | DeclKind::Particles => {
                if self.no_value(item, kind) {
                    return;
                }
                let id = PointId(self.model.points.len() as u32);
                if self.bind(&name, Entity::Point(id), span) {
                    self.model.points.push(Point {
                        name,
                        position: None,
                        velocity: None,
                        acceleration: None,
                        mass: (kind == DeclKind::Particles).then_some(Expr::Num(0.0)),
                        body: None,
                    });
                    self.spans.points.push(span);
                }
            }
            DeclKind::Constants => {
                let Some(value) = v else {
                    self.error(span, format!("constant `{name}` needs a value, e.g. `{name} = 0.2 m`"));
                    return;
                };
                let id = ConstId(self.model.constants.len() as u32);
                if self.bind(&name, Entity::Constant(id), span) {
                    self.model.constants.push(Constant { name, value, dims: dims.unwrap_or(Dims::NONE) });
                    self.spans.constants.push(span);
                }
            }
            DeclKind::Coordinates => {
                let id = CoordId(self.model.coordinates.len() as u32);
                if self.bind(&name, Entity::Coord(id), span) {
                    self.model.coordinates.push(Coordinate {
                        name,
                        initial: v.unwrap_or(0.0),
                        dims: dims.unwrap_or(Dims::NONE),
                        qdot: Qdot::Given(Expr::Num(f64::NAN)),
                    });
                    self.spans.coordinates.push(span);
                }
            }
            DeclKind::Speeds | DeclKind::Auxiliary => {
                let id = SpeedId(self.model.speeds.len() as u32);
                if self.bind(&name, Entity::Speed(id), span) {
                    self.model.speeds.push(Speed {
                        name,
                        initial: v.unwrap_or(0.0),
                        dims: dims.unwrap_or(Dims::RATE),
                        auxiliary: kind == DeclKind::Auxiliary,
                    });
                    self.spans.speeds.push(span);
                }
            }
            DeclKind::Specified => {
                let Some(dims) = dims else {
                    self.error(span, format!("give the unit of specified input `{name}`, e.g. `{name} : N*m`"));
                    return;
                };
                let id = InputId(self.model.inputs.len() as u32);
                if self.bind(&name, Entity::Input(id), span) {
                    self.model.inputs.push(Input { name, dims, default: v.unwrap_or(0.0) });
                    self.spans.inputs.push(span);
                }
            }
            DeclKind::Reactions => {
                let Some(dims) = dims else {
                    self.error(span, format!("give the unit of reaction `{name}`, e.g. `{name} : N`"));
                    return;
                };
                if v.is_some() {
                    self.error(span, format!("reaction `{name}` is an unknown; it cannot have a value"));
                    return;
                }
                let id = ReactionId(self.model.reactions.len() as u32);
                if self.bind(&name, Entity::Reaction(id), span) {
                    self.model.reactions.push(Reaction { name, dims });
                }
            }
        }
    }

    fn no_value(&mut self, item: &DeclItem, kind: DeclKind) -> bool {
        if let Some(v) = &item.value {
            self.error(v.span, format!("`{}` declarations take no value", kind.keyword()));
            return true;
        }
        if let Some(u) = &item.unit {
            self.error(u.span, format!("`{}` declarations take no unit", kind.keyword()));
            return true;
        }
        false
    }

    /// `redefine constants K1 = 600 N*m/rad`: new value (and the same units)
    /// for something declared before.
    fn redeclare(&mut self, kind: DeclKind, item: &DeclItem) {
        let name = item.name.as_str();
        let span = item.name.span;
        let Some((entity, _)) = self.scope.get(name).copied() else {
            self.error(span, format!("nothing to redefine: `{name}` is not declared before"));
            return;
        };
        let Some(v) = &item.value else {
            self.error(span, "`redefine` of a declaration gives it a new value: write `NAME = value`");
            return;
        };
        let (value, dims) = match literal_value(v) {
            Ok(x) => x,
            Err(msg) => return self.error(v.span, msg),
        };
        let (old_dims, slot): (Dims, &mut f64) = match (kind, entity) {
            (DeclKind::Constants, Entity::Constant(id)) => {
                let c = &mut self.model.constants[id.index()];
                (c.dims, &mut c.value)
            }
            (DeclKind::Coordinates, Entity::Coord(id)) => {
                let c = &mut self.model.coordinates[id.index()];
                (c.dims, &mut c.initial)
            }
            (DeclKind::Speeds | DeclKind::Auxiliary, Entity::Speed(id)) => {
                let c = &mut self.model.speeds[id.index()];
                (c.dims, &mut c.initial)
            }
            (DeclKind::Specified, Entity::Input(id)) => {
                let c = &mut self.model.inputs[id.index()];
                (c.dims, &mut c.default)
            }
            _ => {
                self.error(span, format!("`{name}` is {}, not declared with `{}`", entity.kind(), kind.keyword()));
                return;
            }
        };
        if old_dims != dims {
            self.error(v.span, format!("units don't match: `{name}` is in {old_dims} but the new value is in {dims}"));
            return;
        }
        *slot = value;
    }
}

fn duplicate_hint(key: &Key) -> &'static str {
    match key {
        Key::Pos(_) => "; positions are derived along the point tree, so `P_O_X> = P_O_A> + P_A_X>` lines are not needed",
        Key::Kin(_) => "",
        _ => "",
    }
}

/// Value and dimensions of a literal: numbers, quantities, `pi`, and `+ - * /`
/// of those. Declarations take literals so that a default never silently
/// depends on another parameter (use `NAME = expr` for derived quantities).
pub(crate) fn literal_value(e: &AstExpr) -> Result<(f64, Dims), String> {
    Ok(match &e.kind {
        ExprKind::Number(v) => (*v, Dims::NONE),
        ExprKind::Quantity(v, u) => {
            let (s, d) = unit_value(&u.factors)?;
            (v * s, d)
        }
        ExprKind::Name(n) if n.as_str() == "pi" => (std::f64::consts::PI, Dims::NONE),
        ExprKind::Neg(x) => {
            let (v, d) = literal_value(x)?;
            (-v, d)
        }
        ExprKind::Binary(op, a, b) => literal_op(*op, literal_value(a)?, literal_value(b)?)?,
        ExprKind::Chain(first, rest) => {
            let mut acc = literal_value(first)?;
            for (op, b) in rest {
                acc = literal_op(*op, acc, literal_value(b)?)?;
            }
            acc
        }
        _ => {
            return Err(
                "a declared value must be a number with its unit (e.g. `0.2 m`); use `NAME = expr` for a quantity derived from others"
                    .to_string(),
            );
        }
    })
}

/// One operation of a literal.
fn literal_op(op: BinOp, (x, dx): (f64, Dims), (y, dy): (f64, Dims)) -> Result<(f64, Dims), String> {
    Ok(match op {
        BinOp::Add | BinOp::Sub => {
            if dx != dy {
                return Err(format!("units don't match: {dx} and {dy}"));
            }
            (if op == BinOp::Add { x + y } else { x - y }, dx)
        }
        BinOp::Mul => (x * y, dx.mul(dy)),
        BinOp::Div => (x / y, dx.div(dy)),
        BinOp::Pow => {
            if !dy.is_none() || y.fract() != 0.0 {
                return Err("a power in a literal needs an integer exponent".to_string());
            }
            (x.powf(y), dx.powi(y as i32).ok_or("exponent too large")?)
        }
    })
}

/// Whether a literal is written with a unit anywhere.
fn has_unit(e: &AstExpr) -> bool {
    match &e.kind {
        ExprKind::Quantity(..) => true,
        ExprKind::Neg(x) => has_unit(x),
        ExprKind::Binary(_, a, b) => has_unit(a) || has_unit(b),
        ExprKind::Chain(a, rest) => has_unit(a) || rest.iter().any(|(_, b)| has_unit(b)),
        _ => false,
    }
}
