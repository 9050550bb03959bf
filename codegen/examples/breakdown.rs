//! Scratch: incremental cost of each output of a variant's full tape over its RHS.
use codegen::program::Program;
use codegen::tape::Tape;
fn main() {
    let path = std::env::args().nth(1).expect("usage: breakdown FILE");
    let c = model_dsl::compile_path(std::path::Path::new(&path)).unwrap();
    let eq = codegen::derive(&c.model).unwrap();
    let v = &eq.variants[0];
    let build = |roots: Vec<codegen::expr::ExprId>| {
        let p = Program { bindings: v.program.bindings.clone(), outputs: roots.clone() };
        Tape::build(&eq.arena, &p, roots.len(), &eq.layout, eq.layout.n_inputs()).unwrap().arith_ops()
    };
    let rhs: Vec<_> = v.program.outputs[..v.rhs_len].to_vec();
    let base = build(rhs.clone());
    println!("rhs {base}");
    let nr = eq.layout.reactions.len();
    let mut with_r = rhs.clone();
    with_r.extend(&v.program.outputs[v.rhs_len..v.rhs_len + nr]);
    let br = build(with_r.clone());
    println!("+reactions {}", br - base);
    let mut costs = Vec::new();
    for (i, name) in eq.layout.outputs.iter().enumerate() {
        let mut r = with_r.clone();
        r.push(v.program.outputs[v.rhs_len + nr + i]);
        costs.push((build(r) - br, name.clone()));
    }
    costs.sort();
    costs.reverse();
    for (c, n) in costs.iter().take(15) {
        println!("  {n}: +{c}");
    }
    println!("full {}", build(v.program.outputs.clone()));
}
