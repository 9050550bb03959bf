#!/usr/bin/env bash
# Re-optimises the shipped swings: every golfer with every club of the
# reference scenario, and writes the controls into models/golfer6.swing.json.
#
# Pass 1: `gsim optimize` (CMA-ES with IPOP restarts, seed 1, default budget
# unless BUDGET is set) for each golfer and club.
# Pass 2: the clubs of one golfer differ only in shaft stiffness, so the
# optimum of one club is a good start for another: each golfer/club is
# re-searched from the pass-1 controls of each of the golfer's other clubs
# (`--start`, REFINE evaluations each, default 3000), and the best of all its
# searches is shipped. A global search that lands in a slightly worse basin
# for one club is thereby not mistaken for an effect of the shaft.
#
# Run `gsim calibrate` first if the golfers' strengths changed, paste its
# lines into models/golfer6.gmodel and rebuild.
#
#   scripts/ship-swings.sh            # ~10 minutes on 2 cores
#   BUDGET=5000 REFINE=1000 scripts/ship-swings.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked
gsim=./target/release/gsim
scenario=models/golfer6.swing.json
out=$(mktemp -d)
budget=()
if [[ -n "${BUDGET:-}" ]]; then budget=(--budget "$BUDGET"); fi
refine=${REFINE:-3000}
golfers=(slow medium fast)
clubs=(flexible regular stiff rigid)
for golfer in "${golfers[@]}"; do
  for club in "${clubs[@]}"; do
    echo "pass 1: $golfer/$club" >&2
    "$gsim" optimize --golfer "$golfer" --club "$club" --method cmaes --seed 1 "${budget[@]}" --json > "$out/$golfer-$club.json"
  done
done
for golfer in "${golfers[@]}"; do
  for club in "${clubs[@]}"; do
    for from in "${clubs[@]}"; do
      [[ "$from" == "$club" ]] && continue
      echo "pass 2: $golfer/$club from the $from optimum" >&2
      "$gsim" optimize --golfer "$golfer" --club "$club" --method cmaes --seed 1 --budget "$refine" \
        --start "$out/$golfer-$from.json" --json > "$out/$golfer-$club.from-$from.json"
    done
  done
done
python3 - "$scenario" "$out" <<'PY'
import json, pathlib, sys
scenario, out = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
s = json.loads(scenario.read_text())
best = {}
for f in sorted(out.glob("*.json")):
    opt = json.loads(f.read_text())
    key = f"{opt['golfer']}/{opt['club']}"
    if key not in best or opt["objective"] > best[key][0]["objective"]:
        best[key] = (opt, f.stem)
for key, (opt, stem) in sorted(best.items()):
    print(f"{key:<16} objective {opt['objective']:.3f}  speed {opt['clubhead_speed']:.3f} m/s  ({stem})")
s["controls"] = {key: opt["controls"] for key, (opt, _) in sorted(best.items())}
scenario.write_text(json.dumps(s, indent=2) + "\n")
PY
