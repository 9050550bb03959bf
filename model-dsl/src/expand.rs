//! Loop unrolling, name interpolation and declaration ranges.
//!
//! After this pass every name is literal: `for i = 2:4 ... end` is replaced by
//! three copies of its body with `{i}`, `{i-1}` evaluated, and a declaration
//! like `speeds U{10}` or `points CM{1:6}A` becomes one item per name. Spans
//! keep pointing at the template text, so an error in the third iteration
//! points at the loop body.

use crate::ast::*;
use crate::diag::Diagnostics;
use crate::source::Span;
use std::collections::HashMap;

/// Largest number of names a range or loop may produce, to keep a typo such as
/// `U{100000000}` from exhausting memory.
const MAX_EXPANSION: i64 = 10_000;

/// Expands loops, interpolations and ranges.
pub fn expand(stmts: Vec<Stmt>, diags: &mut Diagnostics) -> Vec<Stmt> {
    let mut out = Vec::with_capacity(stmts.len());
    let mut env = HashMap::new();
    let mut budget = MAX_EXPANSION * 10;
    for s in stmts {
        expand_stmt(s, &mut env, diags, &mut out, &mut budget);
    }
    out
}

type Env = HashMap<String, i64>;

fn expand_stmt(stmt: Stmt, env: &mut Env, diags: &mut Diagnostics, out: &mut Vec<Stmt>, budget: &mut i64) {
    let span = stmt.span;
    match stmt.kind {
        StmtKind::For { var, lo, hi, body } => {
            let (Some(lo), Some(hi)) = (eval(&lo, env, span, diags), eval(&hi, env, span, diags)) else {
                return;
            };
            // Checked: bounds near `i64::MAX` must not wrap around to a small count.
            let count = hi.checked_sub(lo).and_then(|n| n.checked_add(1));
            if count.is_none_or(|n| n > MAX_EXPANSION) || *budget <= 0 {
                diags.error(span, format!("loop `{var} = {lo}:{hi}` is too long (at most {MAX_EXPANSION} iterations)"));
                return;
            }
            if env.contains_key(&var) {
                diags.error(span, format!("loop variable `{var}` is already in use by an enclosing loop"));
                return;
            }
            for i in lo..=hi {
                *budget -= 1;
                env.insert(var.clone(), i);
                for s in &body {
                    expand_stmt(s.clone(), env, diags, out, budget);
                }
            }
            env.remove(&var);
        }
        StmtKind::Declare { kind, items } => {
            let mut new_items = Vec::new();
            for item in items {
                for name in expand_decl_name(&item.name, env, diags) {
                    new_items.push(DeclItem {
                        name,
                        unit: item.unit.clone(),
                        value: item.value.as_ref().map(|e| expr(e, env, diags)),
                    });
                }
            }
            out.push(Stmt { kind: StmtKind::Declare { kind, items: new_items }, ..stmt });
        }
        kind => {
            let kind = stmt_kind(kind, env, diags);
            out.push(Stmt { kind, span, redefine: stmt.redefine });
        }
    }
}

fn stmt_kind(kind: StmtKind, env: &Env, d: &mut Diagnostics) -> StmtKind {
    let n = |x: &Name, d: &mut Diagnostics| name(x, env, d);
    let a = |x: &Assign, d: &mut Diagnostics| Assign { name: name(&x.name, env, d), value: expr(&x.value, env, d) };
    match kind {
        StmtKind::Mass(items) => StmtKind::Mass(items.iter().map(|x| a(x, d)).collect()),
        StmtKind::Inertia { body, values } => {
            StmtKind::Inertia { body: n(&body, d), values: values.iter().map(|e| expr(e, env, d)).collect() }
        }
        StmtKind::Lock { name: nm, speed, value, held_by } => StmtKind::Lock {
            name: n(&nm, d),
            speed: expr(&speed, env, d),
            value: expr(&value, env, d),
            held_by: n(&held_by, d),
        },
        StmtKind::Variant { name: nm, locks } => {
            StmtKind::Variant { name: n(&nm, d), locks: locks.iter().map(|x| n(x, d)).collect() }
        }
        StmtKind::InitialVariant(nm) => StmtKind::InitialVariant(n(&nm, d)),
        StmtKind::Output(items) => {
            StmtKind::Output(items.iter().map(|(nm, e)| (n(nm, d), e.as_ref().map(|e| expr(e, env, d)))).collect())
        }
        StmtKind::Parameters { name: nm, name_span, items } => {
            StmtKind::Parameters { name: nm, name_span, items: items.iter().map(|x| a(x, d)).collect() }
        }
        StmtKind::Constrain { name: nm, lhs, rhs, frame } => StmtKind::Constrain {
            name: n(&nm, d),
            lhs: expr(&lhs, env, d),
            rhs: expr(&rhs, env, d),
            frame: frame.as_ref().map(|f| n(f, d)),
        },
        StmtKind::Limit { name: nm, args } => {
            StmtKind::Limit { name: n(&nm, d), args: args.iter().map(|x| a(x, d)).collect() }
        }
        StmtKind::Actuator { name: nm, args } => {
            StmtKind::Actuator { name: n(&nm, d), args: args.iter().map(|x| a(x, d)).collect() }
        }
        StmtKind::Command { name: nm, args } => {
            StmtKind::Command { name: n(&nm, d), args: args.iter().map(|x| arg(x, env, d)).collect() }
        }
        StmtKind::Kindiff { coord, order, value } => {
            StmtKind::Kindiff { coord: n(&coord, d), order, value: expr(&value, env, d) }
        }
        StmtKind::AssignVector(x) => StmtKind::AssignVector(a(&x, d)),
        StmtKind::AssignDyadic(x) => StmtKind::AssignDyadic(a(&x, d)),
        StmtKind::AssignScalar(x) => StmtKind::AssignScalar(a(&x, d)),
        k @ (StmtKind::Include(_) | StmtKind::For { .. } | StmtKind::Declare { .. }) => k,
    }
}

fn arg(a: &Arg, env: &Env, d: &mut Diagnostics) -> Arg {
    Arg { keyword: a.keyword.as_ref().map(|k| name(k, env, d)), value: expr(&a.value, env, d) }
}

fn expr(e: &Expr, env: &Env, d: &mut Diagnostics) -> Expr {
    let kind = match &e.kind {
        ExprKind::Name(n) => ExprKind::Name(name(n, env, d)),
        ExprKind::Vector(n) => ExprKind::Vector(name(n, env, d)),
        ExprKind::Dyadic(n) => ExprKind::Dyadic(name(n, env, d)),
        ExprKind::Derivative(n, o) => ExprKind::Derivative(name(n, env, d), *o),
        ExprKind::Neg(x) => ExprKind::Neg(Box::new(expr(x, env, d))),
        ExprKind::Binary(op, x, y) => ExprKind::Binary(*op, Box::new(expr(x, env, d)), Box::new(expr(y, env, d))),
        ExprKind::Chain(x, rest) => {
            ExprKind::Chain(Box::new(expr(x, env, d)), rest.iter().map(|(op, y)| (*op, expr(y, env, d))).collect())
        }
        ExprKind::Call(n, args) => ExprKind::Call(name(n, env, d), args.iter().map(|a| arg(a, env, d)).collect()),
        ExprKind::Matrix(rows) => {
            ExprKind::Matrix(rows.iter().map(|r| r.iter().map(|x| expr(x, env, d)).collect()).collect())
        }
        ExprKind::Set(names) => ExprKind::Set(names.iter().map(|n| name(n, env, d)).collect()),
        k @ (ExprKind::Number(_) | ExprKind::Quantity(..) | ExprKind::ZeroVector | ExprKind::Str(_)) => k.clone(),
    };
    Expr { kind, span: e.span }
}

/// A name outside a declaration: every brace must be an interpolation.
fn name(n: &Name, env: &Env, d: &mut Diagnostics) -> Name {
    let mut text = String::new();
    for part in &n.parts {
        match part {
            NamePart::Lit(s) => text.push_str(s),
            NamePart::Brace { lo, hi, span } => {
                if hi.is_some() || !lo.has_var() {
                    d.error(*span, "a range like `{1:3}` or `{3}` can only be used in a declaration");
                    text.push_str("_");
                    continue;
                }
                match eval(lo, env, *span, d) {
                    Some(v) => text.push_str(&v.to_string()),
                    None => text.push('_'),
                }
            }
        }
    }
    Name::lit(text, n.span)
}

/// A declared name: braces without loop variables are ranges (`U{3}` is
/// `U1, U2, U3`; `CM{2:3}A` is `CM2A, CM3A`).
fn expand_decl_name(n: &Name, env: &Env, d: &mut Diagnostics) -> Vec<Name> {
    let mut prefixes = vec![String::new()];
    for part in &n.parts {
        match part {
            NamePart::Lit(s) => prefixes.iter_mut().for_each(|p| p.push_str(s)),
            NamePart::Brace { lo, hi, span } if lo.has_var() || hi.as_ref().is_some_and(IntExpr::has_var) => {
                if hi.is_some() {
                    d.error(*span, "a range in a declaration cannot use a loop variable");
                    return Vec::new();
                }
                let Some(v) = eval(lo, env, *span, d) else { return Vec::new() };
                prefixes.iter_mut().for_each(|p| p.push_str(&v.to_string()));
            }
            NamePart::Brace { lo, hi, span } => {
                let Some(a) = eval(lo, env, *span, d) else { return Vec::new() };
                let (first, last) = match hi {
                    Some(h) => match eval(h, env, *span, d) {
                        Some(b) => (a, b),
                        None => return Vec::new(),
                    },
                    None => (1, a),
                };
                if last < first {
                    d.error(*span, format!("empty range `{{{first}:{last}}}`"));
                    return Vec::new();
                }
                // Checked: `{0-7:9223372036854775807}` must not wrap around to a
                // small (or negative) count and then allocate without bound.
                let count = last.checked_sub(first).and_then(|n| n.checked_add(1));
                if count.and_then(|n| n.checked_mul(prefixes.len() as i64)).is_none_or(|n| n > MAX_EXPANSION) {
                    d.error(*span, format!("range is too long (at most {MAX_EXPANSION} names)"));
                    return Vec::new();
                }
                prefixes = prefixes
                    .iter()
                    .flat_map(|p| (first..=last).map(move |i| format!("{p}{i}")))
                    .collect();
            }
        }
    }
    prefixes.into_iter().map(|t| Name::lit(t, n.span)).collect()
}

fn eval(e: &IntExpr, env: &Env, span: Span, d: &mut Diagnostics) -> Option<i64> {
    Some(match e {
        IntExpr::Lit(v) => *v,
        IntExpr::Var(v, s) => match env.get(v) {
            Some(x) => *x,
            None => {
                d.error(*s, format!("`{v}` is not a loop variable here"));
                return None;
            }
        },
        IntExpr::Add(a, b) => overflow(eval(a, env, span, d)?.checked_add(eval(b, env, span, d)?), span, d)?,
        IntExpr::Sub(a, b) => overflow(eval(a, env, span, d)?.checked_sub(eval(b, env, span, d)?), span, d)?,
        IntExpr::Mul(a, b) => overflow(eval(a, env, span, d)?.checked_mul(eval(b, env, span, d)?), span, d)?,
    })
}

/// Reports an overflowed integer operation. Every overflow gets an error: a
/// silent `None` would drop the loop or the name without telling anyone.
fn overflow(v: Option<i64>, span: Span, d: &mut Diagnostics) -> Option<i64> {
    if v.is_none() {
        d.error(span, "integer overflow");
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parse::parse_file;
    use crate::source::FileId;

    fn names(text: &str) -> (Vec<String>, Diagnostics) {
        let mut d = Diagnostics::new();
        let s = expand(parse_file(FileId(0), text, &mut d), &mut d);
        let mut out = Vec::new();
        for st in &s {
            match &st.kind {
                StmtKind::Declare { items, .. } => out.extend(items.iter().map(|i| i.name.as_str().to_string())),
                StmtKind::AssignScalar(a) => out.push(a.name.as_str().to_string()),
                StmtKind::Command { args, .. } => {
                    for a in args {
                        if let ExprKind::Name(n) = &a.value.kind {
                            out.push(n.as_str().to_string());
                        }
                    }
                }
                _ => {}
            }
        }
        (out, d)
    }

    #[test]
    fn ranges_and_loops() {
        let (n, d) = names("speeds U{3}\npoints CM{2:3}A\nfor i = 2:3\n  simprot(S{i-1}, S{i}, 3, Q{2*i})\nend\n");
        assert!(d.is_empty(), "{d:?}");
        assert_eq!(n, ["U1", "U2", "U3", "CM2A", "CM3A", "S1", "S2", "Q4", "S2", "S3", "Q6"]);
    }

    #[test]
    fn misuse_is_reported() {
        let (_, d) = names("X{3} = 1\nY{j} = 2\nspeeds U{0}\n");
        assert_eq!(d.len(), 3, "{d:?}");
    }
}
