#!/usr/bin/env bash
# A state policy from nothing, within the hour on the 2-core machine, for an object whose own
# zero-residual start does not learn in time (the sugar box: docs/results.md, "Session 31"):
# train another object's policy from scratch and fine-tune it on the target sequence.
#
#   bash examples/chain_from_scratch.sh SOURCE_SEQ TARGET_SEQ OUT
#
# Phase 1, both cores:
#   core 0: SOURCE_SEQ from scratch, examples/servo_from_scratch.sh with AT_LIFT=1 GRASP=1
#           SEED=SEED (default 1) and SOURCE_STEPS (default 600000): the mustard bottle's recipe
#           ("Session 30", 29 min) -> OUT/source/last.zip;
#   core 1: `vividex grasp-search` on TARGET_SEQ in the servo env with the integral term
#           (object_servo 4.0, 0.36, 4.0), the squeeze at the end of the pre-grasp
#           -> OUT/target_grasp.json (a palm offset and a grasp_squeeze).
# Phase 2, both cores (the vector env steps on two threads): OUT/source/last.zip fine-tuned on TARGET_SEQ for TARGET_STEPS (default
#   600000) env steps with that grasp, the integral servo and the hold-phase penalty
#   (hold_approach_penalty 50, hold_approach_time 0.05), rate 1e-4 decaying linearly, the first
#   50000 steps training only the value net -> OUT/target/last.zip.
# The last line prints the wall-clock of each phase and the total. PHASE2_ONLY=1 runs phase 2
#   alone on a finished phase 1 in OUT (it then prints phase 1 as 0 s: add the first run's).
# Session 31: phase 1 2014 s (with a benchmark and a second training beside it for part of it),
#   phase 2 1095 s, 51.8 min in all; SR10 / SR3 over 300 episodes 0.98 / 0.89 (the committed
#   sugar box policy). Training is deterministic: phase 1 reproduced session 30's bottle run
#   evaluation for evaluation, and phase 2 on both cores that of a run pinned to one.
# Needs VIVIDEX_DATA or DATA_DIR (default ../shared/vividex-data).
set -euo pipefail
SRC=$1; TGT=$2; OUT=$3
SEED=${SEED:-1}; SOURCE_STEPS=${SOURCE_STEPS:-600000}; TARGET_STEPS=${TARGET_STEPS:-600000}
DATA=${DATA_DIR:-${VIVIDEX_DATA:-../shared/vividex-data}}
export DATA_DIR=$DATA
HERE=$(dirname "$0")
mkdir -p "$OUT"
REWARD='"reward": {"gate_hand_term": false, "pregrasp_contact_terminates": false, "imitation_success_err": 0.2'
SEARCH_ENV="{\"fit_root_in_range\": true, \"approach_slowdown\": 3.0, \"approach_open\": 0.35, \"object_servo\": [4.0, 0.36, 4.0], $REWARD}}"
T0=$(date +%s)
if [ "${PHASE2_ONLY:-0}" != 1 ]; then
AT_LIFT=1 GRASP=1 SEED=$SEED bash "$HERE/servo_from_scratch.sh" "$SRC" "$OUT/source" 0 0.35 "$SOURCE_STEPS" &
SOURCE_PID=$!
taskset -c 1 vividex grasp-search --trajectory "$TGT" --env-kwargs "$SEARCH_ENV" --data-dir "$DATA" \
  --squeeze 1.0 1.5 --out "$OUT/target_grasp.json" > "$OUT/target_grasp.log" 2>&1
wait "$SOURCE_PID"
fi
T1=$(date +%s)
ENV=$(python -c 'import json, sys; e = json.loads(sys.argv[1]); e.update(json.load(open(sys.argv[2]))["env_kwargs"]); print(json.dumps(e))' \
  "{\"grasp_squeeze_at_lift\": false, \"object_servo\": [4.0, 0.36, 4.0], $REWARD, \"hold_approach_penalty\": 50.0, \"hold_approach_time\": 0.05}}" \
  "$OUT/target_grasp.json")
vividex train-state --init-from "$OUT/source/last.zip" --trajectory "$TGT" \
  --preset-overrides '{"learning_rate": 1e-4, "lr_schedule": "linear", "policy_warmup_steps": 50000}' \
  --env-kwargs "$ENV" --data-dir "$DATA" --steps "$TARGET_STEPS" --out "$OUT/target" \
  --eval-every 100000 --eval-episodes 20 --curriculum-every 100000 --checkpoint-every 100000 \
  --no-progress > "$OUT/target.log" 2>&1
T2=$(date +%s)
echo "phase 1 $(( T1 - T0 )) s, phase 2 $(( T2 - T1 )) s, total $(( T2 - T0 )) s; policy $OUT/target/last.zip"
