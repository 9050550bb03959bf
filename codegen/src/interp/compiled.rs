//! The interpreter's fast form of a [`Tape`]: what [`crate::Interpreter`]
//! actually runs.
//!
//! The reference evaluator ([`Tape::eval`]) dispatches one 32-byte [`Op`] per
//! register and gives every operation its own register: on the reference
//! model that is a mispredicted indirect branch per operation and a register
//! file larger than L1. [`CompiledTape`] evaluates the same operations, on
//! the same operands, to the same bits, but
//!
//! - **preloads** the tape's constants (copied from a prebuilt array) and
//!   inputs (copied from `x`) into the register file, so only arithmetic is
//!   executed;
//! - **fuses** a product used once into the sum or difference that consumes
//!   it: `t = a*b; r = c + t` runs as one instruction computing `c + a*b`,
//!   still two roundings (Rust never contracts to FMA);
//! - **schedules** the operations into runs of one kind: a list scheduler
//!   drains every ready operation of the kind with the most ready ones, so
//!   dispatch happens once per run (a few hundred per tape) and each run is
//!   a tight loop of independent operations the CPU overlaps. Operations are
//!   pure, so running them in another dependency-respecting order gives the
//!   same results bit for bit;
//! - **allocates registers** by linear scan over that schedule (a value's
//!   register is reused after its last use), so the register file stays in
//!   L1;
//! - **encodes** each instruction in one `u64` (four 16-bit register numbers)
//!   and masks register numbers with the power-of-two register file size, so
//!   the loop has no bounds checks. Rare operations (division, powers,
//!   functions, `atan2`, eigenvalues) live in a side table.
//!
//! A tape that would need more than [`MAX_REGS`] registers keeps the
//! reference evaluator.

use crate::tape::{Op, Tape};
use std::collections::VecDeque;

/// Most registers the compact 16-bit encoding addresses.
pub const MAX_REGS: usize = 1 << 16;

/// Register file sizes (powers of two) an evaluation is specialized for.
const SIZES: [usize; 4] = [1 << 10, 1 << 12, 1 << 14, 1 << 16];

/// What one instruction computes (`w` packs `a | b << 16 | c << 32 | d << 48`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    /// `d = a * b`
    Mul,
    /// `d = a + b`
    Add,
    /// `d = a - b`
    Sub,
    /// `d = -a`
    Neg,
    /// `d = a * b + c`
    MulAdd,
    /// `d = c + a * b`
    AddMul,
    /// `d = c - a * b`
    SubMul,
    /// `d = a * b - c`
    MulSub,
    /// The next entries of the side table.
    Rare,
}

const N_KINDS: usize = 9;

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
    /// The instructions of every arithmetic run, in order.
    code: Vec<u64>,
    /// Rare operations, operands already register numbers, and their
    /// destination registers.
    rare: Vec<(Op, u32)>,
    /// Register of each output.
    outputs: Vec<u32>,
    /// Registers used.
    n_regs: usize,
    /// Register file size: the least of [`SIZES`] holding `n_regs`.
    size: usize,
}

/// One instruction before register allocation: a tape operation, or a
/// product fused into the sum or difference that consumes it. Operands are
/// tape registers.
#[derive(Clone, Copy, Debug)]
struct Macro {
    kind: Kind,
    /// The tape operation that writes the result.
    at: u32,
    args: [u32; 3],
}

impl Macro {
    fn operands(&self, tape: &Tape) -> Vec<u32> {
        match self.kind {
            Kind::Neg => vec![self.args[0]],
            Kind::Mul | Kind::Add | Kind::Sub => self.args[..2].to_vec(),
            Kind::MulAdd | Kind::AddMul | Kind::SubMul | Kind::MulSub => self.args.to_vec(),
            Kind::Rare => operands(&tape.ops[self.at as usize]),
        }
    }
}

/// Operand registers of a tape operation.
fn operands(op: &Op) -> Vec<u32> {
    match *op {
        Op::Input(_) | Op::Const(_) => vec![],
        Op::Add(a, b) | Op::Sub(a, b) | Op::Mul(a, b) | Op::Div(a, b) | Op::Pow(a, b) | Op::Atan2(a, b) => vec![a, b],
        Op::Neg(a) | Op::Powi(a, _) | Op::F1(_, a) => vec![a],
        Op::Eig3(_, m) => m.to_vec(),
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
fn rare_value(op: &Op, r: &[f64]) -> f64 {
    let v = |a: u32| r[a as usize];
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
        Self::with_limit(tape, MAX_REGS)
    }

    /// Compiles `tape`, keeping the reference evaluator if it would need more
    /// than `max_regs` registers (at most [`MAX_REGS`]).
    pub fn with_limit(tape: &Tape, max_regs: usize) -> CompiledTape {
        let form = match Packed::build(tape, max_regs.min(MAX_REGS)) {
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

    /// Instructions dispatched per evaluation (fused products count once,
    /// loads not at all), and runs of one kind they form.
    pub fn instructions_and_runs(&self) -> (usize, usize) {
        match &self.form {
            Form::Packed(p) => (p.code.len() + p.rare.len(), p.runs.len()),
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
                _ => p.exec::<{ SIZES[3] }>(x, scratch, out),
            },
            Form::Reference(t) => t.eval(x, scratch, out),
        }
    }
}

impl Packed {
    /// Fuses, schedules, allocates and encodes; `None` if more than
    /// `max_regs` registers would be needed.
    fn build(tape: &Tape, max_regs: usize) -> Option<Packed> {
        let n = tape.ops.len();
        // Only what the outputs need.
        let mut live = vec![false; n];
        for &o in &tape.outputs {
            live[o as usize] = true;
        }
        for i in (0..n).rev() {
            if live[i] {
                for a in operands(&tape.ops[i]) {
                    live[a as usize] = true;
                }
            }
        }
        let mut uses = vec![0u32; n];
        for (i, op) in tape.ops.iter().enumerate() {
            if live[i] {
                for a in operands(op) {
                    uses[a as usize] += 1;
                }
            }
        }
        let mut is_output = vec![false; n];
        for &o in &tape.outputs {
            is_output[o as usize] = true;
        }
        // Fusion: a product used once, by a sum or difference, joins it.
        let single_product = |r: u32| -> Option<(u32, u32)> {
            match tape.ops[r as usize] {
                Op::Mul(a, b) if uses[r as usize] == 1 && !is_output[r as usize] => Some((a, b)),
                _ => None,
            }
        };
        let mut absorbed = vec![false; n];
        let mut macros: Vec<Macro> = Vec::new();
        for (i, op) in tape.ops.iter().enumerate() {
            if !live[i] || !op.is_arith() {
                continue;
            }
            let at = i as u32;
            let m = |kind, args| Macro { kind, at, args };
            let fused = match *op {
                Op::Add(x, y) => match (single_product(y), single_product(x)) {
                    (Some((a, b)), _) => Some((y, m(Kind::AddMul, [a, b, x]))),
                    (None, Some((a, b))) => Some((x, m(Kind::MulAdd, [a, b, y]))),
                    _ => None,
                },
                Op::Sub(x, y) => match (single_product(y), single_product(x)) {
                    (Some((a, b)), _) => Some((y, m(Kind::SubMul, [a, b, x]))),
                    (None, Some((a, b))) => Some((x, m(Kind::MulSub, [a, b, y]))),
                    _ => None,
                },
                _ => None,
            };
            macros.push(match (fused, *op) {
                (Some((p, mac)), _) => {
                    absorbed[p as usize] = true;
                    mac
                }
                (None, Op::Add(a, b)) => m(Kind::Add, [a, b, 0]),
                (None, Op::Sub(a, b)) => m(Kind::Sub, [a, b, 0]),
                (None, Op::Mul(a, b)) => m(Kind::Mul, [a, b, 0]),
                (None, Op::Neg(a)) => m(Kind::Neg, [a, 0, 0]),
                _ => m(Kind::Rare, [0; 3]),
            });
        }
        // A product is absorbed only by a later operation, after it was
        // already listed: drop it now.
        macros.retain(|m| !absorbed[m.at as usize]);
        let order = schedule(tape, &macros);

        // Registers: constants, then inputs, then temporaries by linear scan.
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
        let first_temp = (consts.len() + input_slots.len()) as u32;
        if first_temp as usize > max_regs {
            return None;
        }
        let args_of: Vec<Vec<u32>> = order.iter().map(|&k| macros[k].operands(tape)).collect();
        const NEVER: usize = usize::MAX;
        let mut last_use = vec![0usize; n];
        for (p, args) in args_of.iter().enumerate() {
            for &a in args {
                last_use[a as usize] = p;
            }
        }
        for &o in &tape.outputs {
            last_use[o as usize] = NEVER;
        }
        let mut free: Vec<u32> = Vec::new();
        let mut n_regs = first_temp;
        let mut runs: Vec<Run> = Vec::new();
        let mut code = Vec::with_capacity(order.len());
        let mut rare = Vec::new();
        for (p, (&k, args)) in order.iter().zip(&args_of).enumerate() {
            let m = macros[k];
            // Operands dying here free their registers before the result
            // takes one: an instruction reads all operands, then writes.
            for &a in args {
                if last_use[a as usize] == p && reg[a as usize] >= first_temp {
                    last_use[a as usize] = NEVER;
                    free.push(reg[a as usize]);
                }
            }
            let d = match free.pop() {
                Some(d) => d,
                None => {
                    n_regs += 1;
                    n_regs - 1
                }
            };
            if n_regs as usize > max_regs {
                return None;
            }
            let r = |x: u32| reg[x as usize];
            if m.kind == Kind::Rare {
                rare.push((rename(&tape.ops[m.at as usize], r), d));
            } else {
                let [a, b, c] = m.args;
                let (a, b, c) = match m.kind {
                    Kind::Neg => (r(a), 0, 0),
                    Kind::Mul | Kind::Add | Kind::Sub => (r(a), r(b), 0),
                    _ => (r(a), r(b), r(c)),
                };
                code.push(u64::from(a) | u64::from(b) << 16 | u64::from(c) << 32 | u64::from(d) << 48);
            }
            reg[m.at as usize] = d;
            match runs.last_mut() {
                Some(run) if run.kind == m.kind => run.len += 1,
                _ => runs.push(Run { kind: m.kind, len: 1 }),
            }
        }
        let outputs = tape.outputs.iter().map(|&o| reg[o as usize]).collect();
        let n_regs = n_regs as usize;
        let size = *SIZES.iter().find(|&&s| s >= n_regs)?;
        Some(Packed { consts, input_slots, runs, code, rare, outputs, n_regs, size })
    }

    /// Runs the instructions in a register file of `N` (a power of two at
    /// least `n_regs`): register numbers masked by `N - 1` are unchanged, and
    /// provably in bounds.
    fn exec<const N: usize>(&self, x: &[f64], scratch: &mut [f64], out: &mut [f64]) {
        debug_assert!(N.is_power_of_two() && self.n_regs <= N);
        let regs: &mut [f64; N] = (&mut scratch[..N]).try_into().expect("a slice of N");
        let (loaded, _) = regs.split_at_mut(self.consts.len() + self.input_slots.len());
        let (k, inputs) = loaded.split_at_mut(self.consts.len());
        k.copy_from_slice(&self.consts);
        for (r, &s) in inputs.iter_mut().zip(&self.input_slots) {
            *r = x[s as usize];
        }
        const M16: u64 = 0xffff;
        let m = N - 1;
        let a = |w: u64| (w & M16) as usize & m;
        let b = |w: u64| (w >> 16 & M16) as usize & m;
        let c = |w: u64| (w >> 32 & M16) as usize & m;
        let d = |w: u64| (w >> 48) as usize & m;
        let mut code = &self.code[..];
        let mut rare = &self.rare[..];
        for run in &self.runs {
            let len = run.len as usize;
            if run.kind == Kind::Rare {
                let (now, rest) = rare.split_at(len);
                rare = rest;
                for (op, dst) in now {
                    let v = rare_value(op, &regs[..]);
                    regs[*dst as usize & m] = v;
                }
                continue;
            }
            let (now, rest) = code.split_at(len);
            code = rest;
            match run.kind {
                Kind::Mul => now.iter().for_each(|&w| regs[d(w)] = regs[a(w)] * regs[b(w)]),
                Kind::Add => now.iter().for_each(|&w| regs[d(w)] = regs[a(w)] + regs[b(w)]),
                Kind::Sub => now.iter().for_each(|&w| regs[d(w)] = regs[a(w)] - regs[b(w)]),
                Kind::Neg => now.iter().for_each(|&w| regs[d(w)] = -regs[a(w)]),
                Kind::MulAdd => now.iter().for_each(|&w| regs[d(w)] = regs[a(w)] * regs[b(w)] + regs[c(w)]),
                Kind::AddMul => now.iter().for_each(|&w| regs[d(w)] = regs[c(w)] + regs[a(w)] * regs[b(w)]),
                Kind::SubMul => now.iter().for_each(|&w| regs[d(w)] = regs[c(w)] - regs[a(w)] * regs[b(w)]),
                Kind::MulSub => now.iter().for_each(|&w| regs[d(w)] = regs[a(w)] * regs[b(w)] - regs[c(w)]),
                Kind::Rare => unreachable!("handled above"),
            }
        }
        for (o, &r) in out.iter_mut().zip(&self.outputs) {
            *o = regs[r as usize & m];
        }
    }
}

/// Orders the instructions into runs of one kind: repeatedly takes the kind
/// with the most ready instructions and runs every ready instruction of it,
/// including those that become ready meanwhile (a run executes in order, so
/// it may contain its own dependencies). Returns indices into `macros`.
fn schedule(tape: &Tape, macros: &[Macro]) -> Vec<usize> {
    let n = tape.ops.len();
    let mut index = vec![usize::MAX; n];
    for (k, m) in macros.iter().enumerate() {
        index[m.at as usize] = k;
    }
    let mut pending = vec![0u32; macros.len()];
    let mut users: Vec<Vec<usize>> = vec![Vec::new(); macros.len()];
    for (k, m) in macros.iter().enumerate() {
        for a in m.operands(tape) {
            let p = index[a as usize];
            if p != usize::MAX {
                pending[k] += 1;
                users[p].push(k);
            }
        }
    }
    let mut ready: Vec<VecDeque<usize>> = (0..N_KINDS).map(|_| VecDeque::new()).collect();
    for (k, m) in macros.iter().enumerate() {
        if pending[k] == 0 {
            ready[m.kind as usize].push_back(k);
        }
    }
    let mut order = Vec::with_capacity(macros.len());
    loop {
        let kind = (0..N_KINDS).max_by_key(|&k| ready[k].len()).expect("kinds");
        if ready[kind].is_empty() {
            break;
        }
        while let Some(k) = ready[kind].pop_front() {
            order.push(k);
            for &u in &users[k] {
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
