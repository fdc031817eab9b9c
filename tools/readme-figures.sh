#!/usr/bin/env bash
# Reproduces the twin's figures that README.md quotes outside the experiment's own
# table (run `sismo experiment` for that one): precision's accuracy table, the
# balanced design, the friction fit, drive iteration with its error budget, and the
# default robustness study. Every figure printed here comes from a file the product
# writes (summary.json, design.json, study.json), read with jq.
#
#   tools/readme-figures.sh [SISMO] [WORKDIR]
#
# SISMO defaults to target/release/sismo, WORKDIR to a fresh temporary folder.
# About five minutes on the project machine.
set -euo pipefail
SISMO=${1:-target/release/sismo}
SISMO=$(realpath "$SISMO")
W=${2:-$(mktemp -d)}
mkdir -p "$W"
cd "$W"
command -v jq >/dev/null || { echo "jq is needed (apt-get install jq)" >&2; exit 2; }
say() { printf '%s\n' "$*"; }
pct() { jq -r "$1 * 100 | . * 100 | round / 100" "$2"; }

RANDOM30=(--reference random --band 2,45 --peak 0.5 --duration 30)
ELC=(--reference elcentro --time-scale 0.5 --peak 0.5)
NR108=(--reference northridge --time-scale 0.5 --peak 1.08)
NR05=(--reference northridge --time-scale 0.5 --peak 0.5)

run_row() { # design label args...
  local d=$1 label=$2; shift 2
  "$SISMO" run --design "$d" --controller precision --noise-seed 7 "$@" --out "run-$label" >/dev/null
  say "  $label: measured $(pct .rms_index "run-$label/summary.json") %, true $(pct .rms_index_true_accel "run-$label/summary.json") %"
}

say "== precision, default twin (README: Accuracy without iteration)"
"$SISMO" design --out design.json >/dev/null
run_row design.json random30 "${RANDOM30[@]}"
run_row design.json elcentro "${ELC[@]}"
run_row design.json northridge108 "${NR108[@]}"
run_row design.json northridge05 "${NR05[@]}"
say "  design notes (sensing share and validation runs):"
jq -r '.notes[]? | select(test("sensing|share|validation|¾|½"; "i"))' design.json | sed 's/^/    /'
say "  validation runs (measured, platform estimated, the twin's truth):"
jq -r '.. | objects | select(has("rms_index_platform_estimate")) | "    \(.controller): \(.rms_index * 10000 | round / 100) / \(.rms_index_platform_estimate * 10000 | round / 100) / \(.rms_index_true * 10000 | round / 100) %"' design.json
say "  friction fit:"
fric() { jq -c '.friction.fit | {model: .model, mass_kg, residual_rms_n}' "$1" | sed 's/^/    /'; }
fric design.json

say "== payload doubled"
"$SISMO" rig --print-default | sed 's/^payload_kg = .*/payload_kg = 300.0/' > heavy.toml
"$SISMO" design --rig heavy.toml --out heavy.json >/dev/null
run_row heavy.json heavy-random30 --rig heavy.toml "${RANDOM30[@]}"
run_row heavy.json heavy-elcentro --rig heavy.toml "${ELC[@]}"
run_row heavy.json heavy-northridge05 --rig heavy.toml "${NR05[@]}"
run_row heavy.json heavy-northridge108 --rig heavy.toml "${NR108[@]}"
fric heavy.json

say "== balanced design"
"$SISMO" design --track balanced --out bal.json >/dev/null
run_row bal.json bal-random30 "${RANDOM30[@]}"
run_row bal.json bal-elcentro "${ELC[@]}"
run_row bal.json bal-northridge108 "${NR108[@]}"
jq -c '.sensing | {share, floor, floor_true}' run-bal-random30/summary.json | sed 's/^/    /'

iter_row() { # design label args...
  local d=$1 label=$2; shift 2
  "$SISMO" iterate --design "$d" "$@" --out "it-$label" 2>&1 | grep -E "noise floor|iteration [0-9]+ at|left in the best run" | sed 's/^/    /'
  local s="it-$label/summary.json"
  say "  $label: best true $(pct .rms_index_true_accel "$s") %, measured $(pct .rms_index "$s") %, sensed $(pct .rms_index_sensed "$s") %, noise floor $(pct .noise_floor "$s") %"
}

say "== drive iteration (README: Drive iteration)"
iter_row design.json random30 --iterations 3 "${RANDOM30[@]}"
iter_row design.json elcentro --iterations 3 "${ELC[@]}"
iter_row design.json northridge108 --iterations 3 "${NR108[@]}"

say "== zero sensor noise, 8 iterations"
"$SISMO" rig --print-default | sed 's/^accel_noise_rms_m_s2 = .*/accel_noise_rms_m_s2 = 0.0/' > nonoise.toml
"$SISMO" design --rig nonoise.toml --out dn.json >/dev/null
iter_row dn.json nonoise-random30 --rig nonoise.toml --iterations 8 "${RANDOM30[@]}"
iter_row dn.json nonoise-elcentro --rig nonoise.toml --iterations 8 "${ELC[@]}"

say "== a design identified to 400 Hz, rod accelerometer (random, 10 s)"
"$SISMO" design --ident-band 2,400 --out d400.json >/dev/null
iter_row d400.json d400 --iterations 3 --reference random --band 2,45 --peak 0.5

say "== platform accelerometer"
"$SISMO" rig --print-default | sed 's/^accelerometer = .*/accelerometer = "table"/' > plat.toml
"$SISMO" design --rig plat.toml --out dp.json >/dev/null
"$SISMO" design --rig plat.toml --ident-band 2,400 --out dp400.json >/dev/null
iter_row dp.json plat100 --rig plat.toml --iterations 3 "${RANDOM30[@]}"
iter_row dp400.json plat400 --rig plat.toml --iterations 3 "${RANDOM30[@]}"

say "== the default study, 16 variants"
"$SISMO" study --design design.json --variants 16 --out study >/dev/null 2>&1
jq -c '.summary[] | {controller, reference, nominal, worst, worst_variant, unstable: [.unstable_or_failed[].variant]}' study/study.json | sed 's/^/    /'
say "work folder: $W"
