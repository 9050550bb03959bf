//! Derives a model and evaluates each variant at its initial state.
fn main() {
    let path = std::env::args().nth(1).expect("usage: probe FILE");
    let c = model_dsl::compile_path(std::path::Path::new(&path)).unwrap_or_else(|e| panic!("{}", e.render()));
    let t0 = std::time::Instant::now();
    let eq = codegen::derive(&c.model).unwrap();
    let dt = t0.elapsed();
    find(&eq);
    println!("derive: {:?}, arena {} nodes", dt, eq.arena.len());
    let l = &eq.layout;
    let mut inputs = vec![0.0; l.n_inputs()];
    for (i, q) in c.model.coordinates.iter().enumerate() {
        inputs[1 + i] = q.initial;
    }
    for (i, &s) in l.speed_index.iter().enumerate() {
        inputs[1 + l.coordinates.len() + i] = c.model.speeds[s as usize].initial;
    }
    let base = 1 + l.coordinates.len() + l.speeds.len();
    for (i, (_, v)) in l.constants.iter().enumerate() {
        inputs[base + i] = *v;
    }
    for (vi, v) in eq.variants.iter().enumerate() {
        let t1 = std::time::Instant::now();
        let tapes = eq.tapes(vi).unwrap();
        let tt = t1.elapsed();
        let mut regs = vec![0.0; tapes.full.scratch_len()];
        let mut out = vec![0.0; tapes.full.outputs.len()];
        tapes.full.eval(&inputs, &mut regs, &mut out);
        println!("{}: tape build {:?}; rhs ops {}; full ops {} (as trees, without CSE: {:.3e})", v.name, tt, tapes.rhs.arith_ops(), tapes.full.arith_ops(), tapes.full.tree_ops);
        let nq = l.coordinates.len();
        let nu = l.speeds.len();
        println!("  udot {:?}", &out[nq..nq + nu]);
        println!("  hold {:?}", &out[nq + nu..v.rhs_len]);
        let rest = &out[v.rhs_len..];
        let nr = l.reactions.len();
        println!("  reactions {:?}", &rest[..nr]);
        for (name, val) in l.outputs.iter().zip(&rest[nr..]) {
            print!("{name}={val:.6} ");
        }
        println!();
        let n = 2000;
        let mut o2 = vec![0.0; tapes.rhs.outputs.len()];
        let t2 = std::time::Instant::now();
        for _ in 0..n {
            tapes.rhs.eval(&inputs, &mut regs, &mut o2);
        }
        println!("  rhs interp {:?}/eval", t2.elapsed() / n);
    }
}
#[allow(dead_code)]
fn find(eq: &codegen::Equations) {
    use codegen::expr::Sym;
    for v in &eq.variants {
        for (i, &o) in v.program.outputs.iter().enumerate() {
            let s = eq.arena.symbols(o);
            if s.iter().any(|x| matches!(x, Sym::Reaction(_))) {
                println!("{} output {} depends on {:?}", v.name, i, s.iter().filter(|x| matches!(x, Sym::Reaction(_) | Sym::Temp(_))).collect::<Vec<_>>());
            }
        }
        for (i, &b) in v.program.bindings.iter().enumerate() {
            let s = eq.arena.symbols(b);
            if s.iter().any(|x| matches!(x, Sym::Reaction(_))) {
                println!("{} binding {} depends on {:?}", v.name, i, s.iter().filter(|x| matches!(x, Sym::Reaction(_))).collect::<Vec<_>>());
            }
        }
        break;
    }
}
