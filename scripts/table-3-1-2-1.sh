#!/usr/bin/env bash
# Our Table 3.1.2.1 next to the thesis's: the shipped swing of every golfer
# with the three flexible clubs, one `gsim swing --json` each.
#
#   scripts/table-3-1-2-1.sh > table.md
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked >&2
out=$(mktemp -d)
for golfer in slow medium fast; do
  for club in flexible regular stiff; do
    ./target/release/gsim swing --golfer "$golfer" --club "$club" --json > "$out/$golfer-$club.json"
  done
done
python3 - "$out" <<'PY'
import json, pathlib, sys
out = pathlib.Path(sys.argv[1])
rows = [  # key, label, thesis values (slow flex/reg/stiff, medium ..., fast ...)
    ("clubhead_speed", "Clubhead Speed (m/s)", [38.02, 38.05, 37.98, 44.96, 44.98, 45.04, 52.94, 52.96, 52.94]),
    ("kick_velocity", "Kick Velocity (m/s)", [5.04, 4.84, 4.89, 7.14, 6.95, 6.88, 10.51, 9.65, 9.55]),
    ("max_kick_velocity", "Max Kick Velocity (m/s)", [5.07, 4.88, 4.91, 7.19, 6.98, 6.89, 10.52, 9.68, 9.56]),
    ("lead_cm", "Lead (cm)", [5.83, 5.78, 5.74, 6.57, 6.25, 6.03, 7.20, 6.87, 6.66]),
    ("max_lead_cm", "Max Lead (cm)", [5.83, 5.78, 5.74, 6.57, 6.25, 6.03, 7.20, 6.87, 6.66]),
    ("toe_down_cm", "Toe-down (cm)", [-1.98, -1.95, -1.79, -2.25, -2.26, -2.11, -2.49, -2.54, -2.42]),
    ("max_toe_down_cm", "Max Toe-down (cm)", [-1.98, -1.96, -1.80, -2.25, -2.27, -2.12, -2.50, -2.55, -2.45]),
    ("dynamic_loft_deg", "Dynamic Loft (deg)", [4.68, 4.62, 4.42, 5.47, 5.20, 4.82, 6.27, 5.97, 5.54]),
    ("dynamic_close_deg", "Dynamic Close (deg)", [4.19, 4.15, 4.01, 4.75, 4.49, 4.23, 5.17, 4.97, 4.65]),
    ("max_lag_cm", "Max Lag (cm)", [-3.00, -2.82, -2.70, -3.67, -3.62, -3.43, -4.79, -4.40, -4.28]),
    ("max_toe_up_cm", "Max Toe-up (cm)", [8.37, 8.60, 7.19, 8.72, 10.2, 9.59, 10.69, 10.09, 9.74]),
    ("time_to_max_toe_up", "Time to Max Toe-up (s)", [.159, .145, .146, .096, .137, .129, .096, .094, .133]),
    ("miss_distance_cm", "Miss distance (cm)", None),
    ("impact_time", "Impact time (s)", None),
]
combos = [(g, c) for g in ("slow", "medium", "fast") for c in ("flexible", "regular", "stiff")]
data = {combo: json.loads((out / f"{combo[0]}-{combo[1]}.json").read_text()) for combo in combos}
print("| quantity | " + " | ".join(f"{g}/{c}" for g, c in combos) + " |")
print("| --- |" + " --- |" * len(combos))
for key, label, thesis in rows:
    cells = []
    for i, combo in enumerate(combos):
        ours = data[combo][key]
        cells.append(f"{ours:.2f} ({thesis[i]:.2f})" if thesis else f"{ours:.2f}")
    print(f"| {label} | " + " | ".join(cells) + " |")
print()
print("Ours (thesis). Shipped controls of models/golfer6.swing.json.")
PY
