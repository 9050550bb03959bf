//! Checks a model file and prints the summary or the errors.
fn main() {
    let path = std::env::args().nth(1).expect("usage: check FILE");
    match model_dsl::compile_path(std::path::Path::new(&path)) {
        Ok(c) => print!("{}", model_dsl::summary(&c.model)),
        Err(e) => {
            eprint!("{}", e.render());
            std::process::exit(1)
        }
    }
}
