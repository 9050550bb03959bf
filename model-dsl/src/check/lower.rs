//! Expressions: name resolution, typing (scalar, vector, dyadic) and units.
//!
//! Lowering turns an AST expression into a typed model expression with its
//! dimensions, or reports why it cannot (unknown name, vector where a scalar is
//! needed, units that don't match, wrong number of arguments) and returns
//! `None`. Named definitions are lowered on first use, so they may be written
//! in any order; a definition that uses itself is reported as a cycle.

use super::declare::VectorTarget;
use super::{Checker, DefState, Entity};
use crate::ast::{self, Arg, BinOp, ExprKind, Name};
use crate::model::*;
use crate::source::Span;
use crate::units::{Dims, unit_value};

/// A lowered expression.
#[derive(Clone, Debug)]
pub(crate) enum Value {
    Scalar(Expr, Dims),
    Vector(VecExpr, Dims),
    Dyadic(DyadExpr, Dims),
    Frame(FrameId),
    Body(BodyId),
    Point(PointId),
    Matrix(Vec<Vec<(Expr, Dims)>>),
}

impl Value {
    fn what(&self) -> &'static str {
        match self {
            Value::Scalar(..) => "a scalar",
            Value::Vector(..) => "a vector",
            Value::Dyadic(..) => "a dyadic",
            Value::Frame(_) => "a frame",
            Value::Body(_) => "a body",
            Value::Point(_) => "a point",
            Value::Matrix(_) => "a matrix",
        }
    }
}

const FUNCTIONS: &[&str] = &[
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sqrt", "exp", "log", "abs", "sign", "dot", "cross", "mag",
    "unitvec", "dt", "ke", "pe", "power", "mass", "cm", "inertia", "principal", "outer",
];

impl Checker<'_> {
    /// Shortened source text for messages.
    pub(crate) fn text(&self, span: Span) -> String {
        let s = self.sources.snippet(span).split_whitespace().collect::<Vec<_>>().join(" ");
        if s.chars().count() > 40 { format!("{}...", s.chars().take(37).collect::<String>()) } else { s }
    }

    pub(crate) fn lower(&mut self, e: &ast::Expr) -> Option<Value> {
        match &e.kind {
            ExprKind::Number(v) => Some(Value::Scalar(Expr::Num(*v), Dims::NONE)),
            ExprKind::Quantity(v, u) => match unit_value(&u.factors) {
                Ok((s, d)) => Some(Value::Scalar(Expr::Num(v * s), d)),
                Err(m) => {
                    self.error(u.span, m);
                    None
                }
            },
            ExprKind::Str(_) => {
                self.error(e.span, "a string is not an expression");
                None
            }
            ExprKind::ZeroVector => Some(Value::Vector(VecExpr::Zero, Dims::NONE)),
            ExprKind::Name(n) => self.lower_name(n),
            ExprKind::Vector(n) => self.lower_vector_name(n),
            ExprKind::Dyadic(n) => self.lower_dyadic_name(n),
            ExprKind::Derivative(n, order) => self.lower_derivative(n, *order),
            ExprKind::Neg(x) => Some(match self.lower(x)? {
                Value::Scalar(s, d) => Value::Scalar(Expr::Neg(Box::new(s)), d),
                Value::Vector(v, d) => Value::Vector(VecExpr::Neg(Box::new(v)), d),
                Value::Dyadic(v, d) => {
                    Value::Dyadic(DyadExpr::Scale(Box::new(Expr::Num(-1.0)), Box::new(v)), d)
                }
                other => return self.type_error(x.span, "a scalar, vector or dyadic", &other),
            }),
            ExprKind::Binary(op, a, b) => self.lower_binary(*op, a, b, e.span),
            ExprKind::Chain(first, rest) => self.lower_chain(first, rest),
            ExprKind::Call(n, args) => self.lower_call(n, args, e.span),
            ExprKind::Matrix(rows) => {
                let mut out = Vec::new();
                for r in rows {
                    let mut row = Vec::new();
                    for x in r {
                        row.push(self.scalar(x)?);
                    }
                    out.push(row);
                }
                Some(Value::Matrix(out))
            }
            ExprKind::Set(_) => {
                self.error(e.span, "a set `{...}` can only name the locks of a variant");
                None
            }
        }
    }

    /// Lowers the pending named definitions `e` depends on, transitively,
    /// dependencies before dependents, without recursing per definition.
    fn lower_pending_deps(&mut self, e: &ast::Expr) {
        // (kind, name, children pushed): kind 0 scalar, 1 vector, 2 dyadic.
        let mut stack: Vec<(u8, String, Span, bool)> = Vec::new();
        let mut seen = std::collections::HashSet::new();
        let push_refs = |c: &Self, e: &ast::Expr, stack: &mut Vec<(u8, String, Span, bool)>| {
            let mut refs = Vec::new();
            c.def_refs(e, &mut refs);
            stack.extend(refs.into_iter().rev().map(|(k, n, s)| (k, n, s, false)));
        };
        push_refs(self, e, &mut stack);
        while let Some((kind, name, span, expanded)) = stack.pop() {
            if expanded {
                let _ = match kind {
                    0 => self.scalar_def(&name, span).is_some(),
                    1 => self.vector_def(&name, span).is_some(),
                    _ => self.dyadic_def(&name, span).is_some(),
                };
                continue;
            }
            if !seen.insert((kind, name.clone())) {
                continue;
            }
            let def = match kind {
                0 => self.scalar_defs.get(&name),
                1 => self.vector_defs.get(&name),
                _ => self.dyadic_defs.get(&name),
            };
            let Some(def) = def.filter(|d| d.state == DefState::Pending) else { continue };
            let stmts = self.stmts;
            let value = match &stmts[def.stmt].kind {
                ast::StmtKind::AssignScalar(a) | ast::StmtKind::AssignVector(a) | ast::StmtKind::AssignDyadic(a) => &a.value,
                _ => continue,
            };
            stack.push((kind, name, span, true));
            push_refs(self, value, &mut stack);
        }
    }

    /// The named definitions an expression mentions, in source order.
    fn def_refs(&self, e: &ast::Expr, out: &mut Vec<(u8, String, Span)>) {
        let scalar = |n: &Name, out: &mut Vec<(u8, String, Span)>| {
            let s = n.as_str();
            if !self.scope.contains_key(s) && !self.geo.contains_key(s) && self.scalar_defs.contains_key(s) {
                out.push((0, s.to_string(), n.span));
            }
        };
        match &e.kind {
            ExprKind::Name(n) | ExprKind::Derivative(n, _) => scalar(n, out),
            ExprKind::Vector(n) if self.vector_defs.contains_key(n.as_str()) => out.push((1, n.as_str().to_string(), n.span)),
            ExprKind::Dyadic(n) if self.dyadic_defs.contains_key(n.as_str()) => out.push((2, n.as_str().to_string(), n.span)),
            ExprKind::Neg(x) => self.def_refs(x, out),
            ExprKind::Binary(_, a, b) => {
                self.def_refs(a, out);
                self.def_refs(b, out);
            }
            ExprKind::Chain(a, rest) => {
                self.def_refs(a, out);
                rest.iter().for_each(|(_, b)| self.def_refs(b, out));
            }
            ExprKind::Call(_, args) => args.iter().for_each(|a| self.def_refs(&a.value, out)),
            ExprKind::Matrix(rows) => rows.iter().flatten().for_each(|x| self.def_refs(x, out)),
            _ => {}
        }
    }

    fn type_error<T>(&mut self, span: Span, wanted: &str, got: &Value) -> Option<T> {
        let t = self.text(span);
        self.error(span, format!("expected {wanted}, but `{t}` is {}", got.what()));
        None
    }

    /// Lowers a scalar.
    pub(crate) fn scalar(&mut self, e: &ast::Expr) -> Option<(Expr, Dims)> {
        match self.lower(e)? {
            Value::Scalar(s, d) => Some((s, d)),
            other => self.type_error(e.span, "a scalar", &other),
        }
    }

    /// Lowers a scalar that must have dimensions `want`.
    pub(crate) fn scalar_in(&mut self, e: &ast::Expr, want: Dims, what: &str) -> Option<Expr> {
        let (s, d) = self.scalar(e)?;
        if d != want && !is_zero_literal(e) {
            let t = self.text(e.span);
            self.error(e.span, format!("units don't match: {what} must be in {want}, but `{t}` is in {d}"));
            return None;
        }
        Some(s)
    }

    /// Lowers a vector.
    pub(crate) fn vector(&mut self, e: &ast::Expr) -> Option<(VecExpr, Dims)> {
        match self.lower(e)? {
            Value::Vector(v, d) => Some((v, d)),
            other => self.type_error(e.span, "a vector", &other),
        }
    }

    /// Lowers a vector that must have dimensions `want` (the zero vector fits any).
    pub(crate) fn vector_in(&mut self, e: &ast::Expr, want: Dims, what: &str) -> Option<VecExpr> {
        let (v, d) = self.vector(e)?;
        if d != want && !matches!(v, VecExpr::Zero) {
            let t = self.text(e.span);
            self.error(e.span, format!("units don't match: {what} must be in {want}, but `{t}` is in {d}"));
            return None;
        }
        Some(v)
    }

    fn dyadic(&mut self, e: &ast::Expr) -> Option<(DyadExpr, Dims)> {
        match self.lower(e)? {
            Value::Dyadic(v, d) => Some((v, d)),
            other => self.type_error(e.span, "a dyadic", &other),
        }
    }

    /// A frame argument (a body stands for its frame).
    pub(crate) fn frame_arg(&mut self, e: &ast::Expr) -> Option<FrameId> {
        if let ExprKind::Name(n) = &e.kind {
            if let Some(f) = self.frame_named(n.as_str()) {
                return Some(f);
            }
            if !self.scope.contains_key(n.as_str()) && !self.scalar_defs.contains_key(n.as_str()) {
                let hint = self.did_you_mean(n.as_str(), |e| matches!(e, Entity::Frame(_) | Entity::Newtonian(_) | Entity::Body(_)));
                self.error(n.span, format!("unknown frame `{}`{hint}", n.as_str()));
                return None;
            }
        }
        match self.lower(e)? {
            Value::Frame(f) => Some(f),
            Value::Body(b) => Some(self.model.bodies[b.index()].frame),
            other => self.type_error(e.span, "a frame", &other),
        }
    }

    /// A point argument (a body stands for its mass centre).
    pub(crate) fn point_arg(&mut self, e: &ast::Expr) -> Option<PointId> {
        if let ExprKind::Name(n) = &e.kind {
            if let Some(p) = self.point_named(n.as_str()) {
                return Some(p);
            }
            if let Some((Entity::Body(b), _)) = self.geo.get(n.as_str()) {
                return Some(self.model.bodies[b.index()].mass_center);
            }
            if !self.scope.contains_key(n.as_str()) && !self.scalar_defs.contains_key(n.as_str()) {
                let hint = self.did_you_mean(n.as_str(), |e| matches!(e, Entity::Point(_) | Entity::Body(_)));
                self.error(n.span, format!("unknown point `{}`{hint}", n.as_str()));
                return None;
            }
        }
        match self.lower(e)? {
            Value::Point(p) => Some(p),
            Value::Body(b) => Some(self.model.bodies[b.index()].mass_center),
            other => self.type_error(e.span, "a point", &other),
        }
    }

    fn lower_name(&mut self, n: &Name) -> Option<Value> {
        let name = n.as_str();
        match name {
            "t" => return Some(Value::Scalar(Expr::Time, Dims::TIME)),
            "pi" => return Some(Value::Scalar(Expr::Num(std::f64::consts::PI), Dims::NONE)),
            _ => {}
        }
        if let Some((e, _)) = self.scope.get(name).or_else(|| self.geo.get(name)).copied() {
            return Some(match e {
                Entity::Newtonian(f) | Entity::Frame(f) => Value::Frame(f),
                Entity::Body(b) => Value::Body(b),
                Entity::Point(p) => Value::Point(p),
                Entity::Constant(c) => Value::Scalar(Expr::Const(c), self.model.constants[c.index()].dims),
                Entity::Coord(c) => Value::Scalar(Expr::Coord(c), self.model.coordinates[c.index()].dims),
                Entity::Speed(s) => Value::Scalar(Expr::Speed(s), self.model.speeds[s.index()].dims),
                Entity::Input(i) => Value::Scalar(Expr::Input(i), self.model.inputs[i.index()].dims),
                Entity::Reaction(r) => Value::Scalar(Expr::Reaction(r), self.model.reactions[r.index()].dims),
            });
        }
        if self.scalar_defs.contains_key(name) {
            let (s, d) = self.scalar_def(name, n.span)?;
            return Some(Value::Scalar(s, d));
        }
        let mut cands: Vec<&str> = self.scope.keys().chain(self.geo.keys()).map(String::as_str).collect();
        cands.extend(self.scalar_defs.keys().map(String::as_str));
        let hint = match crate::diag::suggest(name, cands) {
            Some(s) => format!("; did you mean `{s}`?"),
            None if self.vector_defs.contains_key(name) => format!("; `{name}>` is a vector"),
            None => String::new(),
        };
        self.error(n.span, format!("unknown name `{name}`{hint}"));
        None
    }

    /// Lowers a named scalar on first use.
    pub(crate) fn scalar_def(&mut self, name: &str, use_span: Span) -> Option<(Expr, Dims)> {
        let def = self.scalar_defs.get(name)?.clone();
        match def.state {
            DefState::Done(id, d) => Some((Expr::Scalar(ScalarId(id)), d)),
            DefState::Failed => None,
            DefState::InProgress => {
                self.error(use_span, format!("`{name}` is defined in terms of itself"));
                self.scalar_defs.get_mut(name)?.state = DefState::Failed;
                None
            }
            DefState::Pending => {
                self.scalar_defs.get_mut(name)?.state = DefState::InProgress;
                let stmts = self.stmts;
                let ast::StmtKind::AssignScalar(a) = &stmts[def.stmt].kind else { unreachable!() };
                self.def_depth += 1;
                if self.def_depth > DEF_DEPTH_RECURSIVE {
                    self.lower_pending_deps(&a.value);
                }
                let res = self.scalar(&a.value);
                self.def_depth -= 1;
                let state = match &res {
                    Some((e, d)) => {
                        // A cycle found inside marks this definition failed already.
                        if self.scalar_defs[name].state == DefState::Failed {
                            DefState::Failed
                        } else {
                            let id = self.model.scalars.len() as u32;
                            self.model.scalars.push(ScalarDef { name: name.to_string(), expr: e.clone(), dims: *d });
                            DefState::Done(id, *d)
                        }
                    }
                    None => DefState::Failed,
                };
                self.scalar_defs.get_mut(name)?.state = state;
                match state {
                    DefState::Done(id, d) => Some((Expr::Scalar(ScalarId(id)), d)),
                    _ => None,
                }
            }
        }
    }

    fn vector_def(&mut self, name: &str, use_span: Span) -> Option<(VecExpr, Dims)> {
        let def = self.vector_defs.get(name)?.clone();
        match def.state {
            DefState::Done(id, d) => Some((VecExpr::Named(VectorId(id)), d)),
            DefState::Failed => None,
            DefState::InProgress => {
                self.error(use_span, format!("`{name}>` is defined in terms of itself"));
                self.vector_defs.get_mut(name)?.state = DefState::Failed;
                None
            }
            DefState::Pending => {
                self.vector_defs.get_mut(name)?.state = DefState::InProgress;
                let stmts = self.stmts;
                let ast::StmtKind::AssignVector(a) = &stmts[def.stmt].kind else { unreachable!() };
                self.def_depth += 1;
                if self.def_depth > DEF_DEPTH_RECURSIVE {
                    self.lower_pending_deps(&a.value);
                }
                let res = self.vector(&a.value);
                self.def_depth -= 1;
                let state = match &res {
                    Some((e, d)) if self.vector_defs[name].state != DefState::Failed => {
                        let id = self.model.vectors.len() as u32;
                        self.model.vectors.push(VectorDef { name: name.to_string(), expr: e.clone() });
                        DefState::Done(id, *d)
                    }
                    _ => DefState::Failed,
                };
                self.vector_defs.get_mut(name)?.state = state;
                match state {
                    DefState::Done(id, d) => Some((VecExpr::Named(VectorId(id)), d)),
                    _ => None,
                }
            }
        }
    }

    fn dyadic_def(&mut self, name: &str, use_span: Span) -> Option<(DyadExpr, Dims)> {
        let def = self.dyadic_defs.get(name)?.clone();
        match def.state {
            DefState::Done(id, d) => Some((DyadExpr::Named(DyadicId(id)), d)),
            DefState::Failed => None,
            DefState::InProgress => {
                self.error(use_span, format!("`{name}>>` is defined in terms of itself"));
                self.dyadic_defs.get_mut(name)?.state = DefState::Failed;
                None
            }
            DefState::Pending => {
                self.dyadic_defs.get_mut(name)?.state = DefState::InProgress;
                let stmts = self.stmts;
                let ast::StmtKind::AssignDyadic(a) = &stmts[def.stmt].kind else { unreachable!() };
                self.def_depth += 1;
                if self.def_depth > DEF_DEPTH_RECURSIVE {
                    self.lower_pending_deps(&a.value);
                }
                let res = self.dyadic(&a.value);
                self.def_depth -= 1;
                let state = match &res {
                    Some((e, d)) if self.dyadic_defs[name].state != DefState::Failed => {
                        let id = self.model.dyadics.len() as u32;
                        self.model.dyadics.push(DyadicDef { name: name.to_string(), expr: e.clone() });
                        DefState::Done(id, *d)
                    }
                    _ => DefState::Failed,
                };
                self.dyadic_defs.get_mut(name)?.state = state;
                match state {
                    DefState::Done(id, d) => Some((DyadExpr::Named(DyadicId(id)), d)),
                    _ => None,
                }
            }
        }
    }

    fn lower_vector_name(&mut self, n: &Name) -> Option<Value> {
        let name = n.as_str();
        if self.vector_defs.contains_key(name) {
            let (v, d) = self.vector_def(name, n.span)?;
            return Some(Value::Vector(v, d));
        }
        // Basis vector: frame name followed by 1, 2 or 3.
        if let Some(last) = name.chars().last() {
            if let Some(axis) = last.to_digit(10).filter(|d| (1..=3).contains(d)) {
                if let Some(f) = self.frame_named(&name[..name.len() - 1]) {
                    return Some(Value::Vector(VecExpr::Basis(f, axis as u8 - 1), Dims::NONE));
                }
            }
        }
        let v = match self.vector_target(n) {
            VectorTarget::Position(a, b) => {
                self.position_uses.push((a, b, n.span));
                (VecExpr::Position(a, b), Dims::LENGTH)
            }
            VectorTarget::Velocity(p, f) => (VecExpr::Velocity(p, f), Dims::VELOCITY),
            VectorTarget::Acceleration(p, f) => (VecExpr::Acceleration(p, f), Dims::ACCELERATION),
            VectorTarget::AngularVelocity(a, b) => (VecExpr::AngularVelocity(a, b), Dims::RATE),
            VectorTarget::AngularAcceleration(a, b) => {
                (VecExpr::AngularAcceleration(a, b), Dims::RATE.div(Dims::TIME))
            }
            VectorTarget::Named => {
                let mut cands: Vec<String> = self.vector_defs.keys().cloned().collect();
                for f in &self.model.frames {
                    for k in 1..=3 {
                        cands.push(format!("{}{k}", f.name));
                    }
                }
                let hint = match crate::diag::suggest(name, cands.iter().map(String::as_str)) {
                    Some(s) => format!("; did you mean `{s}>`?"),
                    None => kinematic_name_hint(name),
                };
                self.error(n.span, format!("unknown vector `{name}>`{hint}"));
                return None;
            }
        };
        Some(Value::Vector(v.0, v.1))
    }

    fn lower_dyadic_name(&mut self, n: &Name) -> Option<Value> {
        let name = n.as_str();
        if self.dyadic_defs.contains_key(name) {
            let (v, d) = self.dyadic_def(name, n.span)?;
            return Some(Value::Dyadic(v, d));
        }
        let hint = match crate::diag::suggest(name, self.dyadic_defs.keys().map(String::as_str)) {
            Some(s) => format!("; did you mean `{s}>>`?"),
            None => String::new(),
        };
        self.error(n.span, format!("unknown dyadic `{name}>>`{hint}"));
        None
    }

    fn lower_derivative(&mut self, n: &Name, order: u8) -> Option<Value> {
        let name = n.as_str();
        let per_t = |d: Dims, k: u8| (0..k).fold(d, |d, _| d.div(Dims::TIME));
        if order > 2 {
            self.error(n.span, "at most two primes (`Q''`) are supported");
            return None;
        }
        if let Some((e, _)) = self.scope.get(name).copied() {
            return Some(match e {
                Entity::Coord(c) => {
                    let d = self.model.coordinates[c.index()].dims;
                    let mut x = Expr::Coord(c);
                    for _ in 0..order {
                        x = Expr::Dt(Box::new(x));
                    }
                    Value::Scalar(x, per_t(d, order))
                }
                Entity::Speed(s) if order == 1 => {
                    Value::Scalar(Expr::SpeedDot(s), per_t(self.model.speeds[s.index()].dims, 1))
                }
                Entity::Input(i) => {
                    Value::Scalar(Expr::InputDot(i, order), per_t(self.model.inputs[i.index()].dims, order))
                }
                Entity::Constant(_) => {
                    self.error(n.span, format!("`{name}` is a constant; its derivative is zero"));
                    return None;
                }
                other => {
                    self.error(n.span, format!("`{name}'` is not defined: `{name}` is {}", other.kind()));
                    return None;
                }
            });
        }
        if self.scalar_defs.contains_key(name) {
            let (mut s, d) = self.scalar_def(name, n.span)?;
            for _ in 0..order {
                s = Expr::Dt(Box::new(s));
            }
            return Some(Value::Scalar(s, per_t(d, order)));
        }
        self.lower_name(n)
    }

    fn lower_binary(&mut self, op: BinOp, a: &ast::Expr, b: &ast::Expr, span: Span) -> Option<Value> {
        let x = self.lower(a);
        let y = self.lower(b);
        let (x, y) = (x?, y?);
        self.combine(op, x, y, (a.span, is_zero_literal(a)), b, span)
    }

    /// A chain `a op b op c ...` (one precedence level), combined left to
    /// right exactly as nested binary operations would be, without recursion
    /// per operand. Up to [`BALANCE_ABOVE`] operands the result is the same
    /// left-leaning tree as `((a op b) op c) ...`; a longer one (generated
    /// models sum thousands of terms) becomes a balanced tree of the same
    /// value, so that nothing downstream recurses thousands of levels deep.
    fn lower_chain(&mut self, first: &ast::Expr, rest: &[(BinOp, ast::Expr)]) -> Option<Value> {
        let mut vals = Vec::with_capacity(rest.len() + 1);
        let mut ok = true;
        for e in std::iter::once(first).chain(rest.iter().map(|(_, e)| e)) {
            match self.lower(e) {
                Some(v) => vals.push(v),
                None => ok = false,
            }
        }
        if !ok {
            return None;
        }
        let long = vals.len() > BALANCE_ABOVE;
        let start = first.span;
        let mut left_end = first.span.end;
        let mut it = vals.iter();
        let v0 = it.next()?;
        let mut acc = if long { shallow(v0) } else { v0.clone() };
        for ((op, b), v) in rest.iter().zip(it) {
            let y = if long { shallow(v) } else { v.clone() };
            let left = (Span { end: left_end, ..start }, left_end == first.span.end && is_zero_literal(first));
            let span = Span { end: b.span.end, ..start };
            acc = self.combine(*op, acc, y, left, b, span)?;
            if long {
                acc = shallow(&acc);
            }
            left_end = b.span.end;
        }
        if !long {
            return Some(acc);
        }
        let ops: Vec<BinOp> = std::iter::once(BinOp::Add).chain(rest.iter().map(|(op, _)| *op)).collect();
        Some(balanced_chain(vals, &ops, acc))
    }

    /// Type and unit rules of one binary operation on lowered operands; `a`
    /// is the left operand's span and whether it is a literal `0`.
    fn combine(&mut self, op: BinOp, x: Value, y: Value, a: (Span, bool), b: &ast::Expr, span: Span) -> Option<Value> {
        let (a_span, a_zero) = a;
        let a = SpanOnly { span: a_span };
        let mismatch = |c: &mut Self, dx: Dims, dy: Dims| {
            let (ta, tb) = (c.text(a.span), c.text(b.span));
            c.error(span, format!("units don't match: `{ta}` is in {dx} but `{tb}` is in {dy}"));
            None
        };
        match op {
            BinOp::Add | BinOp::Sub => {
                let sub = op == BinOp::Sub;
                match (x, y) {
                    (Value::Scalar(p, dp), Value::Scalar(q, dq)) => {
                        let (za, zb) = (a_zero, is_zero_literal(b));
                        if dp != dq && !za && !zb {
                            return mismatch(self, dp, dq);
                        }
                        let dp = if za { dq } else { dp };
                        let e = if sub { Expr::Sub(Box::new(p), Box::new(q)) } else { Expr::Add(Box::new(p), Box::new(q)) };
                        Some(Value::Scalar(e, dp))
                    }
                    (Value::Vector(p, dp), Value::Vector(q, dq)) => {
                        let zero_p = matches!(p, VecExpr::Zero);
                        let zero_q = matches!(q, VecExpr::Zero);
                        if dp != dq && !zero_p && !zero_q {
                            return mismatch(self, dp, dq);
                        }
                        let d = if zero_p { dq } else { dp };
                        let e = if sub {
                            VecExpr::Sub(Box::new(p), Box::new(q))
                        } else {
                            VecExpr::Add(Box::new(p), Box::new(q))
                        };
                        Some(Value::Vector(e, d))
                    }
                    (Value::Dyadic(p, dp), Value::Dyadic(q, dq)) => {
                        if dp != dq {
                            return mismatch(self, dp, dq);
                        }
                        let e = if sub {
                            DyadExpr::Sub(Box::new(p), Box::new(q))
                        } else {
                            DyadExpr::Add(Box::new(p), Box::new(q))
                        };
                        Some(Value::Dyadic(e, dp))
                    }
                    (p, q) => {
                        let (ta, tb) = (self.text(a.span), self.text(b.span));
                        self.error(
                            span,
                            format!("cannot {} {} and {}: `{ta}` and `{tb}`", if sub { "subtract" } else { "add" }, p.what(), q.what()),
                        );
                        None
                    }
                }
            }
            BinOp::Mul => match (x, y) {
                (Value::Scalar(p, dp), Value::Scalar(q, dq)) => {
                    Some(Value::Scalar(Expr::Mul(Box::new(p), Box::new(q)), dp.mul(dq)))
                }
                (Value::Scalar(s, ds), Value::Vector(v, dv)) | (Value::Vector(v, dv), Value::Scalar(s, ds)) => {
                    Some(Value::Vector(VecExpr::Scale(Box::new(s), Box::new(v)), ds.mul(dv)))
                }
                (Value::Scalar(s, ds), Value::Dyadic(v, dv)) | (Value::Dyadic(v, dv), Value::Scalar(s, ds)) => {
                    Some(Value::Dyadic(DyadExpr::Scale(Box::new(s), Box::new(v)), ds.mul(dv)))
                }
                (Value::Vector(..), Value::Vector(..)) => {
                    self.error(span, "cannot multiply two vectors with `*`; use `dot(a, b)` or `cross(a, b)`");
                    None
                }
                (p, q) => {
                    self.error(span, format!("cannot multiply {} by {}", p.what(), q.what()));
                    None
                }
            },
            BinOp::Div => match (x, y) {
                (Value::Scalar(p, dp), Value::Scalar(q, dq)) => {
                    Some(Value::Scalar(Expr::Div(Box::new(p), Box::new(q)), dp.div(dq)))
                }
                (Value::Vector(v, dv), Value::Scalar(s, ds)) => {
                    let inv = Expr::Div(Box::new(Expr::Num(1.0)), Box::new(s));
                    Some(Value::Vector(VecExpr::Scale(Box::new(inv), Box::new(v)), dv.div(ds)))
                }
                (Value::Dyadic(v, dv), Value::Scalar(s, ds)) => {
                    let inv = Expr::Div(Box::new(Expr::Num(1.0)), Box::new(s));
                    Some(Value::Dyadic(DyadExpr::Scale(Box::new(inv), Box::new(v)), dv.div(ds)))
                }
                (Value::Point(_), Value::Point(_)) | (Value::Frame(_) | Value::Body(_), Value::Frame(_) | Value::Body(_)) => {
                    self.error(span, "`A/B` pairs name an action and its reaction; they are only allowed as the first argument of force(), torque(), spring() and damper()");
                    None
                }
                (p, q) => {
                    self.error(span, format!("cannot divide {} by {}", p.what(), q.what()));
                    None
                }
            },
            BinOp::Pow => {
                let (Value::Scalar(p, dp), Value::Scalar(q, dq)) = (x.clone(), y.clone()) else {
                    let v = if matches!(x, Value::Scalar(..)) { y } else { x };
                    self.error(span, format!("`^` needs scalars, not {}", v.what()));
                    return None;
                };
                if !dq.is_none() {
                    let tb = self.text(b.span);
                    self.error(b.span, format!("an exponent must be dimensionless, but `{tb}` is in {dq}"));
                    return None;
                }
                let d = if dp.is_none() {
                    Dims::NONE
                } else {
                    let Some(k) = literal_number(b) else {
                        let ta = self.text(a.span);
                        self.error(b.span, format!("`{ta}` is in {dp}, so its exponent must be a number"));
                        return None;
                    };
                    let d = if k.fract() == 0.0 {
                        dp.powi(k as i32)
                    } else if (k * 2.0).fract() == 0.0 {
                        dp.root(2).and_then(|r| r.powi((k * 2.0) as i32))
                    } else {
                        None
                    };
                    match d {
                        Some(d) => d,
                        None => {
                            self.error(span, format!("{dp} to the power {k} is not a unit"));
                            return None;
                        }
                    }
                };
                Some(Value::Scalar(Expr::Pow(Box::new(p), Box::new(q)), d))
            }
        }
    }

    fn arity(&mut self, name: &str, args: &[Arg], n: std::ops::RangeInclusive<usize>, usage: &str, span: Span) -> bool {
        if let Some(k) = args.iter().find_map(|a| a.keyword.as_ref()) {
            self.error(k.span, format!("`{name}` takes no keyword arguments"));
            return false;
        }
        if !n.contains(&args.len()) {
            let want = if n.start() == n.end() { format!("{}", n.start()) } else { format!("{} to {}", n.start(), n.end()) };
            self.error(span, format!("`{name}` takes {want} argument{} ({usage}), found {}", if *n.end() == 1 { "" } else { "s" }, args.len()));
            return false;
        }
        true
    }

    /// `mass(A, B)` style lists of bodies and particles; none means all.
    pub(crate) fn mass_list(&mut self, args: &[Arg]) -> Option<Vec<MassRef>> {
        if args.is_empty() {
            let mut all: Vec<MassRef> = (0..self.model.bodies.len()).map(|i| MassRef::Body(BodyId(i as u32))).collect();
            all.extend(
                self.model.points.iter().enumerate().filter(|(_, p)| p.mass.is_some()).map(|(i, _)| MassRef::Particle(PointId(i as u32))),
            );
            return Some(all);
        }
        let mut out = Vec::new();
        let mut ok = true;
        for a in args {
            let geo = match &a.value.kind {
                ExprKind::Name(n) => self.geo.get(n.as_str()).map(|(e, _)| *e),
                _ => None,
            };
            let value = match geo {
                Some(Entity::Body(b)) => Some(Value::Body(b)),
                Some(Entity::Point(p)) => Some(Value::Point(p)),
                _ => self.lower(&a.value),
            };
            match value {
                Some(Value::Body(b)) => out.push(MassRef::Body(b)),
                Some(Value::Point(p)) if self.model.points[p.index()].mass.is_some() => out.push(MassRef::Particle(p)),
                Some(other) => {
                    let t = self.text(a.value.span);
                    self.error(a.value.span, format!("expected a body or particle, but `{t}` is {}", other.what()));
                    ok = false;
                }
                None => ok = false,
            }
        }
        ok.then_some(out)
    }

    fn lower_call(&mut self, n: &Name, args: &[Arg], span: Span) -> Option<Value> {
        let name = n.as_str();
        if let Some((f, k)) = Func::from_name(name) {
            if !self.arity(name, args, k..=k, if k == 1 { "x" } else { "y, x" }, span) {
                return None;
            }
            let mut xs = Vec::new();
            let mut dims = Vec::new();
            for a in args {
                let (x, d) = self.scalar(&a.value)?;
                xs.push(x);
                dims.push(d);
            }
            let d = match f {
                Func::Sqrt => match dims[0].root(2) {
                    Some(d) => d,
                    None => {
                        self.error(span, format!("the square root of {} is not a unit", dims[0]));
                        return None;
                    }
                },
                Func::Abs => dims[0],
                Func::Sign => Dims::NONE,
                Func::Atan2 => {
                    if dims[0] != dims[1] {
                        self.error(span, format!("units don't match: atan2 of {} and {}", dims[0], dims[1]));
                        return None;
                    }
                    Dims::NONE
                }
                _ => {
                    if !dims[0].is_none() {
                        let t = self.text(args[0].value.span);
                        self.error(args[0].value.span, format!("`{name}` needs a dimensionless argument (radians), but `{t}` is in {}", dims[0]));
                        return None;
                    }
                    Dims::NONE
                }
            };
            return Some(Value::Scalar(Expr::Call(f, xs), d));
        }
        match name {
            "dot" => {
                if !self.arity(name, args, 2..=3, "a, b or a, D, b", span) {
                    return None;
                }
                let vals: Option<Vec<Value>> = args.iter().map(|a| self.lower(&a.value)).collect();
                match vals?.as_slice() {
                    [Value::Vector(a, da), Value::Vector(b, db)] => {
                        Some(Value::Scalar(Expr::Dot(Box::new(a.clone()), Box::new(b.clone())), da.mul(*db)))
                    }
                    [Value::Dyadic(d, dd), Value::Vector(b, db)] => {
                        Some(Value::Vector(VecExpr::DyadDot(Box::new(d.clone()), Box::new(b.clone())), dd.mul(*db)))
                    }
                    [Value::Vector(a, da), Value::Dyadic(d, dd)] => {
                        Some(Value::Vector(VecExpr::DotDyad(Box::new(a.clone()), Box::new(d.clone())), da.mul(*dd)))
                    }
                    [Value::Vector(a, da), Value::Dyadic(d, dd), Value::Vector(b, db)] => Some(Value::Scalar(
                        Expr::DyadComponent(Box::new(a.clone()), Box::new(d.clone()), Box::new(b.clone())),
                        da.mul(*dd).mul(*db),
                    )),
                    vals => {
                        let kinds: Vec<&str> = vals.iter().map(Value::what).collect();
                        self.error(span, format!("`dot` needs two vectors (or vector, dyadic, vector), found {}", kinds.join(", ")));
                        None
                    }
                }
            }
            "cross" => {
                if !self.arity(name, args, 2..=2, "a, b", span) {
                    return None;
                }
                let a = self.vector(&args[0].value);
                let b = self.vector(&args[1].value);
                let ((a, da), (b, db)) = (a?, b?);
                Some(Value::Vector(VecExpr::Cross(Box::new(a), Box::new(b)), da.mul(db)))
            }
            "outer" => {
                if !self.arity(name, args, 2..=2, "a, b", span) {
                    return None;
                }
                let a = self.vector(&args[0].value);
                let b = self.vector(&args[1].value);
                let ((a, da), (b, db)) = (a?, b?);
                Some(Value::Dyadic(DyadExpr::Outer(Box::new(a), Box::new(b)), da.mul(db)))
            }
            "mag" => {
                if !self.arity(name, args, 1..=1, "v", span) {
                    return None;
                }
                let (v, d) = self.vector(&args[0].value)?;
                Some(Value::Scalar(Expr::Mag(Box::new(v)), d))
            }
            "unitvec" => {
                if !self.arity(name, args, 1..=1, "v", span) {
                    return None;
                }
                let (v, _) = self.vector(&args[0].value)?;
                Some(Value::Vector(VecExpr::Unit(Box::new(v)), Dims::NONE))
            }
            "dt" => {
                if !self.arity(name, args, 1..=2, "scalar, or vector and frame", span) {
                    return None;
                }
                match (self.lower(&args[0].value)?, args.get(1)) {
                    (Value::Scalar(s, d), None) => Some(Value::Scalar(Expr::Dt(Box::new(s)), d.div(Dims::TIME))),
                    (Value::Vector(v, d), Some(f)) => {
                        let f = self.frame_arg(&f.value)?;
                        Some(Value::Vector(VecExpr::Dt(Box::new(v), f), d.div(Dims::TIME)))
                    }
                    (Value::Vector(..), None) => {
                        self.error(span, "the time derivative of a vector needs a frame: `dt(v, N)`");
                        None
                    }
                    (Value::Scalar(..), Some(f)) => {
                        self.error(f.value.span, "a scalar's time derivative takes no frame: `dt(x)`");
                        None
                    }
                    (other, _) => self.type_error(args[0].value.span, "a scalar or vector", &other),
                }
            }
            "ke" | "pe" | "power" => {
                if !self.arity(name, args, 0..=0, "no arguments", span) {
                    return None;
                }
                let (e, d) = match name {
                    "ke" => (Expr::KineticEnergy, Dims::TORQUE),
                    "pe" => (Expr::PotentialEnergy, Dims::TORQUE),
                    _ => (Expr::Power, Dims::TORQUE.div(Dims::TIME)),
                };
                Some(Value::Scalar(e, d))
            }
            "mass" => {
                let list = self.mass_list(args)?;
                Some(Value::Scalar(Expr::TotalMass(list), Dims::MASS))
            }
            "cm" | "inertia" => {
                if args.is_empty() {
                    self.error(span, format!("`{name}` takes a point, then the bodies (none: all of them)"));
                    return None;
                }
                let p = self.point_arg(&args[0].value)?;
                let list = self.mass_list(&args[1..])?;
                if name == "cm" {
                    Some(Value::Vector(VecExpr::CenterOfMass(p, list), Dims::LENGTH))
                } else {
                    Some(Value::Dyadic(DyadExpr::Inertia(p, list), Dims::INERTIA))
                }
            }
            "principal" => {
                if !self.arity(name, args, 2..=2, "dyadic, k", span) {
                    return None;
                }
                let (d, dd) = self.dyadic(&args[0].value)?;
                match literal_number(&args[1].value) {
                    Some(k) if [1.0, 2.0, 3.0].contains(&k) => {
                        Some(Value::Scalar(Expr::Principal(Box::new(d), k as u8 - 1), dd))
                    }
                    _ => {
                        self.error(args[1].value.span, "`principal(D, k)`: k is 1, 2 or 3 (moments in ascending order)");
                        None
                    }
                }
            }
            _ => {
                let hint = match crate::diag::suggest(name, FUNCTIONS.iter().copied()) {
                    Some(s) => format!("; did you mean `{s}`?"),
                    None => String::new(),
                };
                self.error(n.span, format!("unknown function `{name}`{hint}"));
                None
            }
        }
    }
}

/// Named definitions lowered inside one another (on first use) up to this
/// depth recurse; deeper, each one's pending dependencies are lowered first,
/// deepest first, from an explicit stack: a generated chain of thousands
/// (`X{i} = X{i-1} + ...`) then needs no deeper stack than a short one,
/// while ordinary models lower exactly as they always did.
const DEF_DEPTH_RECURSIVE: usize = 16;

/// Chains longer than this are lowered to balanced trees (see
/// `lower_chain`); shorter ones keep the left-to-right tree of the text, so
/// that hand-written models lower exactly as they always did.
const BALANCE_ABOVE: usize = 64;

/// Only a span: what `combine` needs of its left operand.
struct SpanOnly {
    span: Span,
}

/// A stand-in with the same kind and dimensions but a one-node expression, for
/// checking a long chain's types and units without building its left-leaning
/// tree. The zero vector stays itself: it fits any unit.
fn shallow(v: &Value) -> Value {
    match v {
        Value::Scalar(_, d) => Value::Scalar(Expr::Num(1.0), *d),
        Value::Vector(VecExpr::Zero, d) => Value::Vector(VecExpr::Zero, *d),
        Value::Vector(_, d) => Value::Vector(VecExpr::Basis(FrameId(0), 0), *d),
        Value::Dyadic(_, d) => Value::Dyadic(DyadExpr::Named(DyadicId(0)), *d),
        Value::Matrix(_) => Value::Matrix(Vec::new()),
        other => other.clone(),
    }
}

/// The balanced tree of a long chain whose types and units have been checked
/// (`checked` is the stand-in result, for its kind and dimensions). `ops[k]`
/// joins operand `k` to those before it (`ops[0]` is ignored).
fn balanced_chain(vals: Vec<Value>, ops: &[BinOp], checked: Value) -> Value {
    let sum = matches!(ops.get(1), Some(BinOp::Add | BinOp::Sub));
    if sum {
        // Checked: every operand is of the result's kind.
        match checked {
            Value::Scalar(_, d) => {
                let terms: Vec<(bool, Expr)> = vals
                    .into_iter()
                    .zip(ops)
                    .map(|(v, op)| (*op == BinOp::Sub, if let Value::Scalar(e, _) = v { e } else { Expr::Num(0.0) }))
                    .collect();
                Value::Scalar(balance(terms, &|a, b| Expr::Add(Box::new(a), Box::new(b)), &|a, b| Expr::Sub(Box::new(a), Box::new(b))), d)
            }
            Value::Vector(_, d) => {
                let terms: Vec<(bool, VecExpr)> = vals
                    .into_iter()
                    .zip(ops)
                    .map(|(v, op)| (*op == BinOp::Sub, if let Value::Vector(e, _) = v { e } else { VecExpr::Zero }))
                    .collect();
                let add = |a, b| VecExpr::Add(Box::new(a), Box::new(b));
                let sub = |a, b| VecExpr::Sub(Box::new(a), Box::new(b));
                Value::Vector(balance(terms, &add, &sub), d)
            }
            Value::Dyadic(_, d) => {
                let terms: Vec<(bool, DyadExpr)> = vals
                    .into_iter()
                    .zip(ops)
                    .map(|(v, op)| {
                        let e = if let Value::Dyadic(e, _) = v { e } else { DyadExpr::Named(DyadicId(0)) };
                        (*op == BinOp::Sub, e)
                    })
                    .collect();
                let add = |a, b| DyadExpr::Add(Box::new(a), Box::new(b));
                let sub = |a, b| DyadExpr::Sub(Box::new(a), Box::new(b));
                Value::Dyadic(balance(terms, &add, &sub), d)
            }
            other => other,
        }
    } else {
        // A checked product has at most one vector or dyadic factor, never a
        // divisor: the scalars' product (balanced) scales it.
        let mut scalars: Vec<(bool, Expr)> = Vec::new();
        let mut other = None;
        for (v, op) in vals.into_iter().zip(ops) {
            match v {
                Value::Scalar(e, _) => {
                    if scalars.is_empty() && *op == BinOp::Div {
                        scalars.push((false, Expr::Num(1.0)));
                    }
                    scalars.push((*op == BinOp::Div, e));
                }
                v => other = Some(v),
            }
        }
        let mul = |a, b| Expr::Mul(Box::new(a), Box::new(b));
        let div = |a, b| Expr::Div(Box::new(a), Box::new(b));
        let s = if scalars.is_empty() { Expr::Num(1.0) } else { balance(scalars, &mul, &div) };
        match (other, checked) {
            (Some(Value::Vector(v, _)), Value::Vector(_, d)) => Value::Vector(VecExpr::Scale(Box::new(s), Box::new(v)), d),
            (Some(Value::Dyadic(v, _)), Value::Dyadic(_, d)) => Value::Dyadic(DyadExpr::Scale(Box::new(s), Box::new(v)), d),
            (_, Value::Scalar(_, d)) => Value::Scalar(s, d),
            (_, checked) => checked,
        }
    }
}

/// `t0 ± t1 ± t2 ...` (or `* /`) as a tree of depth log2(n): `terms[k].0` says
/// whether term `k` is subtracted (divided); the first term's flag is
/// ignored. Splitting at a subtracted term flips the signs after it:
/// `L - (t_m + ...)` with every later sign reversed.
fn balance<T>(terms: Vec<(bool, T)>, add: &dyn Fn(T, T) -> T, sub: &dyn Fn(T, T) -> T) -> T {
    fn go<T>(terms: &mut Vec<Option<T>>, flags: &[bool], lo: usize, hi: usize, flip: bool, add: &dyn Fn(T, T) -> T, sub: &dyn Fn(T, T) -> T) -> T {
        if hi - lo == 1 {
            return terms[lo].take().expect("each term used once");
        }
        let mid = lo + (hi - lo) / 2;
        let left = go(terms, flags, lo, mid, flip, add, sub);
        if flags[mid] != flip {
            let right = go(terms, flags, mid, hi, !flip, add, sub);
            sub(left, right)
        } else {
            let right = go(terms, flags, mid, hi, flip, add, sub);
            add(left, right)
        }
    }
    let flags: Vec<bool> = terms.iter().map(|(f, _)| *f).collect();
    let n = terms.len();
    let mut slots: Vec<Option<T>> = terms.into_iter().map(|(_, t)| Some(t)).collect();
    go(&mut slots, &flags, 0, n, false, add, sub)
}

/// The value of a plain number literal (possibly negated).
pub(crate) fn literal_number(e: &ast::Expr) -> Option<f64> {
    match &e.kind {
        ExprKind::Number(v) => Some(*v),
        ExprKind::Neg(x) => literal_number(x).map(|v| -v),
        _ => None,
    }
}

fn kinematic_name_hint(name: &str) -> String {
    for (p, what) in [("P_", "points"), ("V_", "a point and a frame"), ("A_", "a point and a frame"), ("W_", "frames"), ("ALF_", "frames")] {
        if name.starts_with(p) {
            return format!("; `{p}X_Y>` needs {what} X and Y declared");
        }
    }
    String::new()
}

/// A literal `0`, which fits any unit (`U3 = 0`, `x + 0`).
pub(crate) fn is_zero_literal(e: &ast::Expr) -> bool {
    match &e.kind {
        ExprKind::Number(v) => *v == 0.0,
        ExprKind::Neg(x) => is_zero_literal(x),
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::balance;

    /// The balanced tree has the value of the left-to-right one, for every
    /// pattern of signs (exact here: small integers).
    #[test]
    fn balanced_chains_keep_their_value() {
        for n in 1..80usize {
            for pattern in [0u64, u64::MAX, 0x5555_5555_5555_5555, 0x0f0f_1234_f0f0_4321, 0x8000_0000_0000_0001] {
                let terms: Vec<(bool, f64)> = (0..n).map(|k| (pattern >> (k % 64) & 1 == 1, (k * 7 % 13) as f64 + 1.0)).collect();
                let expect = terms.iter().skip(1).fold(terms[0].1, |acc, (sub, x)| if *sub { acc - x } else { acc + x });
                let got = balance(terms.clone(), &|a, b| a + b, &|a, b| a - b);
                assert_eq!(got, expect, "n = {n}, pattern {pattern:#x}");
                // Products: powers of two divide exactly.
                let terms: Vec<(bool, f64)> = terms.iter().map(|(d, x)| (*d, 2f64.powi(*x as i32 % 5))).collect();
                let expect = terms.iter().skip(1).fold(terms[0].1, |acc, (div, x)| if *div { acc / x } else { acc * x });
                assert_eq!(balance(terms, &|a, b| a * b, &|a, b| a / b), expect, "n = {n}");
            }
        }
    }
}
