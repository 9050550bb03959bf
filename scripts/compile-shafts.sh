#!/usr/bin/env bash
# Release build time of the generated code for the N-segment shaft models
# (issue 4 benchmark): each model's `gsim codegen` output compiled as its
# own crate against gsim-system, with the workspace's release settings.
# The dependencies are built first, so the time is the generated crate's.
#
#   scripts/compile-shafts.sh          # shafts of 4, 8 and 12 segments
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
cargo build --release --locked -p gsim >&2
work=$(mktemp -d)
export CARGO_TARGET_DIR="$work/target"
for n in ${SHAFTS:-4 8 12}; do
  crate="$work/shaft$n"
  mkdir -p "$crate/src"
  cat > "$crate/Cargo.toml" <<TOML
[package]
name = "shaft$n"
version = "0.0.0"
edition = "2024"

[dependencies]
gsim-system = { path = "$root/sim-runtime/system" }

[profile.release]
opt-level = 3
codegen-units = 16

[workspace]
TOML
  : > "$crate/src/lib.rs"
  cargo build --release --quiet --manifest-path "$crate/Cargo.toml" >&2
  ./target/release/gsim codegen "models/scaling/golfer-shaft$n.gmodel" > "$crate/src/lib.rs"
  size=$(wc -c < "$crate/src/lib.rs")
  start=$(date +%s.%N)
  cargo build --release --quiet --manifest-path "$crate/Cargo.toml" >&2
  end=$(date +%s.%N)
  printf 'shaft %2d segments: %8d bytes of generated code, release build %.1f s\n' "$n" "$size" "$(python3 -c "print($end - $start)")"
done
