#!/usr/bin/env bash
# Re-optimises the shipped swings: every golfer with every club of a
# scenario (SCENARIO, default the reference models/golfer6.swing.json; the
# other reading: SCENARIO=models/golfer6.free-timing.swing.json), and writes
# the controls into that scenario file.
#
# Pass 1: `gsim optimize` (CMA-ES with BIPOP restarts, seeds 1..SEEDS, default
# 2, default budget unless BUDGET is set) for each golfer and club; the best
# seed is kept (one CMA-ES run of 20000 evaluations lands in a worse basin
# about one time in four).
# Pass 2: the clubs of one golfer differ only in shaft stiffness, so the
# optimum of one club is a good start for another: each golfer/club is
# re-searched from the pass-1 controls of each of the golfer's other clubs
# (`--start`, REFINE evaluations each, default 3000), and the best of all its
# searches is shipped. A global search that lands in a slightly worse basin
# for one club is thereby not mistaken for an effect of the shaft.
#
# With CALIBRATE=1 the golfers' strengths are calibrated first (`gsim
# calibrate --seed 1` under the scenario, ~10 minutes): its lines replace the
# scenario's golfer parameter sets in models/golfer6.gmodel and gsim is
# rebuilt before the searches; without it the model's strengths are used.
#
#   CALIBRATE=1 scripts/ship-swings.sh  # the whole protocol, ~45 minutes on 2 cores
#   scripts/ship-swings.sh            # the searches alone, ~20-35 minutes
#   SEEDS=1 BUDGET=5000 REFINE=1000 scripts/ship-swings.sh
#   FROM_SHIPPED=1 REFINE_SEED=2 scripts/ship-swings.sh   # pass 2 only, from the shipped controls
#   CLUBS=rigid scripts/ship-swings.sh  # re-ship some clubs; the others' shipped controls start pass 2
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked
scenario=${SCENARIO:-models/golfer6.swing.json}
out=$(mktemp -d)
if [[ -n "${CALIBRATE:-}" ]]; then
  ./target/release/gsim calibrate --scenario "$scenario" --seed 1 > "$out/calibrated.gmodel"
  # Each `parameters SET: ...` line printed replaces that set's line.
  python3 - models/golfer6.gmodel "$out/calibrated.gmodel" <<'PY'
import pathlib, re, sys
model, lines = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2]).read_text().splitlines()
text = model.read_text()
for line in lines:
    m = re.fullmatch(r"parameters (\S+): .*", line)
    if not m:
        continue
    text, n = re.subn(rf"^parameters {re.escape(m.group(1))}: .*$", lambda _: line, text, count=1, flags=re.M)
    if n != 1:
        sys.exit(f"{model} has no parameter set `{m.group(1)}` to replace")
    print(line)
model.write_text(text)
PY
  cargo build --release --locked
fi
# A copy, so that a rebuild while the searches run does not change them.
cp ./target/release/gsim "$out/gsim"
gsim=$out/gsim
budget=()
if [[ -n "${BUDGET:-}" ]]; then budget=(--budget "$BUDGET"); fi
refine=${REFINE:-3000}
golfers=(slow medium fast)
all_clubs=(flexible regular stiff rigid)
read -r -a clubs <<< "${CLUBS:-${all_clubs[*]}}"
# The clubs not re-shipped keep their controls, which start pass 2.
python3 - "$scenario" "$out" "${clubs[@]}" <<'PY'
import json, pathlib, sys
s = json.loads(pathlib.Path(sys.argv[1]).read_text())
for key, controls in s["controls"].items():
    golfer, club = key.split("/")
    if club not in sys.argv[3:]:
        (pathlib.Path(sys.argv[2]) / f"{golfer}-{club}.json").write_text(json.dumps({"controls": controls}))
PY
if [[ -n "${FROM_SHIPPED:-}" ]]; then
  # No pass 1: the shipped controls start pass 2, each combination's own
  # included (after a small change of the model, e.g. a recalibration).
  python3 - "$scenario" "$out" <<'PY'
import json, pathlib, sys
s = json.loads(pathlib.Path(sys.argv[1]).read_text())
for key, controls in s["controls"].items():
    golfer, club = key.split("/")
    (pathlib.Path(sys.argv[2]) / f"{golfer}-{club}.json").write_text(json.dumps({"controls": controls}))
PY
  # The shipped swings compete too: a refinement may end below its start.
  for golfer in "${golfers[@]}"; do
    for club in "${clubs[@]}"; do
      "$gsim" swing --scenario "$scenario" --golfer "$golfer" --club "$club" --json | python3 -c '
import json, sys
swing, controls = json.load(sys.stdin), json.load(open(sys.argv[1]))["controls"]
print(json.dumps({k: swing[k] for k in ("golfer", "club", "objective", "clubhead_speed")} | {"controls": controls}))
' "$out/$golfer-$club.json" > "$out/$golfer-$club.shipped.json"
    done
  done
fi
for golfer in "${golfers[@]}"; do
  for club in "${clubs[@]}"; do
    [[ -n "${FROM_SHIPPED:-}" ]] && continue
    for seed in $(seq 1 "${SEEDS:-2}"); do
      echo "pass 1: $golfer/$club seed $seed" >&2
      "$gsim" optimize --scenario "$scenario" --golfer "$golfer" --club "$club" --method cmaes --seed "$seed" "${budget[@]}" --json \
        > "$out/$golfer-$club.seed-$seed.json"
    done
    # The best seed starts pass 2.
    python3 - "$out/$golfer-$club.json" "$out/$golfer-$club".seed-*.json <<'PY'
import json, pathlib, sys
runs = [json.loads(pathlib.Path(f).read_text()) for f in sys.argv[2:]]
pathlib.Path(sys.argv[1]).write_text(json.dumps(max(runs, key=lambda r: r["objective"])))
PY
  done
done
for golfer in "${golfers[@]}"; do
  for club in "${clubs[@]}"; do
    for from in "${all_clubs[@]}"; do
      [[ "$from" == "$club" && -z "${FROM_SHIPPED:-}" ]] && continue
      echo "pass 2: $golfer/$club from the $from optimum" >&2
      "$gsim" optimize --scenario "$scenario" --golfer "$golfer" --club "$club" --method cmaes --seed "${REFINE_SEED:-1}" --budget "$refine" \
        --start "$out/$golfer-$from.json" --json > "$out/$golfer-$club.from-$from.json"
    done
  done
done
python3 - "$scenario" "$out" <<'PY'
import json, pathlib, sys
scenario, out = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
s = json.loads(scenario.read_text())
best = {}
for f in sorted(out.glob("*.*.json")):
    opt = json.loads(f.read_text())
    key = f"{opt['golfer']}/{opt['club']}"
    if key not in best or opt["objective"] > best[key][0]["objective"]:
        best[key] = (opt, f.stem)
for key, (opt, stem) in sorted(best.items()):
    print(f"{key:<16} objective {opt['objective']:.3f}  speed {opt['clubhead_speed']:.3f} m/s  ({stem})")
s["controls"] = dict(sorted((s["controls"] | {key: opt["controls"] for key, (opt, _) in best.items()}).items()))
scenario.write_text(json.dumps(s, indent=2, ensure_ascii=False) + "\n")
PY
