//! The interpreter's fast form of a [`Tape`]: what [`crate::Interpreter`]
//! actually runs.
//!
//! The reference evaluator ([`Tape::eval`]) dispatches one 32-byte [`Op`] per
//! operation through one `match`: on the reference model that is an
//! unpredictable indirect branch per operation, and loads and constants are
//! dispatched like arithmetic. [`CompiledTape`] evaluates the same
//! operations, on the same operands, in an order that respects every
//! dependency, so every result has the same bits; but it
//!
//! - **preloads** the tape's constants (copied from a prebuilt array) and
//!   inputs (copied from `x`) into the register file, so only arithmetic is
//!   dispatched;
//! - **fuses** operations into superinstructions that chain them: a product
//!   used once by a sum or difference joins it (`t = a*b; r = c + t` runs as
//!   one instruction computing `c + a*b`, still two roundings: Rust never
//!   contracts to FMA), and such a product-sum may absorb a product used once
//!   as its factor (`e + (a*b)*c`) or a product-sum used once as its addend
//!   (`(f + c*e) + a*b`, the sum-of-products chains of Kane's equations).
//!   About half the tape's operations disappear into another instruction;
//! - **schedules** the instructions into runs of one kind: a list scheduler
//!   runs every ready instruction of one kind at a time, choosing the kind
//!   that advances the longest remaining chain of kind changes. Dispatch
//!   happens once per run (a few hundred per tape), and a run is a tight loop
//!   of mostly independent instructions the CPU overlaps;
//! - gives each instruction's result the **next register** in run order, so
//!   a run writes a contiguous block and its instructions name only operands
//!   (the register file stays well inside L1: a few thousand values);
//! - **encodes** an instruction as 16-bit register numbers packed in one
//!   `u64` (two for the five-operand chains) and masks them with the
//!   power-of-two register file size, so the loops carry no bounds checks.
//!   Rare operations (division, powers, functions, `atan2`, eigenvalues)
//!   live in a side table of [`Op`]s and call the same helpers as
//!   [`Tape::eval`].
//!
//! A tape that would need more than [`MAX_REGS`] registers keeps the
//! reference evaluator.

use crate::tape::{Op, Tape};
use std::cell::Cell;
use std::collections::VecDeque;

/// Most registers the compact 16-bit encoding addresses.
pub const MAX_REGS: usize = 1 << 16;

/// Register file sizes (powers of two) an evaluation is specialized for.
const SIZES: [usize; 7] = [1 << 10, 1 << 11, 1 << 12, 1 << 13, 1 << 14, 1 << 15, 1 << 16];

/// What one instruction computes from its operands `[a, b, c, e, f]` (in
/// encoding order). Every kind is a fixed composition of tape operations,
/// evaluated in the tape's order of rounding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    /// `a * b`
    Mul,
    /// `a + b`
    Add,
    /// `a - b`
    Sub,
    /// `-a`
    Neg,
    /// `a * b + c`
    MulAdd,
    /// `c + a * b`
    AddMul,
    /// `c - a * b`
    SubMul,
    /// `a * b - c`
    MulSub,
    /// `e + (a * b) * c`
    AddMulL,
    /// `e + a * (b * c)`
    AddMulR,
    /// `e - (a * b) * c`
    SubMulL,
    /// `e - a * (b * c)`
    SubMulR,
    /// `(f + c * e) + a * b`
    AddAddMul,
    /// `(f + c * e) - a * b`
    SubAddMul,
    /// `(f - c * e) + a * b`
    AddSubMul,
    /// `(f - c * e) - a * b`
    SubSubMul,
    /// The next entries of the side table.
    Rare,
}

const N_KINDS: usize = Kind::Rare as usize + 1;

impl Kind {
    /// Operands in the encoding.
    fn arity(self) -> usize {
        match self {
            Kind::Neg => 1,
            Kind::Mul | Kind::Add | Kind::Sub => 2,
            Kind::MulAdd | Kind::AddMul | Kind::SubMul | Kind::MulSub => 3,
            Kind::AddMulL | Kind::AddMulR | Kind::SubMulL | Kind::SubMulR => 4,
            Kind::AddAddMul | Kind::SubAddMul | Kind::AddSubMul | Kind::SubSubMul => 5,
            Kind::Rare => 0,
        }
    }

    /// The kind that results from fusing a single-use `producer` into
    /// operand `pos` of `self` (its operands take that operand's place), if
    /// that is one of the kinds above and `rules` allows it.
    fn fuse(self, pos: usize, producer: Kind, rules: u32) -> Option<Kind> {
        use Kind::*;
        let (kind, group) = match (self, pos, producer) {
            (AddMul, 0, Mul) => (AddMulL, RULE_TRIPLE),
            (AddMul, 1, Mul) => (AddMulR, RULE_TRIPLE),
            (SubMul, 0, Mul) => (SubMulL, RULE_TRIPLE),
            (SubMul, 1, Mul) => (SubMulR, RULE_TRIPLE),
            (AddMul, 2, AddMul) => (AddAddMul, RULE_CHAIN),
            (SubMul, 2, AddMul) => (SubAddMul, RULE_CHAIN),
            (AddMul, 2, SubMul) => (AddSubMul, RULE_CHAIN),
            (SubMul, 2, SubMul) => (SubSubMul, RULE_CHAIN),
            _ => return None,
        };
        (rules & group != 0).then_some(kind)
    }
}

/// Fusion rule: a product used once as a factor of a fused product-sum
/// (`e + (a * b) * c`).
pub const RULE_TRIPLE: u32 = 1;
/// Fusion rule: a fused product-sum used once as the addend of another
/// (`(f + c * e) + a * b`, sum-of-products chains).
pub const RULE_CHAIN: u32 = 2;
/// Every fusion rule.
pub const RULES_ALL: u32 = RULE_TRIPLE | RULE_CHAIN;

/// `len` consecutive instructions of one kind (for [`Kind::Rare`], side
/// table entries).
#[derive(Clone, Copy, Debug)]
struct Run {
    kind: Kind,
    len: u32,
}

/// A tape compiled for fast interpretation (see the module documentation).
#[derive(Clone, Debug)]
pub struct CompiledTape {
    form: Form,
}

#[derive(Clone, Debug)]
enum Form {
    Packed(Packed),
    Reference(Tape),
}

#[derive(Clone, Debug)]
struct Packed {
    /// Loaded into registers `0..consts.len()`.
    consts: Vec<f64>,
    /// Register `consts.len() + k` holds input slot `input_slots[k]`.
    input_slots: Vec<u32>,
    runs: Vec<Run>,
    /// Instructions of at most four operands, in order.
    code: Vec<u64>,
    /// Instructions of five operands, in order.
    code2: Vec<[u64; 2]>,
    /// Rare operations, operands already register numbers.
    rare: Vec<Op>,
    /// Register of each output.
    outputs: Vec<u32>,
    /// Registers used.
    n_regs: usize,
    /// Register file size: the least of [`SIZES`] holding `n_regs`.
    size: usize,
}

/// One instruction before encoding: a tape operation, or several fused.
/// Operands are tape registers.
#[derive(Clone, Copy, Debug)]
struct Macro {
    kind: Kind,
    /// The tape operation that writes the result.
    at: u32,
    args: Args,
}

/// Up to six operands (an eigenvalue's six matrix entries), without
/// allocating.
#[derive(Clone, Copy, Debug, Default)]
struct Args {
    v: [u32; 6],
    len: usize,
}

impl Args {
    fn new(a: &[u32]) -> Args {
        let mut v = [0; 6];
        v[..a.len()].copy_from_slice(a);
        Args { v, len: a.len() }
    }

    fn get(&self) -> &[u32] {
        &self.v[..self.len]
    }

    /// Operand `pos` replaced by `with`.
    fn splice(&self, pos: usize, with: &[u32]) -> Args {
        let a = self.get();
        let mut v = [0; 6];
        let n = a.len() - 1 + with.len();
        v[..pos].copy_from_slice(&a[..pos]);
        v[pos..pos + with.len()].copy_from_slice(with);
        v[pos + with.len()..n].copy_from_slice(&a[pos + 1..]);
        Args { v, len: n }
    }
}

/// Operand registers of a tape operation.
fn operands(op: &Op) -> Args {
    match *op {
        Op::Input(_) | Op::Const(_) => Args::default(),
        Op::Add(a, b) | Op::Sub(a, b) | Op::Mul(a, b) | Op::Div(a, b) | Op::Pow(a, b) | Op::Atan2(a, b) => Args::new(&[a, b]),
        Op::Neg(a) | Op::Powi(a, _) | Op::F1(_, a) => Args::new(&[a]),
        Op::Eig3(_, m) => Args::new(&m),
    }
}

/// `op` with its operand registers renamed by `f`.
fn rename(op: &Op, f: impl Fn(u32) -> u32) -> Op {
    match *op {
        Op::Input(s) => Op::Input(s),
        Op::Const(c) => Op::Const(c),
        Op::Add(a, b) => Op::Add(f(a), f(b)),
        Op::Sub(a, b) => Op::Sub(f(a), f(b)),
        Op::Mul(a, b) => Op::Mul(f(a), f(b)),
        Op::Div(a, b) => Op::Div(f(a), f(b)),
        Op::Neg(a) => Op::Neg(f(a)),
        Op::Powi(a, n) => Op::Powi(f(a), n),
        Op::Pow(a, b) => Op::Pow(f(a), f(b)),
        Op::F1(g, a) => Op::F1(g, f(a)),
        Op::Atan2(y, x) => Op::Atan2(f(y), f(x)),
        Op::Eig3(k, m) => Op::Eig3(k, m.map(f)),
    }
}

/// The value of a rare operation (operands in `r`), exactly as
/// [`Tape::eval`] computes it.
fn rare_value(op: &Op, r: &[Cell<f64>]) -> f64 {
    let v = |a: u32| r[a as usize].get();
    match *op {
        Op::Input(_) | Op::Const(_) => unreachable!("loads are preloaded, never executed"),
        Op::Add(a, b) => v(a) + v(b),
        Op::Sub(a, b) => v(a) - v(b),
        Op::Mul(a, b) => v(a) * v(b),
        Op::Div(a, b) => v(a) / v(b),
        Op::Neg(a) => -v(a),
        Op::Powi(a, n) => gsim_system::powi(v(a), n),
        Op::Pow(a, b) => v(a).powf(v(b)),
        Op::F1(f, a) => f.apply(v(a)),
        Op::Atan2(y, x) => v(y).atan2(v(x)),
        Op::Eig3(k, m) => {
            let x = m.map(v);
            gsim_system::sym3_eigenvalues([[x[0], x[3], x[5]], [x[3], x[1], x[4]], [x[5], x[4], x[2]]])[k as usize]
        }
    }
}

impl CompiledTape {
    /// Compiles `tape`.
    pub fn new(tape: &Tape) -> CompiledTape {
        Self::with_options(tape, MAX_REGS, RULES_ALL)
    }

    /// Compiles `tape`, keeping the reference evaluator if it would need more
    /// than `max_regs` registers (at most [`MAX_REGS`]).
    pub fn with_limit(tape: &Tape, max_regs: usize) -> CompiledTape {
        Self::with_options(tape, max_regs, RULES_ALL)
    }

    /// Compiles `tape` with register limit `max_regs` (see
    /// [`CompiledTape::with_limit`]) and only the fusion rules in `rules`
    /// (`RULE_*` bits; products always fuse into sums and differences).
    pub fn with_options(tape: &Tape, max_regs: usize, rules: u32) -> CompiledTape {
        let form = match Packed::build(tape, max_regs.min(MAX_REGS), rules) {
            Some(p) => Form::Packed(p),
            None => Form::Reference(tape.clone()),
        };
        CompiledTape { form }
    }

    /// Whether the fast form is used (not the reference evaluator).
    pub fn is_packed(&self) -> bool {
        matches!(self.form, Form::Packed(_))
    }

    /// Scratch values [`CompiledTape::eval`] needs.
    pub fn scratch_len(&self) -> usize {
        match &self.form {
            Form::Packed(p) => p.size,
            Form::Reference(t) => t.scratch_len(),
        }
    }

    /// Instructions dispatched per evaluation (fused operations count once,
    /// loads not at all), and runs of one kind they form.
    pub fn instructions_and_runs(&self) -> (usize, usize) {
        match &self.form {
            Form::Packed(p) => (p.code.len() + p.code2.len() + p.rare.len(), p.runs.len()),
            Form::Reference(t) => (t.ops.len(), t.ops.len()),
        }
    }

    /// Evaluates: `x` by input slot, `scratch` of at least
    /// [`CompiledTape::scratch_len`], results into `out` (one per output, as
    /// many as both have), bit for bit what [`Tape::eval`] gives.
    pub fn eval(&self, x: &[f64], scratch: &mut [f64], out: &mut [f64]) {
        match &self.form {
            Form::Packed(p) => match p.size {
                s if s == SIZES[0] => p.exec::<{ SIZES[0] }>(x, scratch, out),
                s if s == SIZES[1] => p.exec::<{ SIZES[1] }>(x, scratch, out),
                s if s == SIZES[2] => p.exec::<{ SIZES[2] }>(x, scratch, out),
                s if s == SIZES[3] => p.exec::<{ SIZES[3] }>(x, scratch, out),
                s if s == SIZES[4] => p.exec::<{ SIZES[4] }>(x, scratch, out),
                s if s == SIZES[5] => p.exec::<{ SIZES[5] }>(x, scratch, out),
                _ => p.exec::<{ SIZES[6] }>(x, scratch, out),
            },
            Form::Reference(t) => t.eval(x, scratch, out),
        }
    }
}

impl Packed {
    /// Fuses, schedules, allocates and encodes; `None` if more than
    /// `max_regs` registers would be needed.
    fn build(tape: &Tape, max_regs: usize, rules: u32) -> Option<Packed> {
        let n = tape.ops.len();
        // Only what the outputs need.
        let mut live = vec![false; n];
        for &o in &tape.outputs {
            live[o as usize] = true;
        }
        for i in (0..n).rev() {
            if live[i] {
                for &a in operands(&tape.ops[i]).get() {
                    live[a as usize] = true;
                }
            }
        }
        let mut uses = vec![0u32; n];
        for (i, op) in tape.ops.iter().enumerate() {
            if live[i] {
                for &a in operands(op).get() {
                    uses[a as usize] += 1;
                }
            }
        }
        for &o in &tape.outputs {
            // An output is needed after the last instruction: never fused.
            uses[o as usize] = u32::MAX;
        }
        let macros = fuse(tape, &live, &uses, rules);
        let order = schedule(&macros);

        // Registers: constants, inputs, then each instruction's result in
        // the order they run, so a run writes consecutive registers.
        let mut reg = vec![u32::MAX; n];
        let mut consts = Vec::new();
        let mut input_slots = Vec::new();
        for (i, op) in tape.ops.iter().enumerate() {
            if let (true, Op::Const(c)) = (live[i], op) {
                reg[i] = consts.len() as u32;
                consts.push(*c);
            }
        }
        for (i, op) in tape.ops.iter().enumerate() {
            if let (true, Op::Input(s)) = (live[i], op) {
                reg[i] = (consts.len() + input_slots.len()) as u32;
                input_slots.push(*s);
            }
        }
        let n_regs = consts.len() + input_slots.len() + order.len();
        if n_regs > max_regs {
            return None;
        }
        let mut runs: Vec<Run> = Vec::new();
        let mut code = Vec::new();
        let mut code2 = Vec::new();
        let mut rare = Vec::new();
        for (p, &k) in order.iter().enumerate() {
            let m = &macros[k];
            let r = |x: u32| reg[x as usize];
            if m.kind == Kind::Rare {
                rare.push(rename(&tape.ops[m.at as usize], r));
            } else {
                let mut w = [0u64; 2];
                for (j, &a) in m.args.get().iter().enumerate() {
                    w[j / 4] |= u64::from(r(a)) << (16 * (j % 4));
                }
                if m.kind.arity() > 4 {
                    code2.push(w);
                } else {
                    code.push(w[0]);
                }
            }
            reg[m.at as usize] = (consts.len() + input_slots.len() + p) as u32;
            match runs.last_mut() {
                Some(run) if run.kind == m.kind => run.len += 1,
                _ => runs.push(Run { kind: m.kind, len: 1 }),
            }
        }
        let outputs = tape.outputs.iter().map(|&o| reg[o as usize]).collect();
        let size = *SIZES.iter().find(|&&s| s >= n_regs)?;
        Some(Packed { consts, input_slots, runs, code, code2, rare, outputs, n_regs, size })
    }

    /// Runs the instructions in a register file of `N` (a power of two at
    /// least `n_regs`): register numbers masked by `N - 1` are unchanged, and
    /// provably in bounds.
    fn exec<const N: usize>(&self, x: &[f64], scratch: &mut [f64], out: &mut [f64]) {
        debug_assert!(N.is_power_of_two() && self.n_regs <= N);
        let regs: &mut [f64; N] = (&mut scratch[..N]).try_into().expect("a slice of N");
        let n_loads = self.consts.len() + self.input_slots.len();
        let (k, inputs) = regs[..n_loads].split_at_mut(self.consts.len());
        k.copy_from_slice(&self.consts);
        for (r, &s) in inputs.iter_mut().zip(&self.input_slots) {
            *r = x[s as usize];
        }
        // Cells: each run writes its block of registers while reading any.
        let regs: &[Cell<f64>; N] =
            Cell::from_mut(&mut regs[..]).as_slice_of_cells().try_into().expect("a slice of N");
        let m = N - 1;
        let get = |w: u64, j: u32| regs[(w >> (16 * j)) as usize & 0xffff & m].get();
        let mut code = &self.code[..];
        let mut code2 = &self.code2[..];
        let mut rare = &self.rare[..];
        let mut dst = &regs[n_loads..self.n_regs];
        for run in &self.runs {
            let len = run.len as usize;
            let (now_dst, rest) = dst.split_at(len);
            dst = rest;
            macro_rules! one_word {
                (|$a:ident, $b:ident, $c:ident, $e:ident| $value:expr) => {{
                    let (now, rest) = code.split_at(len);
                    code = rest;
                    for (&w, d) in now.iter().zip(now_dst) {
                        let $a = || get(w, 0);
                        let $b = || get(w, 1);
                        let $c = || get(w, 2);
                        let $e = || get(w, 3);
                        d.set($value);
                    }
                }};
            }
            macro_rules! two_words {
                (|$a:ident, $b:ident, $c:ident, $e:ident, $f:ident| $value:expr) => {{
                    let (now, rest) = code2.split_at(len);
                    code2 = rest;
                    for (&[w, v], d) in now.iter().zip(now_dst) {
                        let $a = || get(w, 0);
                        let $b = || get(w, 1);
                        let $c = || get(w, 2);
                        let $e = || get(w, 3);
                        let $f = || get(v, 0);
                        d.set($value);
                    }
                }};
            }
            match run.kind {
                Kind::Mul => one_word!(|a, b, _c, _e| a() * b()),
                Kind::Add => one_word!(|a, b, _c, _e| a() + b()),
                Kind::Sub => one_word!(|a, b, _c, _e| a() - b()),
                Kind::Neg => one_word!(|a, _b, _c, _e| -a()),
                Kind::MulAdd => one_word!(|a, b, c, _e| a() * b() + c()),
                Kind::AddMul => one_word!(|a, b, c, _e| c() + a() * b()),
                Kind::SubMul => one_word!(|a, b, c, _e| c() - a() * b()),
                Kind::MulSub => one_word!(|a, b, c, _e| a() * b() - c()),
                Kind::AddMulL => one_word!(|a, b, c, e| e() + (a() * b()) * c()),
                Kind::AddMulR => one_word!(|a, b, c, e| e() + a() * (b() * c())),
                Kind::SubMulL => one_word!(|a, b, c, e| e() - (a() * b()) * c()),
                Kind::SubMulR => one_word!(|a, b, c, e| e() - a() * (b() * c())),
                Kind::AddAddMul => two_words!(|a, b, c, e, f| (f() + c() * e()) + a() * b()),
                Kind::SubAddMul => two_words!(|a, b, c, e, f| (f() + c() * e()) - a() * b()),
                Kind::AddSubMul => two_words!(|a, b, c, e, f| (f() - c() * e()) + a() * b()),
                Kind::SubSubMul => two_words!(|a, b, c, e, f| (f() - c() * e()) - a() * b()),
                Kind::Rare => {
                    let (now, rest) = rare.split_at(len);
                    rare = rest;
                    for (op, d) in now.iter().zip(now_dst) {
                        d.set(rare_value(op, regs));
                    }
                }
            }
        }
        for (o, &r) in out.iter_mut().zip(&self.outputs) {
            *o = regs[r as usize & m].get();
        }
    }
}

/// Turns the live arithmetic of `tape` into instructions: each product used
/// once by a sum or difference joins it, then single-use results join their
/// user where [`Kind::fuse`] has a kind for it. `uses` counts uses by live
/// operations (outputs count as infinitely many).
fn fuse(tape: &Tape, live: &[bool], uses: &[u32], rules: u32) -> Vec<Macro> {
    let n = tape.ops.len();
    // The instruction computing each register, while it may still be fused.
    let mut by_reg: Vec<Option<Macro>> = vec![None; n];
    let single = |by_reg: &[Option<Macro>], r: u32| by_reg[r as usize].as_ref().filter(|_| uses[r as usize] == 1).map(|m| m.kind);
    let mut done: Vec<u32> = Vec::new();
    for (i, op) in tape.ops.iter().enumerate() {
        if !live[i] || !op.is_arith() {
            continue;
        }
        let at = i as u32;
        let mac = |kind, args: &[u32]| Macro { kind, at, args: Args::new(args) };
        let product = |by_reg: &[Option<Macro>], r: u32| single(by_reg, r) == Some(Kind::Mul);
        let mut m = match *op {
            Op::Add(x, y) if product(&by_reg, y) => {
                let p = by_reg[y as usize].take().expect("a product");
                mac(Kind::AddMul, &[p.args.v[0], p.args.v[1], x])
            }
            Op::Add(x, y) if product(&by_reg, x) => {
                let p = by_reg[x as usize].take().expect("a product");
                mac(Kind::MulAdd, &[p.args.v[0], p.args.v[1], y])
            }
            Op::Sub(x, y) if product(&by_reg, y) => {
                let p = by_reg[y as usize].take().expect("a product");
                mac(Kind::SubMul, &[p.args.v[0], p.args.v[1], x])
            }
            Op::Sub(x, y) if product(&by_reg, x) => {
                let p = by_reg[x as usize].take().expect("a product");
                mac(Kind::MulSub, &[p.args.v[0], p.args.v[1], y])
            }
            Op::Add(a, b) => mac(Kind::Add, &[a, b]),
            Op::Sub(a, b) => mac(Kind::Sub, &[a, b]),
            Op::Mul(a, b) => mac(Kind::Mul, &[a, b]),
            Op::Neg(a) => mac(Kind::Neg, &[a]),
            _ => Macro { kind: Kind::Rare, at, args: operands(op) },
        };
        // One more fusion: the addend first (sum chains), then the factors.
        if m.kind != Kind::Rare {
            for pos in [2, 0, 1] {
                let Some(&r) = m.args.get().get(pos) else { continue };
                let Some(kind) = single(&by_reg, r).and_then(|pk| m.kind.fuse(pos, pk, rules)) else { continue };
                let p = by_reg[r as usize].take().expect("a single-use instruction");
                m.args = m.args.splice(pos, p.args.get());
                m.kind = kind;
                debug_assert_eq!(m.args.len, kind.arity());
                break;
            }
        }
        by_reg[i] = Some(m);
        done.push(at);
    }
    done.into_iter().filter_map(|r| by_reg[r as usize].take()).collect()
}

/// Orders the instructions into runs of one kind: repeatedly picks a kind and
/// runs every ready instruction of it, including those that become ready
/// meanwhile (a run executes in order, so it may contain its own
/// dependencies). Returns indices into `macros`.
fn schedule(macros: &[Macro]) -> Vec<usize> {
    let n = macros.iter().map(|m| m.at as usize + 1).max().unwrap_or(0);
    let mut index = vec![usize::MAX; n];
    for (k, m) in macros.iter().enumerate() {
        index[m.at as usize] = k;
    }
    // Producer → users, as offsets into one array.
    let index = &index;
    let producers = |m: &Macro| {
        let args = m.args;
        args.v.into_iter().take(args.len).filter_map(move |a| index.get(a as usize).copied().filter(|&p| p != usize::MAX))
    };
    let mut pending = vec![0u32; macros.len()];
    let mut start = vec![0usize; macros.len() + 1];
    for (k, m) in macros.iter().enumerate() {
        for p in producers(m) {
            pending[k] += 1;
            start[p + 1] += 1;
        }
    }
    for k in 0..macros.len() {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut flat = vec![0usize; start[macros.len()]];
    for (k, m) in macros.iter().enumerate() {
        for p in producers(m) {
            flat[fill[p]] = k;
            fill[p] += 1;
        }
    }
    let users = |k: usize| &flat[start[k]..start[k + 1]];
    let mut ready: Vec<VecDeque<usize>> = (0..N_KINDS).map(|_| VecDeque::new()).collect();
    for (k, m) in macros.iter().enumerate() {
        if pending[k] == 0 {
            ready[m.kind as usize].push_back(k);
        }
    }
    let mut order = Vec::with_capacity(macros.len());
    // Kind changes on the longest way from each instruction to the end:
    // the kind of the ready instruction with the most still ahead runs next
    // (ties: the kind with more ready), so the longest chain of kind
    // changes advances with every run.
    let mut height = vec![0usize; macros.len()];
    for k in (0..macros.len()).rev() {
        // `macros` is in tape order, so users come later.
        for &u in users(k) {
            height[k] = height[k].max(height[u] + usize::from(macros[u].kind != macros[k].kind));
        }
    }
    loop {
        let kind = (0..N_KINDS)
            .max_by_key(|&k| (ready[k].iter().map(|&i| height[i] + 1).max().unwrap_or(0), ready[k].len()))
            .expect("kinds");
        if ready[kind].is_empty() {
            break;
        }
        while let Some(k) = ready[kind].pop_front() {
            order.push(k);
            for &u in users(k) {
                pending[u] -= 1;
                if pending[u] == 0 {
                    ready[macros[u].kind as usize].push_back(u);
                }
            }
        }
    }
    debug_assert_eq!(order.len(), macros.len(), "the tape is in SSA order, so everything gets ready");
    order
}
