//! A hash-consed expression DAG with simplification on construction.
//!
//! Expressions live in an [`Arena`] as nodes with typed ids; children are always
//! created before their parents, so ids are a topological order. Every node is
//! interned: building the same expression twice gives the same id, which makes
//! common subexpressions shared for free and equality an id comparison.
//!
//! Nodes are kept in a canonical form so that algebraically trivial identities
//! hold structurally:
//! - sums are `k + Σ cᵢ·tᵢ` with numeric `k`, `cᵢ` and *monic* terms `tᵢ`
//!   (not numbers, not sums, products with coefficient 1), sorted by id, like
//!   terms merged (`2x + 3x = 5x`, `x - x = 0`);
//! - products are `c · Π bᵢ^eᵢ` with integer exponents, sorted and merged
//!   (`x·x⁻¹ = 1`); a numeric factor distributes over a sum;
//! - numbers fold (`sin(0) = 0`, `2·3 = 6`), `sin(-x) = -sin(x)`,
//!   `cos(-x) = cos(x)`, and `c·R·sin²x + c·R·cos²x = c·R`.
//!
//! There is no expansion of products of sums: it rarely pays in multibody
//! kinematics and destroys sharing.

use rustc_hash::FxHashMap;
use std::hash::{Hash, Hasher};

/// An expression in an [`Arena`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ExprId(pub(crate) u32);

impl ExprId {
    /// Position in the arena (a topological order).
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// The symbols expressions are built from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Sym {
    /// Time.
    Time,
    /// A model constant.
    Const(u32),
    /// A generalized coordinate.
    Coord(u32),
    /// A generalized speed.
    Speed(u32),
    /// A generalized speed's time derivative.
    SpeedDot(u32),
    /// A specified input.
    Input(u32),
    /// A specified input's derivative of order ≥ 1.
    InputDot(u32, u8),
    /// An unknown reaction.
    Reaction(u32),
    /// A constraint multiplier, by its row among all constraints' residuals
    /// (model order); solved with the motion in each variant.
    Multiplier(u32),
    /// A temporary: the value of an earlier binding of a [`crate::program::Program`].
    Temp(u32),
}

impl Sym {
    fn bloom(self) -> u64 {
        let (tag, i): (u64, u64) = match self {
            Sym::Time => (0, 0),
            Sym::Const(i) => (1, i.into()),
            Sym::Coord(i) => (2, i.into()),
            Sym::Speed(i) => (3, i.into()),
            Sym::SpeedDot(i) => (4, i.into()),
            Sym::Input(i) => (5, i.into()),
            Sym::InputDot(i, k) => (6, u64::from(i) * 7 + u64::from(k)),
            Sym::Reaction(i) => (7, i.into()),
            Sym::Temp(i) => (8, i.into()),
            Sym::Multiplier(i) => (9, i.into()),
        };
        let h = (tag.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ i.wrapping_mul(0xC2B2_AE3D_27D4_EB4F)).rotate_left(29);
        1u64 << (h.wrapping_mul(0x1656_67B1_9E37_79F9) >> 58)
    }
}

/// Functions of one argument.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum F1 {
    /// sin
    Sin,
    /// cos
    Cos,
    /// tan
    Tan,
    /// asin
    Asin,
    /// acos
    Acos,
    /// atan
    Atan,
    /// exp
    Exp,
    /// natural logarithm
    Log,
    /// square root
    Sqrt,
    /// absolute value
    Abs,
    /// sign: -1, 0 or 1
    Sign,
}

impl F1 {
    /// Numeric value.
    pub fn apply(self, x: f64) -> f64 {
        match self {
            F1::Sin => x.sin(),
            F1::Cos => x.cos(),
            F1::Tan => x.tan(),
            F1::Asin => x.asin(),
            F1::Acos => x.acos(),
            F1::Atan => x.atan(),
            F1::Exp => x.exp(),
            F1::Log => x.ln(),
            F1::Sqrt => x.sqrt(),
            F1::Abs => x.abs(),
            F1::Sign => gsim_system::sign(x),
        }
    }

    /// Source name.
    pub fn name(self) -> &'static str {
        match self {
            F1::Sin => "sin",
            F1::Cos => "cos",
            F1::Tan => "tan",
            F1::Asin => "asin",
            F1::Acos => "acos",
            F1::Atan => "atan",
            F1::Exp => "exp",
            F1::Log => "log",
            F1::Sqrt => "sqrt",
            F1::Abs => "abs",
            F1::Sign => "sign",
        }
    }
}

/// A node. Numbers are stored as bits so nodes can be hashed.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Node {
    /// A number (never `-0.0`).
    Num(u64),
    /// A symbol.
    Sym(Sym),
    /// `k + Σ cᵢ·tᵢ`.
    Add {
        /// Constant term (bits).
        k: u64,
        /// Monic terms and their coefficients (bits), sorted by term id.
        terms: Box<[(ExprId, u64)]>,
    },
    /// `c · Π bᵢ^eᵢ`.
    Mul {
        /// Coefficient (bits).
        c: u64,
        /// Bases and integer exponents, sorted by base id.
        factors: Box<[(ExprId, i32)]>,
    },
    /// `base ^ exponent` for exponents that are not integers.
    Pow(ExprId, ExprId),
    /// A function of one argument.
    F1(F1, ExprId),
    /// `atan2(y, x)`.
    Atan2(ExprId, ExprId),
    /// The `k`-th smallest eigenvalue of the symmetric matrix with entries
    /// `[a11, a22, a33, a12, a23, a31]`.
    Eig3(u8, [ExprId; 6]),
}

/// Sums with more terms than this are not flattened into enclosing sums.
pub const FLATTEN_MAX: usize = 4;

/// Products with more factors than this are not flattened into enclosing products.
pub const MUL_FLATTEN_MAX: usize = 2;

fn bits(v: f64) -> u64 {
    if v == 0.0 { 0 } else if v.is_nan() { f64::NAN.to_bits() } else { v.to_bits() }
}

/// The most expression nodes a derivation may build (about 4 GB with the
/// hash-consing map): golfer6 needs well under a million, a 64-segment chain
/// a few million.
pub const MAX_NODES: usize = 40_000_000;

/// The arena of interned nodes.
pub struct Arena {
    nodes: Vec<Node>,
    bloom: Vec<u64>,
    map: FxHashMap<Node, ExprId>,
    pub(crate) diff_memo: FxHashMap<(ExprId, Sym), ExprId>,
    zero: ExprId,
    one: ExprId,
}

impl Default for Arena {
    fn default() -> Self {
        Arena::new()
    }
}

impl std::fmt::Debug for Arena {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Arena({} nodes)", self.nodes.len())
    }
}

impl Arena {
    /// An empty arena (holding 0 and 1).
    pub fn new() -> Arena {
        let mut a = Arena {
            nodes: Vec::new(),
            bloom: Vec::new(),
            map: FxHashMap::default(),
            diff_memo: FxHashMap::default(),
            zero: ExprId(0),
            one: ExprId(0),
        };
        a.zero = a.intern(Node::Num(0));
        a.one = a.intern(Node::Num(1f64.to_bits()));
        a
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Fails when the arena holds more than [`MAX_NODES`] nodes: a model
    /// that large would exhaust memory before its equations are done.
    pub fn check_size(&self) -> Result<(), crate::DeriveError> {
        self.check_size_within(MAX_NODES)
    }

    fn check_size_within(&self, limit: usize) -> Result<(), crate::DeriveError> {
        if self.nodes.len() > limit {
            return Err(crate::DeriveError::TooLarge { nodes: self.nodes.len() });
        }
        Ok(())
    }

    /// Whether the arena holds only the constants it starts with.
    pub fn is_empty(&self) -> bool {
        self.nodes.len() <= 2
    }

    /// The node of an id.
    pub fn node(&self, e: ExprId) -> &Node {
        &self.nodes[e.index()]
    }

    /// Whether `e` may depend on `s` (false means it certainly does not).
    pub fn may_depend(&self, e: ExprId, s: Sym) -> bool {
        self.bloom[e.index()] & s.bloom() != 0
    }

    fn intern(&mut self, node: Node) -> ExprId {
        if let Some(&id) = self.map.get(&node) {
            return id;
        }
        let bloom = match &node {
            Node::Num(_) => 0,
            Node::Sym(s) => s.bloom(),
            Node::Add { terms, .. } => terms.iter().fold(0, |b, (t, _)| b | self.bloom[t.index()]),
            Node::Mul { factors, .. } => factors.iter().fold(0, |b, (t, _)| b | self.bloom[t.index()]),
            Node::Pow(a, b) | Node::Atan2(a, b) => self.bloom[a.index()] | self.bloom[b.index()],
            Node::F1(_, a) => self.bloom[a.index()],
            Node::Eig3(_, xs) => xs.iter().fold(0, |b, t| b | self.bloom[t.index()]),
        };
        let id = ExprId(u32::try_from(self.nodes.len()).expect("expression arena overflow"));
        self.nodes.push(node.clone());
        self.bloom.push(bloom);
        self.map.insert(node, id);
        id
    }

    /// The number 0.
    pub fn zero(&self) -> ExprId {
        self.zero
    }

    /// The number 1.
    pub fn one(&self) -> ExprId {
        self.one
    }

    /// A number.
    pub fn num(&mut self, v: f64) -> ExprId {
        self.intern(Node::Num(bits(v)))
    }

    /// A symbol.
    pub fn sym(&mut self, s: Sym) -> ExprId {
        self.intern(Node::Sym(s))
    }

    /// The value of a number node.
    pub fn as_num(&self, e: ExprId) -> Option<f64> {
        match self.node(e) {
            Node::Num(b) => Some(f64::from_bits(*b)),
            _ => None,
        }
    }

    /// Whether `e` is the number 0.
    pub fn is_zero(&self, e: ExprId) -> bool {
        e == self.zero
    }

    /// `a + b`.
    pub fn add(&mut self, a: ExprId, b: ExprId) -> ExprId {
        if a == self.zero {
            return b;
        }
        if b == self.zero {
            return a;
        }
        self.sum_terms(vec![(a, 1.0), (b, 1.0)], 0.0)
    }

    /// `a - b`.
    pub fn sub(&mut self, a: ExprId, b: ExprId) -> ExprId {
        if b == self.zero {
            return a;
        }
        self.sum_terms(vec![(a, 1.0), (b, -1.0)], 0.0)
    }

    /// `-a`.
    pub fn neg(&mut self, a: ExprId) -> ExprId {
        self.scale(-1.0, a)
    }

    /// `c · a`.
    pub fn scale(&mut self, c: f64, a: ExprId) -> ExprId {
        if c == 1.0 {
            return a;
        }
        self.sum_terms(vec![(a, c)], 0.0)
    }

    /// `Σ items`.
    pub fn sum(&mut self, items: impl IntoIterator<Item = ExprId>) -> ExprId {
        let terms: Vec<(ExprId, f64)> = items.into_iter().filter(|&e| e != self.zero).map(|e| (e, 1.0)).collect();
        match terms.len() {
            0 => self.zero,
            1 => terms[0].0,
            _ => self.sum_terms(terms, 0.0),
        }
    }

    /// `a · b`.
    pub fn mul(&mut self, a: ExprId, b: ExprId) -> ExprId {
        if a == self.zero || b == self.zero {
            return self.zero;
        }
        if a == self.one {
            return b;
        }
        if b == self.one {
            return a;
        }
        if let Some(v) = self.as_num(a) {
            return self.scale(v, b);
        }
        if let Some(v) = self.as_num(b) {
            return self.scale(v, a);
        }
        self.product(vec![(a, 1), (b, 1)], 1.0)
    }

    /// `Π items`.
    pub fn product(&mut self, factors: Vec<(ExprId, i32)>, c: f64) -> ExprId {
        let mut c = c;
        let mut acc: Vec<(ExprId, i32)> = Vec::with_capacity(factors.len());
        for (b, e) in factors {
            if e == 0 {
                continue;
            }
            match self.node(b) {
                Node::Num(v) => c *= f64::from_bits(*v).powi(e),
                // As with sums: small products merge, large ones stay whole so
                // that a shared product is computed once.
                Node::Mul { c: c2, factors: fs } if fs.len() <= MUL_FLATTEN_MAX || f64::from_bits(*c2) != 1.0 => {
                    c *= f64::from_bits(*c2).powi(e);
                    for &(b2, e2) in fs.iter() {
                        acc.push((b2, e2.saturating_mul(e)));
                    }
                }
                _ => acc.push((b, e)),
            }
        }
        if c == 0.0 {
            return self.zero;
        }
        acc.sort_unstable_by_key(|(b, _)| *b);
        let mut merged: Vec<(ExprId, i32)> = Vec::with_capacity(acc.len());
        for (b, e) in acc {
            match merged.last_mut() {
                Some((lb, le)) if *lb == b => *le = le.saturating_add(e),
                _ => merged.push((b, e)),
            }
        }
        merged.retain(|(_, e)| *e != 0);
        match merged.as_slice() {
            [] => self.num(c),
            [(b, 1)] => {
                let b = *b;
                if c == 1.0 { b } else { self.sum_terms(vec![(b, c)], 0.0) }
            }
            _ => {
                if c != 1.0 {
                    // Keep the coefficient outside so the monic product is shared.
                    self.intern(Node::Mul { c: bits(c), factors: merged.into_boxed_slice() })
                } else {
                    self.intern(Node::Mul { c: bits(1.0), factors: merged.into_boxed_slice() })
                }
            }
        }
    }

    /// `a / b`.
    pub fn div(&mut self, a: ExprId, b: ExprId) -> ExprId {
        if let Some(v) = self.as_num(b) {
            return self.scale(1.0 / v, a);
        }
        let inv = self.powi(b, -1);
        self.mul(a, inv)
    }

    /// `a ^ n`.
    pub fn powi(&mut self, a: ExprId, n: i32) -> ExprId {
        match n {
            0 => self.one,
            1 => a,
            _ => self.product(vec![(a, n)], 1.0),
        }
    }

    /// `a ^ b`.
    pub fn pow(&mut self, a: ExprId, b: ExprId) -> ExprId {
        if let Some(v) = self.as_num(b) {
            if v.fract() == 0.0 && v.abs() < 1e9 {
                return self.powi(a, v as i32);
            }
            if v == 0.5 {
                return self.f1(F1::Sqrt, a);
            }
            if let Some(x) = self.as_num(a) {
                return self.num(x.powf(v));
            }
        }
        if a == self.one {
            return self.one;
        }
        self.intern(Node::Pow(a, b))
    }

    /// `f(a)`.
    pub fn f1(&mut self, f: F1, a: ExprId) -> ExprId {
        if let Some(v) = self.as_num(a) {
            return self.num(f.apply(v));
        }
        if let (F1::Sin | F1::Cos | F1::Tan | F1::Abs, Some(c)) = (f, self.negative_coefficient(a)) {
            let pos = self.scale(-1.0, a);
            let _ = c;
            let inner = self.f1(f, pos);
            return match f {
                F1::Sin | F1::Tan => self.neg(inner),
                _ => inner,
            };
        }
        self.intern(Node::F1(f, a))
    }

    /// `Some(c)` when `a` is `c·t` with `c < 0` (a single scaled term).
    fn negative_coefficient(&self, a: ExprId) -> Option<f64> {
        match self.node(a) {
            Node::Mul { c, .. } if f64::from_bits(*c) < 0.0 => Some(f64::from_bits(*c)),
            Node::Add { k: 0, terms } if terms.len() == 1 && f64::from_bits(terms[0].1) < 0.0 => {
                Some(f64::from_bits(terms[0].1))
            }
            _ => None,
        }
    }

    /// `sin(a)`.
    pub fn sin(&mut self, a: ExprId) -> ExprId {
        self.f1(F1::Sin, a)
    }

    /// `cos(a)`.
    pub fn cos(&mut self, a: ExprId) -> ExprId {
        self.f1(F1::Cos, a)
    }

    /// `sqrt(a)`.
    pub fn sqrt(&mut self, a: ExprId) -> ExprId {
        self.f1(F1::Sqrt, a)
    }

    /// `atan2(y, x)`.
    pub fn atan2(&mut self, y: ExprId, x: ExprId) -> ExprId {
        if let (Some(a), Some(b)) = (self.as_num(y), self.as_num(x)) {
            return self.num(a.atan2(b));
        }
        self.intern(Node::Atan2(y, x))
    }

    /// The `k`-th smallest eigenvalue (0-based) of a symmetric 3×3 matrix.
    pub fn eig3(&mut self, k: u8, m: [ExprId; 6]) -> ExprId {
        if let Some(v) = m.iter().map(|&x| self.as_num(x)).collect::<Option<Vec<f64>>>() {
            let e = gsim_system::sym3_eigenvalues([[v[0], v[3], v[5]], [v[3], v[1], v[4]], [v[5], v[4], v[2]]]);
            return self.num(e[k as usize]);
        }
        self.intern(Node::Eig3(k, m))
    }

    /// A product with coefficient 1 (or the lone factor) for a factor list.
    fn monic(&mut self, factors: &[(ExprId, i32)]) -> ExprId {
        match factors {
            [] => self.one,
            [(b, 1)] => *b,
            _ => self.intern(Node::Mul { c: bits(1.0), factors: factors.to_vec().into_boxed_slice() }),
        }
    }

    /// The canonical sum `k + Σ cᵢ·tᵢ`.
    pub(crate) fn sum_terms(&mut self, terms: Vec<(ExprId, f64)>, k: f64) -> ExprId {
        let mut k = k;
        let mut acc: Vec<(ExprId, f64)> = Vec::with_capacity(terms.len() + 4);
        for (t, c) in terms {
            self.push_term(t, c, &mut acc, &mut k);
        }
        self.finish_sum(acc, k)
    }

    fn push_term(&mut self, t: ExprId, c: f64, acc: &mut Vec<(ExprId, f64)>, k: &mut f64) {
        if c == 0.0 {
            return;
        }
        match self.node(t) {
            Node::Num(v) => *k += c * f64::from_bits(*v),
            // Small sums merge into the sum being built (so that `(a + b) - a`
            // cancels); large ones stay whole, so a shared sum is computed once
            // instead of being re-added inside every sum that uses it.
            Node::Add { k: k2, terms } if terms.len() <= FLATTEN_MAX || f64::from_bits(*k2) != 0.0 && terms.len() <= 2 * FLATTEN_MAX => {
                *k += c * f64::from_bits(*k2);
                acc.extend(terms.iter().map(|&(u, cu)| (u, c * f64::from_bits(cu))));
            }
            Node::Mul { c: c2, factors } if f64::from_bits(*c2) != 1.0 => {
                let c2 = f64::from_bits(*c2);
                let factors = factors.clone();
                let m = self.monic(&factors);
                acc.push((m, c * c2));
            }
            _ => acc.push((t, c)),
        }
    }

    fn finish_sum(&mut self, mut acc: Vec<(ExprId, f64)>, k: f64) -> ExprId {
        acc.sort_unstable_by_key(|(t, _)| *t);
        let mut merged: Vec<(ExprId, f64)> = Vec::with_capacity(acc.len());
        for (t, c) in acc {
            match merged.last_mut() {
                Some((lt, lc)) if *lt == t => *lc += c,
                _ => merged.push((t, c)),
            }
        }
        merged.retain(|(_, c)| *c != 0.0);
        let mut k = k;
        if merged.len() >= 2 && self.pythagoras(&mut merged, &mut k) {
            return self.sum_terms(merged, k);
        }
        match merged.as_slice() {
            [] => self.num(k),
            [(t, c)] if k == 0.0 => {
                let (t, c) = (*t, *c);
                if c == 1.0 {
                    return t;
                }
                match self.node(t) {
                    Node::Mul { factors, .. } => {
                        let factors = factors.clone();
                        self.intern(Node::Mul { c: bits(c), factors })
                    }
                    _ => self.intern(Node::Mul { c: bits(c), factors: vec![(t, 1)].into_boxed_slice() }),
                }
            }
            _ => {
                let terms: Box<[(ExprId, u64)]> = merged.iter().map(|&(t, c)| (t, bits(c))).collect();
                self.intern(Node::Add { k: bits(k), terms })
            }
        }
    }

    /// `c·R·sin²x + c·R·cos²x → c·R`. Returns whether anything changed.
    fn pythagoras(&mut self, terms: &mut Vec<(ExprId, f64)>, k: &mut f64) -> bool {
        // (argument, rest-of-product) → (index, coefficient) for sin² and cos² terms.
        let mut sin2: FxHashMap<(ExprId, ExprId), (usize, f64)> = FxHashMap::default();
        let mut cos2: Vec<(ExprId, ExprId, usize, f64)> = Vec::new();
        for (i, &(t, c)) in terms.iter().enumerate() {
            let factors: Vec<(ExprId, i32)> = match self.node(t) {
                Node::Mul { factors, .. } => factors.to_vec(),
                _ => continue,
            };
            for (j, &(b, e)) in factors.iter().enumerate() {
                if e != 2 {
                    continue;
                }
                if let Node::F1(f @ (F1::Sin | F1::Cos), x) = *self.node(b) {
                    let mut rest = factors.clone();
                    rest.remove(j);
                    let r = self.monic(&rest);
                    if f == F1::Sin {
                        sin2.insert((x, r), (i, c));
                    } else {
                        cos2.push((x, r, i, c));
                    }
                }
            }
        }
        let mut remove: Vec<usize> = Vec::new();
        let mut add: Vec<(ExprId, f64)> = Vec::new();
        for (x, r, i, c) in cos2 {
            if let Some(&(j, cs)) = sin2.get(&(x, r)) {
                if cs == c && !remove.contains(&i) && !remove.contains(&j) {
                    remove.push(i);
                    remove.push(j);
                    add.push((r, c));
                }
            }
        }
        if remove.is_empty() {
            return false;
        }
        remove.sort_unstable();
        for i in remove.into_iter().rev() {
            terms.remove(i);
        }
        for (r, c) in add {
            if r == self.one {
                *k += c;
            } else {
                terms.push((r, c));
            }
        }
        true
    }

    /// The symbols `e` depends on (exactly), in order.
    pub fn symbols(&self, e: ExprId) -> std::collections::BTreeSet<Sym> {
        let mut out = std::collections::BTreeSet::new();
        let mut seen = rustc_hash::FxHashSet::default();
        let mut stack = vec![e];
        while let Some(x) = stack.pop() {
            if !seen.insert(x) {
                continue;
            }
            match &self.nodes[x.index()] {
                Node::Num(_) => {}
                Node::Sym(s) => {
                    out.insert(*s);
                }
                Node::Add { terms, .. } => stack.extend(terms.iter().map(|t| t.0)),
                Node::Mul { factors, .. } => stack.extend(factors.iter().map(|t| t.0)),
                Node::Pow(a, b) | Node::Atan2(a, b) => stack.extend([*a, *b]),
                Node::F1(_, a) => stack.push(*a),
                Node::Eig3(_, m) => stack.extend(m.iter().copied()),
            }
        }
        out
    }

    /// Evaluates every node, children first.
    pub fn eval_all(&self, env: &mut dyn FnMut(Sym) -> f64) -> Vec<f64> {
        let mut v = vec![0.0; self.nodes.len()];
        for i in 0..self.nodes.len() {
            v[i] = match &self.nodes[i] {
                Node::Num(b) => f64::from_bits(*b),
                Node::Sym(s) => env(*s),
                Node::Add { k, terms } => {
                    terms.iter().fold(f64::from_bits(*k), |acc, &(t, c)| acc + f64::from_bits(c) * v[t.index()])
                }
                Node::Mul { c, factors } => {
                    factors.iter().fold(f64::from_bits(*c), |acc, &(b, e)| acc * v[b.index()].powi(e))
                }
                Node::Pow(a, b) => v[a.index()].powf(v[b.index()]),
                Node::F1(f, a) => f.apply(v[a.index()]),
                Node::Atan2(y, x) => v[y.index()].atan2(v[x.index()]),
                Node::Eig3(k, m) => {
                    let x = m.map(|e| v[e.index()]);
                    gsim_system::sym3_eigenvalues([[x[0], x[3], x[5]], [x[3], x[1], x[4]], [x[5], x[4], x[2]]])[*k as usize]
                }
            };
        }
        v
    }

    /// Evaluates one expression (and what it needs), memoizing into `memo`.
    pub fn eval(&self, e: ExprId, env: &mut dyn FnMut(Sym) -> f64, memo: &mut FxHashMap<ExprId, f64>) -> f64 {
        if let Some(v) = memo.get(&e) {
            return *v;
        }
        let v = match &self.nodes[e.index()] {
            Node::Num(b) => f64::from_bits(*b),
            Node::Sym(s) => env(*s),
            Node::Add { k, terms } => {
                let mut acc = f64::from_bits(*k);
                for &(t, c) in terms.iter() {
                    acc += f64::from_bits(c) * self.eval(t, env, memo);
                }
                acc
            }
            Node::Mul { c, factors } => {
                let mut acc = f64::from_bits(*c);
                for &(b, p) in factors.iter() {
                    acc *= self.eval(b, env, memo).powi(p);
                }
                acc
            }
            Node::Pow(a, b) => self.eval(*a, env, memo).powf(self.eval(*b, env, memo)),
            Node::F1(f, a) => f.apply(self.eval(*a, env, memo)),
            Node::Atan2(y, x) => self.eval(*y, env, memo).atan2(self.eval(*x, env, memo)),
            Node::Eig3(k, m) => {
                let x: Vec<f64> = m.iter().map(|&e| self.eval(e, env, memo)).collect();
                gsim_system::sym3_eigenvalues([[x[0], x[3], x[5]], [x[3], x[1], x[4]], [x[5], x[4], x[2]]])[*k as usize]
            }
        };
        memo.insert(e, v);
        v
    }

    /// The expression as text (a tree; for tests and small expressions).
    pub fn display(&self, e: ExprId, sym: &dyn Fn(Sym) -> String) -> String {
        match &self.nodes[e.index()] {
            Node::Num(b) => fmt_num(f64::from_bits(*b)),
            Node::Sym(s) => sym(*s),
            Node::Add { k, terms } => {
                let mut s = String::new();
                let k = f64::from_bits(*k);
                if k != 0.0 {
                    s.push_str(&fmt_num(k));
                }
                for (i, &(t, c)) in terms.iter().enumerate() {
                    let c = f64::from_bits(c);
                    let body = self.display(t, sym);
                    let (neg, mag) = (c < 0.0, c.abs());
                    if i > 0 || k != 0.0 {
                        s.push_str(if neg { " - " } else { " + " });
                    } else if neg {
                        s.push('-');
                    }
                    if mag != 1.0 {
                        s.push_str(&fmt_num(mag));
                        s.push('*');
                    }
                    s.push_str(&body);
                }
                format!("({s})")
            }
            Node::Mul { c, factors } => {
                let c = f64::from_bits(*c);
                let mut parts: Vec<String> = Vec::new();
                if c != 1.0 {
                    parts.push(fmt_num(c));
                }
                for &(b, p) in factors.iter() {
                    let body = self.display(b, sym);
                    parts.push(if p == 1 { body } else { format!("{body}^{p}") });
                }
                parts.join("*")
            }
            Node::Pow(a, b) => format!("{}^({})", self.display(*a, sym), self.display(*b, sym)),
            Node::F1(f, a) => format!("{}({})", f.name(), self.display(*a, sym)),
            Node::Atan2(y, x) => format!("atan2({}, {})", self.display(*y, sym), self.display(*x, sym)),
            Node::Eig3(k, m) => {
                let xs: Vec<String> = m.iter().map(|&x| self.display(x, sym)).collect();
                format!("eig{}({})", k + 1, xs.join(", "))
            }
        }
    }
}

fn fmt_num(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 { format!("{}", v as i64) } else { format!("{v}") }
}

/// A hasher-friendly wrapper so `f64` keys can be used in maps by bits.
#[derive(Clone, Copy, Debug)]
pub struct F64Key(pub f64);

impl PartialEq for F64Key {
    fn eq(&self, o: &Self) -> bool {
        bits(self.0) == bits(o.0)
    }
}
impl Eq for F64Key {}
impl Hash for F64Key {
    fn hash<H: Hasher>(&self, h: &mut H) {
        bits(self.0).hash(h);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn show(a: &Arena, e: ExprId) -> String {
        a.display(e, &|s| match s {
            Sym::Coord(i) => format!("q{i}"),
            Sym::Speed(i) => format!("u{i}"),
            other => format!("{other:?}"),
        })
    }

    #[test]
    fn an_arena_past_its_limit_is_a_derivation_error() {
        let mut a = Arena::new();
        let x = a.sym(Sym::Coord(0));
        let _ = a.add(x, x);
        let n = a.len();
        assert!(a.check_size_within(n).is_ok());
        let e = a.check_size_within(n - 1).unwrap_err();
        assert!(matches!(e, crate::DeriveError::TooLarge { nodes } if nodes == n), "{e:?}");
        assert!(e.to_string().contains("memory bound"), "{e}");
        assert!(a.check_size().is_ok());
    }

    #[test]
    fn canonical_sums_and_products() {
        let mut a = Arena::new();
        let x = a.sym(Sym::Coord(0));
        let y = a.sym(Sym::Coord(1));
        let s1 = a.add(x, y);
        let s2 = a.add(y, x);
        assert_eq!(s1, s2, "commutative");
        let d = a.sub(s1, s2);
        assert!(a.is_zero(d), "x + y - (y + x) = 0");
        let two_x = a.add(x, x);
        let three_x = a.scale(3.0, x);
        let five_x = a.add(two_x, three_x);
        assert_eq!(show(&a, five_x), "5*q0");
        let xi = a.powi(x, -1);
        let one = a.mul(x, xi);
        assert_eq!(one, a.one());
        let xy = a.mul(x, y);
        let yx = a.mul(y, x);
        assert_eq!(xy, yx);
        let sq = a.mul(x, x);
        assert_eq!(show(&a, sq), "q0^2");
    }

    #[test]
    fn trig_rules() {
        let mut a = Arena::new();
        let x = a.sym(Sym::Coord(0));
        let y = a.sym(Sym::Coord(1));
        let s = a.sin(x);
        let c = a.cos(x);
        let s2 = a.powi(s, 2);
        let c2 = a.powi(c, 2);
        let s2y = a.mul(s2, y);
        let c2y = a.mul(c2, y);
        let t1 = a.scale(3.0, s2y);
        let t2 = a.scale(3.0, c2y);
        let sum = a.add(t1, t2);
        let expect = a.scale(3.0, y);
        assert_eq!(sum, expect, "3y sin² + 3y cos² = 3y");
        let id = a.add(s2, c2);
        assert_eq!(id, a.one());
        let nx = a.neg(x);
        let sn = a.sin(nx);
        let minus_s = a.neg(s);
        assert_eq!(sn, minus_s);
        let cn = a.cos(nx);
        assert_eq!(cn, c);
        let z = a.zero();
        let s0 = a.sin(z);
        assert!(a.is_zero(s0));
    }

    #[test]
    fn eval_agrees_with_structure() {
        let mut a = Arena::new();
        let x = a.sym(Sym::Coord(0));
        let y = a.sym(Sym::Speed(0));
        let sx = a.sin(x);
        let e1 = a.mul(sx, y);
        let e2 = a.div(e1, x);
        let e3 = a.sub(e2, y);
        let mut env = |s: Sym| match s {
            Sym::Coord(_) => 0.7,
            _ => -1.3,
        };
        let v = a.eval_all(&mut env);
        let expect = 0.7f64.sin() * -1.3 / 0.7 + 1.3;
        assert!((v[e3.index()] - expect).abs() < 1e-15);
    }
}
