//! Generates Rust for every bundled model (see `BUNDLED` in src/lib.rs) with
//! the same code generator as `gsim codegen` and the `gmodel!` macro.

/// Model files compiled into this crate, relative to this folder. Keep in step
/// with the `bundled!` list in src/lib.rs.
const BUNDLED: &[&str] = &[
    "golfer6.gmodel",
    "golfer6-rigid.gmodel",
    "club4.gmodel",
    "shaftspecs.gmodel",
    "teaching/pendulum.gmodel",
    "teaching/double-pendulum3d.gmodel",
    "teaching/top.gmodel",
    "teaching/spring-mass.gmodel",
    "teaching/fourbar.gmodel",
    "scaling/golfer-arm.gmodel",
    "tests/hostile-names.gmodel",
];

fn main() {
    let dir = std::path::PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR").expect("set by cargo"));
    for rel in BUNDLED {
        let path = dir.join(rel);
        let stem = path.file_stem().expect("a file").to_string_lossy().replace('-', "_");
        codegen::build_rs(&path, &out.join(format!("{stem}.rs")));
    }
}
