#!/usr/bin/env bash
# Mutation testing of the core files (.cargo/mutants.toml's examine_globs):
# each mutant (a plausible bug cargo-mutants plants, one at a time) should
# make a test of its own package fail.
#
#   scripts/mutants.sh                 the core files this branch changed
#                                      against origin/main (or BASE=<rev>)
#   scripts/mutants.sh FILE...         those files (core or not)
#   scripts/mutants.sh --all           every core file (hours on 2 cores)
#
# Results go to target/mutants/ (OUT=... to change): mutants.out/caught.txt,
# missed.txt (the survivors), unviable.txt, timeout.txt. Extra arguments for
# cargo-mutants go after `--` (e.g. `-- -j 2` or `-- --shard 1/4`). The
# survivors of the last full runs, and why they are harmless, are in the
# README's section "Mutation testing".
set -euo pipefail
cd "$(dirname "$0")/.."

if ! cargo mutants --version >/dev/null 2>&1; then
    echo "installing cargo-mutants (once)" >&2
    cargo install --locked cargo-mutants
fi

config=.cargo/mutants.toml
core=$(sed -n '/^examine_globs/,/^]/p' "$config" | grep -o '"[^"]*"' | tr -d '"')

files=()
extra=()
all=0
while [ $# -gt 0 ]; do
    case "$1" in
        --all) all=1 ;;
        --) shift; extra=("$@"); break ;;
        *) files+=("$1") ;;
    esac
    shift
done

if [ "$all" = 1 ]; then
    mapfile -t files <<<"$core"
elif [ ${#files[@]} -eq 0 ]; then
    base=${BASE:-origin/main}
    git rev-parse --verify -q "$base" >/dev/null || base=HEAD~1
    changed=$(git diff --name-only "$base" -- '*.rs')
    for f in $core; do
        if grep -qx "$f" <<<"$changed"; then files+=("$f"); fi
    done
    if [ ${#files[@]} -eq 0 ]; then
        echo "no core file changed since $base; name files, or --all" >&2
        exit 0
    fi
fi

# The config's test settings without its file list, so that -f selects.
settings=$(mktemp)
trap 'rm -f "$settings"' EXIT
sed '/^examine_globs/,/^]/d' "$config" >"$settings"

args=()
for f in "${files[@]}"; do args+=(-f "$f"); done
out=${OUT:-target/mutants}
mkdir -p "$out"
echo "mutating ${files[*]}" >&2
cargo mutants --workspace --config "$settings" "${args[@]}" -o "$out" "${extra[@]}"
