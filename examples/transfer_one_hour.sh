#!/usr/bin/env bash
# A state policy for a new sequence in about an hour on one core, starting from a committed policy
# of another object (docs/results.md, "Session 24": the tomato soup can from the mustard bottle's
# policy in 58 min, SR10 1.00 / SR3 0.78 over 300 episodes).
#
#   bash examples/transfer_one_hour.sh SRC_ZIP SEQUENCE OUT [CPU] [HOLD_REWARD_JSON]
#
# Phase 1: P1_STEPS (default 500000) env steps from SRC_ZIP on SEQUENCE with fit_root_in_range,
#   the fast preset's reward without hold penalties, log-std -1.5 and a constant rate of 2e-4
#   (what makes the hand take the new object and lift it).
# Phase 2: the low-noise fine-tune (log-std -2.0, rate 1e-4 decaying linearly) with the hold-phase
#   penalties of HOLD_REWARD_JSON (default: the can's), sized to the rest of BUDGET seconds
#   (default 3600) at 85 % of phase 1's speed. OUT/p2/last.zip is the policy.
# CPU pins both phases to one core with taskset (leave it out, or "-", to run unpinned).
# Needs VIVIDEX_DATA or DATA_DIR (default ../shared/vividex-data).
set -euo pipefail
SRC=$1; SEQ=$2; OUT=$3; CPU=${4:--}
HOLD=${5:-'{"gate_hand_term": false, "hold_qvel_penalty": 0.5, "hold_approach_penalty": 50.0, "hold_approach_time": 0.05}'}
BUDGET=${BUDGET:-3600}; P1_STEPS=${P1_STEPS:-500000}; DATA=${DATA_DIR:-${VIVIDEX_DATA:-../shared/vividex-data}}
PIN=(); [ "$CPU" != "-" ] && PIN=(taskset -c "$CPU")
mkdir -p "$OUT"
T0=$(date +%s)
"${PIN[@]}" vividex train-state --init-from "$SRC" --trajectory "$SEQ" --log-std -1.5 \
  --preset-overrides '{"learning_rate": 2e-4}' \
  --env-kwargs '{"reward": {"gate_hand_term": false}, "fit_root_in_range": true}' \
  --data-dir "$DATA" --steps "$P1_STEPS" --out "$OUT/p1" --eval-every 100000 --eval-episodes 10 \
  --checkpoint-every 100000 --no-progress > "$OUT/p1.log" 2>&1
source "$(dirname "$0")/one_hour_phase2.sh"
