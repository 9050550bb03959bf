//! Linearization: a [`Program`] becomes a [`Tape`], a straight-line list of
//! scalar operations in SSA form (operation `i` writes register `i`).
//!
//! Common subexpressions are already shared in the DAG; the tape keeps that
//! sharing (each node is computed once) and drops what the requested outputs
//! do not need. Both the interpreter and the Rust emitter consume the tape,
//! so they execute the same operations in the same order.

use crate::expr::{Arena, ExprId, F1, Node, Sym};
use crate::program::Program;
use rustc_hash::FxHashMap;

/// One operation; operands are register numbers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Op {
    /// Input slot.
    Input(u32),
    /// A constant.
    Const(f64),
    /// `a + b`
    Add(u32, u32),
    /// `a - b`
    Sub(u32, u32),
    /// `a * b`
    Mul(u32, u32),
    /// `a / b`
    Div(u32, u32),
    /// `-a`
    Neg(u32),
    /// `a^n`
    Powi(u32, i32),
    /// `a^b`
    Pow(u32, u32),
    /// `f(a)`
    F1(F1, u32),
    /// `atan2(y, x)`
    Atan2(u32, u32),
    /// `k`-th eigenvalue of a symmetric 3×3 matrix `[a11, a22, a33, a12, a23, a31]`.
    Eig3(u8, [u32; 6]),
}

impl Op {
    /// Whether the operation is arithmetic (not a load).
    pub fn is_arith(&self) -> bool {
        !matches!(self, Op::Input(_) | Op::Const(_))
    }
}

/// Where each input symbol is read from.
pub trait InputSlots {
    /// The input slot of a symbol, or `None` if it cannot be an input.
    fn slot(&self, s: Sym) -> Option<u32>;
}

/// A straight-line program over registers.
#[derive(Clone, Debug, Default)]
pub struct Tape {
    /// The operations.
    pub ops: Vec<Op>,
    /// Registers holding the outputs.
    pub outputs: Vec<u32>,
    /// Number of input slots.
    pub n_inputs: usize,
    /// Operations the same outputs would take as trees (no sharing).
    pub tree_ops: f64,
    /// The first `prefix_ops` operations compute the first `prefix_outputs`
    /// outputs (see [`Tape::build_grouped`]).
    pub prefix_ops: usize,
    /// Outputs computed by the prefix.
    pub prefix_outputs: usize,
}

/// Why a program could not be linearized.
#[derive(Clone, Debug, PartialEq)]
pub struct TapeError(pub String);

impl Tape {
    /// Number of arithmetic operations.
    pub fn arith_ops(&self) -> usize {
        self.ops.iter().filter(|o| o.is_arith()).count()
    }

    /// Linearizes the first `n_outputs` outputs of `p`.
    pub fn build(ar: &Arena, p: &Program, n_outputs: usize, slots: &dyn InputSlots, n_inputs: usize) -> Result<Tape, TapeError> {
        Self::build_grouped(ar, p, n_outputs, n_outputs, slots, n_inputs)
    }

    /// Linearizes the first `n_outputs` outputs of `p` so that the operations
    /// of the first `n_first` outputs come first: that prefix alone is a tape
    /// for them (the right-hand side is a prefix of the full evaluation, so
    /// the two share their code and agree to the last bit).
    pub fn build_grouped(
        ar: &Arena,
        p: &Program,
        n_first: usize,
        n_outputs: usize,
        slots: &dyn InputSlots,
        n_inputs: usize,
    ) -> Result<Tape, TapeError> {
        let mut b = TapeBuilder {
            ar,
            p,
            slots,
            ops: Vec::new(),
            reg: FxHashMap::default(),
            consts: FxHashMap::default(),
            temp_reg: vec![None; p.bindings.len()],
            tree: FxHashMap::default(),
            temp_tree: vec![None; p.bindings.len()],
        };
        let mut outputs = Vec::with_capacity(n_outputs);
        let mut tree_ops = 0.0;
        let mut prefix_ops = 0;
        for (i, &o) in p.outputs[..n_outputs].iter().enumerate() {
            if i == n_first {
                prefix_ops = b.ops.len();
            }
            outputs.push(b.emit(o)?);
            tree_ops += b.tree_size(o);
        }
        if n_first >= n_outputs {
            prefix_ops = b.ops.len();
        }
        Ok(Tape { ops: b.ops, outputs, n_inputs, tree_ops, prefix_ops, prefix_outputs: n_first.min(n_outputs) })
    }

    /// The tape of the first group of outputs alone.
    pub fn prefix(&self) -> Tape {
        Tape {
            ops: self.ops[..self.prefix_ops].to_vec(),
            outputs: self.outputs[..self.prefix_outputs].to_vec(),
            n_inputs: self.n_inputs,
            tree_ops: f64::NAN,
            prefix_ops: self.prefix_ops,
            prefix_outputs: self.prefix_outputs,
        }
    }
}

struct TapeBuilder<'a> {
    ar: &'a Arena,
    p: &'a Program,
    slots: &'a dyn InputSlots,
    ops: Vec<Op>,
    reg: FxHashMap<ExprId, u32>,
    consts: FxHashMap<u64, u32>,
    temp_reg: Vec<Option<u32>>,
    tree: FxHashMap<ExprId, f64>,
    temp_tree: Vec<Option<f64>>,
}

impl TapeBuilder<'_> {
    fn push(&mut self, op: Op) -> u32 {
        self.ops.push(op);
        (self.ops.len() - 1) as u32
    }

    fn konst(&mut self, v: f64) -> u32 {
        let key = v.to_bits();
        if let Some(&r) = self.consts.get(&key) {
            return r;
        }
        let r = self.push(Op::Const(v));
        self.consts.insert(key, r);
        r
    }

    /// `c · x` with the cheapest operation.
    fn scaled(&mut self, c: f64, x: u32) -> u32 {
        if c == 1.0 {
            x
        } else if c == -1.0 {
            self.push(Op::Neg(x))
        } else {
            let k = self.konst(c);
            self.push(Op::Mul(k, x))
        }
    }

    fn power(&mut self, x: u32, e: i32) -> u32 {
        match e {
            1 => x,
            2 => self.push(Op::Mul(x, x)),
            3 => {
                let x2 = self.push(Op::Mul(x, x));
                self.push(Op::Mul(x2, x))
            }
            _ => self.push(Op::Powi(x, e)),
        }
    }

    fn emit(&mut self, e: ExprId) -> Result<u32, TapeError> {
        if let Some(&r) = self.reg.get(&e) {
            return Ok(r);
        }
        // Iterative post-order to stay clear of deep recursion on long chains.
        let mut stack: Vec<(ExprId, bool)> = vec![(e, false)];
        while let Some((x, ready)) = stack.pop() {
            if self.reg.contains_key(&x) {
                continue;
            }
            if !ready {
                stack.push((x, true));
                for c in self.children(x) {
                    if !self.reg.contains_key(&c) {
                        stack.push((c, false));
                    }
                }
                continue;
            }
            let r = self.emit_node(x)?;
            self.reg.insert(x, r);
        }
        Ok(self.reg[&e])
    }

    fn children(&self, e: ExprId) -> Vec<ExprId> {
        match self.ar.node(e) {
            Node::Num(_) => vec![],
            Node::Sym(Sym::Temp(k)) => vec![self.p.bindings[*k as usize]],
            Node::Sym(_) => vec![],
            Node::Add { terms, .. } => terms.iter().rev().map(|(t, _)| *t).collect(),
            Node::Mul { factors, .. } => factors.iter().rev().map(|(b, _)| *b).collect(),
            Node::Pow(a, b) | Node::Atan2(a, b) => vec![*b, *a],
            Node::F1(_, a) => vec![*a],
            Node::Eig3(_, m) => m.iter().rev().copied().collect(),
        }
    }

    fn emit_node(&mut self, e: ExprId) -> Result<u32, TapeError> {
        let r = |b: &Self, x: ExprId| b.reg[&x];
        Ok(match self.ar.node(e).clone() {
            Node::Num(v) => self.konst(f64::from_bits(v)),
            Node::Sym(Sym::Temp(k)) => {
                let reg = r(self, self.p.bindings[k as usize]);
                self.temp_reg[k as usize] = Some(reg);
                reg
            }
            Node::Sym(s) => match self.slots.slot(s) {
                Some(slot) => self.push(Op::Input(slot)),
                None => return Err(TapeError(format!("symbol {s:?} is not an input of this program"))),
            },
            Node::Add { k, terms } => {
                let k = f64::from_bits(k);
                let mut acc: Option<u32> = if k != 0.0 { Some(self.konst(k)) } else { None };
                for &(t, c) in terms.iter() {
                    let c = f64::from_bits(c);
                    let x = r(self, t);
                    acc = Some(match acc {
                        None => self.scaled(c, x),
                        Some(a) if c == 1.0 => self.push(Op::Add(a, x)),
                        Some(a) if c == -1.0 => self.push(Op::Sub(a, x)),
                        Some(a) if c < 0.0 => {
                            let y = self.scaled(-c, x);
                            self.push(Op::Sub(a, y))
                        }
                        Some(a) => {
                            let y = self.scaled(c, x);
                            self.push(Op::Add(a, y))
                        }
                    });
                }
                acc.expect("a sum has terms")
            }
            Node::Mul { c, factors } => {
                let c = f64::from_bits(c);
                let mut num: Option<u32> = None;
                let mut den: Option<u32> = None;
                for &(b, p) in factors.iter() {
                    let x = r(self, b);
                    let (slot, e) = if p > 0 { (&mut num, p) } else { (&mut den, -p) };
                    let px = self.power(x, e);
                    let cur = *slot;
                    *slot = Some(match cur {
                        None => px,
                        Some(a) => self.push(Op::Mul(a, px)),
                    });
                }
                match (num, den) {
                    (Some(n), None) => self.scaled(c, n),
                    (Some(n), Some(d)) => {
                        let n = self.scaled(c, n);
                        self.push(Op::Div(n, d))
                    }
                    (None, Some(d)) => {
                        let k = self.konst(c);
                        self.push(Op::Div(k, d))
                    }
                    (None, None) => self.konst(c),
                }
            }
            Node::Pow(a, b) => {
                let (x, y) = (r(self, a), r(self, b));
                self.push(Op::Pow(x, y))
            }
            Node::F1(f, a) => {
                let x = r(self, a);
                self.push(Op::F1(f, x))
            }
            Node::Atan2(y, x) => {
                let (a, b) = (r(self, y), r(self, x));
                self.push(Op::Atan2(a, b))
            }
            Node::Eig3(k, m) => {
                let regs = m.map(|x| r(self, x));
                self.push(Op::Eig3(k, regs))
            }
        })
    }

    /// Arithmetic operations of `e` as a tree (temporaries expanded).
    fn tree_size(&mut self, e: ExprId) -> f64 {
        let mut stack: Vec<(ExprId, bool)> = vec![(e, false)];
        while let Some((x, ready)) = stack.pop() {
            if self.tree.contains_key(&x) {
                continue;
            }
            if !ready {
                stack.push((x, true));
                for c in self.children(x) {
                    if !self.tree.contains_key(&c) {
                        stack.push((c, false));
                    }
                }
                continue;
            }
            let kids: f64 = self.children(x).iter().map(|c| self.tree[c]).sum();
            let own = match self.ar.node(x) {
                Node::Num(_) | Node::Sym(_) => 0.0,
                Node::Add { k, terms } => {
                    let nontrivial = terms.iter().filter(|(_, c)| f64::from_bits(*c).abs() != 1.0).count();
                    (terms.len() as f64 - 1.0 + f64::from(u8::from(*k != 0))) + nontrivial as f64
                }
                Node::Mul { factors, c } => {
                    factors.len() as f64 - 1.0
                        + factors.iter().map(|(_, p)| f64::from(p.unsigned_abs().min(3) - 1)).sum::<f64>()
                        + f64::from(u8::from(f64::from_bits(*c) != 1.0))
                }
                _ => 1.0,
            };
            if let Node::Sym(Sym::Temp(k)) = self.ar.node(x) {
                self.temp_tree[*k as usize] = Some(kids);
            }
            self.tree.insert(x, own + kids);
        }
        self.tree[&e]
    }
}
