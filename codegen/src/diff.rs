//! Exact differentiation: partial derivatives with respect to a symbol, and
//! total time derivatives through the kinematic differential equations.
//!
//! Both are one chain-rule walk over the DAG that differs only in what a leaf
//! symbol differentiates to; results are memoized per node, so differentiating
//! many expressions that share subexpressions costs each shared part once.

use crate::expr::{Arena, ExprId, F1, Node, Sym};
use rustc_hash::FxHashMap;

impl Arena {
    /// `∂e/∂s`.
    pub fn diff(&mut self, e: ExprId, s: Sym) -> ExprId {
        if !self.may_depend(e, s) {
            return self.zero();
        }
        if let Some(&d) = self.diff_memo.get(&(e, s)) {
            return d;
        }
        let one = self.one();
        let zero = self.zero();
        let mut leaf = |_: &mut Arena, x: Sym| if x == s { one } else { zero };
        let mut memo = FxHashMap::default();
        let d = self.chain(e, &mut leaf, &mut memo, Some(s));
        // Keep what we learnt about subexpressions too.
        for (k, v) in memo {
            self.diff_memo.insert((k, s), v);
        }
        d
    }

    /// A derivative by the chain rule: `leaf(x)` is the derivative of symbol
    /// `x`. With `only`, subexpressions that cannot depend on it are 0.
    pub(crate) fn chain(
        &mut self,
        e: ExprId,
        leaf: &mut dyn FnMut(&mut Arena, Sym) -> ExprId,
        memo: &mut FxHashMap<ExprId, ExprId>,
        only: Option<Sym>,
    ) -> ExprId {
        if let Some(s) = only {
            if !self.may_depend(e, s) {
                return self.zero();
            }
        }
        if let Some(&d) = memo.get(&e) {
            return d;
        }
        let node = self.node(e).clone();
        let d = match node {
            Node::Num(_) => self.zero(),
            Node::Sym(x) => leaf(self, x),
            Node::Add { terms, .. } => {
                let mut parts = Vec::with_capacity(terms.len());
                for &(t, c) in terms.iter() {
                    let dt = self.chain(t, leaf, memo, only);
                    if !self.is_zero(dt) {
                        parts.push((dt, f64::from_bits(c)));
                    }
                }
                self.sum_terms(parts, 0.0)
            }
            Node::Mul { c, factors } => {
                let c = f64::from_bits(c);
                let mut parts = Vec::new();
                for i in 0..factors.len() {
                    let (b, p) = factors[i];
                    let db = self.chain(b, leaf, memo, only);
                    if self.is_zero(db) {
                        continue;
                    }
                    let mut fs: Vec<(ExprId, i32)> = factors.to_vec();
                    fs[i].1 = p - 1;
                    fs.push((db, 1));
                    let term = self.product(fs, c * f64::from(p));
                    parts.push((term, 1.0));
                }
                self.sum_terms(parts, 0.0)
            }
            Node::Pow(b, x) => {
                // d(b^x) = b^x (x' ln b + x b'/b)
                let db = self.chain(b, leaf, memo, only);
                let dx = self.chain(x, leaf, memo, only);
                let lnb = self.f1(F1::Log, b);
                let t1 = self.mul(dx, lnb);
                let xb = self.div(x, b);
                let t2 = self.mul(xb, db);
                let inner = self.add(t1, t2);
                self.mul(e, inner)
            }
            Node::F1(f, a) => {
                let da = self.chain(a, leaf, memo, only);
                if self.is_zero(da) {
                    self.zero()
                } else {
                    let outer = self.f1_derivative(f, a, e);
                    self.mul(outer, da)
                }
            }
            Node::Atan2(y, x) => {
                let dy = self.chain(y, leaf, memo, only);
                let dx = self.chain(x, leaf, memo, only);
                let a = self.mul(x, dy);
                let b = self.mul(y, dx);
                let num = self.sub(a, b);
                let x2 = self.powi(x, 2);
                let y2 = self.powi(y, 2);
                let den = self.add(x2, y2);
                self.div(num, den)
            }
            // Eigenvalues are mass-property queries; the checker keeps them out of
            // derivatives. NaN rather than a panic if one slips through.
            Node::Eig3(..) => self.num(f64::NAN),
        };
        memo.insert(e, d);
        d
    }

    /// `f'(a)`, given `fa = f(a)`.
    pub(crate) fn f1_derivative(&mut self, f: F1, a: ExprId, fa: ExprId) -> ExprId {
        match f {
            F1::Sin => self.cos(a),
            F1::Cos => {
                let s = self.sin(a);
                self.neg(s)
            }
            F1::Tan => {
                let t2 = self.powi(fa, 2);
                let one = self.one();
                self.add(one, t2)
            }
            F1::Asin | F1::Acos => {
                let a2 = self.powi(a, 2);
                let one = self.one();
                let r = self.sub(one, a2);
                let s = self.sqrt(r);
                let inv = self.powi(s, -1);
                if f == F1::Asin { inv } else { self.neg(inv) }
            }
            F1::Atan => {
                let a2 = self.powi(a, 2);
                let one = self.one();
                let d = self.add(one, a2);
                self.powi(d, -1)
            }
            F1::Exp => fa,
            F1::Log => self.powi(a, -1),
            F1::Sqrt => {
                let inv = self.powi(fa, -1);
                self.scale(0.5, inv)
            }
            F1::Abs => self.f1(F1::Sign, a),
            F1::Sign => self.zero(),
        }
    }

    /// Replaces symbols: `map(x)` is the replacement of `x`, or `None` to keep
    /// it. Memoized in `memo` (reuse it for one substitution over many roots).
    pub fn subs(
        &mut self,
        e: ExprId,
        map: &dyn Fn(Sym) -> Option<ExprId>,
        memo: &mut FxHashMap<ExprId, ExprId>,
    ) -> ExprId {
        if let Some(&r) = memo.get(&e) {
            return r;
        }
        let node = self.node(e).clone();
        let r = match node {
            Node::Num(_) => e,
            Node::Sym(x) => map(x).unwrap_or(e),
            Node::Add { k, terms } => {
                let mut changed = false;
                let mut out = Vec::with_capacity(terms.len());
                for &(t, c) in terms.iter() {
                    let nt = self.subs(t, map, memo);
                    changed |= nt != t;
                    out.push((nt, f64::from_bits(c)));
                }
                if changed { self.sum_terms(out, f64::from_bits(k)) } else { e }
            }
            Node::Mul { c, factors } => {
                let mut changed = false;
                let mut out = Vec::with_capacity(factors.len());
                for &(b, p) in factors.iter() {
                    let nb = self.subs(b, map, memo);
                    changed |= nb != b;
                    out.push((nb, p));
                }
                if changed { self.product(out, f64::from_bits(c)) } else { e }
            }
            Node::Pow(a, b) => {
                let (na, nb) = (self.subs(a, map, memo), self.subs(b, map, memo));
                if (na, nb) == (a, b) { e } else { self.pow(na, nb) }
            }
            Node::F1(f, a) => {
                let na = self.subs(a, map, memo);
                if na == a { e } else { self.f1(f, na) }
            }
            Node::Atan2(y, x) => {
                let (ny, nx) = (self.subs(y, map, memo), self.subs(x, map, memo));
                if (ny, nx) == (y, x) { e } else { self.atan2(ny, nx) }
            }
            Node::Eig3(k, m) => {
                let nm = m.map(|x| self.subs(x, map, memo));
                if nm == m { e } else { self.eig3(k, nm) }
            }
        };
        memo.insert(e, r);
        r
    }
}

/// Total time derivatives with coordinates' rates given by the kinematic
/// equations, speeds' rates as `SpeedDot` symbols (or zero), and specified
/// inputs' rates as `InputDot` symbols.
pub struct TimeDerivative {
    /// `q̇ᵢ` for each coordinate.
    pub qdot: Vec<ExprId>,
    /// Whether speeds' rates are symbols (`true`) or zero.
    pub speed_rates: bool,
    memo: FxHashMap<ExprId, ExprId>,
}

impl TimeDerivative {
    /// A derivative operator with the given kinematic equations.
    pub fn new(qdot: Vec<ExprId>, speed_rates: bool) -> TimeDerivative {
        TimeDerivative { qdot, speed_rates, memo: FxHashMap::default() }
    }

    /// `de/dt`.
    pub fn dt(&mut self, a: &mut Arena, e: ExprId) -> ExprId {
        let qdot = &self.qdot;
        let rates = self.speed_rates;
        let mut leaf = |a: &mut Arena, s: Sym| match s {
            Sym::Time => a.one(),
            Sym::Const(_) | Sym::Reaction(_) | Sym::Multiplier(_) => a.zero(),
            Sym::Coord(i) => qdot[i as usize],
            Sym::Speed(i) => {
                if rates {
                    a.sym(Sym::SpeedDot(i))
                } else {
                    a.zero()
                }
            }
            // Accelerations' rates never enter the equations of motion, and
            // temporaries only appear after differentiation is done.
            Sym::SpeedDot(_) | Sym::Temp(_) => a.num(f64::NAN),
            Sym::Input(i) => a.sym(Sym::InputDot(i, 1)),
            Sym::InputDot(i, k) => a.sym(Sym::InputDot(i, k.saturating_add(1))),
        };
        a.chain(e, &mut leaf, &mut self.memo, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_of_elementary_functions() {
        let mut a = Arena::new();
        let x = a.sym(Sym::Coord(0));
        let y = a.sym(Sym::Coord(1));
        let sx = a.sin(x);
        let e = a.mul(sx, y); // y sin x
        let dx = a.diff(e, Sym::Coord(0));
        let cx = a.cos(x);
        let expect = a.mul(cx, y);
        assert_eq!(dx, expect);
        let dy = a.diff(e, Sym::Coord(1));
        assert_eq!(dy, sx);
        let dz = a.diff(e, Sym::Coord(2));
        assert!(a.is_zero(dz));
    }

    #[test]
    fn time_derivative_uses_kinematic_equations() {
        let mut a = Arena::new();
        let q = a.sym(Sym::Coord(0));
        let u = a.sym(Sym::Speed(0));
        let s = a.sin(q);
        let e = a.mul(s, u); // u sin q, with q' = u
        let mut d = TimeDerivative::new(vec![u], true);
        let de = d.dt(&mut a, e);
        let ud = a.sym(Sym::SpeedDot(0));
        let c = a.cos(q);
        let u2 = a.powi(u, 2);
        let t1 = a.mul(c, u2);
        let t2 = a.mul(s, ud);
        let expect = a.add(t1, t2);
        assert_eq!(de, expect);
    }
}
