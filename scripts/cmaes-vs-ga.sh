#!/usr/bin/env bash
# Evaluations CMA-ES needs to come within 0.05 of the GA's best objective
# (issue 6 benchmark): runs the thesis GA once (200 x 2000, ~9 minutes on 2
# cores) unless GA_BEST is given, then CMA-ES with seeds 1..SEEDS (default 8),
# and prints, per seed, the first evaluation count whose best-so-far is
# within 0.05 of the GA's best (from history.csv).
#
#   scripts/cmaes-vs-ga.sh
#   GA_BEST=38.445 SEEDS=4 scripts/cmaes-vs-ga.sh
#   SCENARIO=golfer6.free-timing.swing.json scripts/cmaes-vs-ga.sh    # the other reading (or a scenario file)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked >&2
gsim=./target/release/gsim
out=$(mktemp -d)
scenario=()
if [[ -n "${SCENARIO:-}" ]]; then scenario=(--scenario "$SCENARIO"); fi
if [[ -z "${GA_BEST:-}" ]]; then
  "$gsim" optimize "${scenario[@]}" --method ga --seed 1 --out "$out/ga" --json > "$out/ga.json"
  GA_BEST=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['objective'])" "$out/ga.json")
  echo "GA: $(python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print(f\"objective {d['objective']:.4f} after {d['evaluations']} evaluations in {d['wall_s']:.0f} s\")" "$out/ga.json")"
fi
for seed in $(seq 1 "${SEEDS:-8}"); do
  "$gsim" optimize "${scenario[@]}" --method cmaes --seed "$seed" --out "$out/cma-$seed" --json > "$out/cma-$seed.json"
done
python3 - "$out" "$GA_BEST" "${SEEDS:-8}" <<'PY'
import csv, json, pathlib, statistics, sys
out, ga_best, seeds = pathlib.Path(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
reached = []
for seed in range(1, seeds + 1):
    opt = json.loads((out / f"cma-{seed}.json").read_text())
    first = None
    for row in csv.DictReader(open(out / f"cma-{seed}" / "history.csv")):
        if row["best_so_far"] and float(row["best_so_far"]) >= ga_best - 0.05:
            first = int(row["evaluations"])
            break
    reached.append(first)
    print(f"seed {seed}: best {opt['objective']:.4f} after {opt['evaluations']} evaluations ({opt['wall_s']:.1f} s); "
          f"within 0.05 of the GA's {ga_best:.4f} at {first if first is not None else 'never'}")
ok = [r for r in reached if r is not None]
print(f"{len(ok)}/{seeds} seeds reach it; median evaluations of those {statistics.median(ok) if ok else 'n/a'} "
      f"({100 * statistics.median(ok) / 400000:.2f}% of the GA's 400000)" if ok else "no seed reaches it")
PY
