#!/usr/bin/env bash
# A state policy from scratch in one hour on one core (docs/results.md, "Session 25"): the fast
# preset with a slowed, open-handed approach, whose zero-residual replay already lifts, then the
# low-noise fine-tune with the hold-phase penalties.
#
#   bash examples/scratch_one_hour.sh SEQUENCE OUT [CPU] [HOLD_REWARD_JSON]
#
# Phase 1: P1_STEPS (default 600000) env steps of `--preset fast` on SEQUENCE with
#   fit_root_in_range, approach_slowdown SLOWDOWN (default 3) and approach_open OPEN (default 0.35):
#   the approach takes three times the human's pace, so the kp 175 root servos arrive at the
#   pre-grasp pose, and the fingers stay 35 % open until the palm is there, so they close on the
#   object instead of pushing it away (docs/results.md, "Session 25": the replay alone lifts the can).
#   The slowed approach touches the object in its last steps, so the reward's
#   pregrasp_contact_terminates is off in both phases (upstream's rule would end every such episode).
#   The policy starts with log-std LOG_STD (default -2.0, the preset's is -1.0): at -1.0 the
#   exploration noise alone loses the replay's grasp (mean lift 0.5 cm against 1.8 cm at -2.0).
# Phase 2: the low-noise fine-tune (log-std -2.0, rate 1e-4 decaying linearly) with the hold-phase
#   penalties of HOLD_REWARD_JSON (default: the can's), sized to the rest of BUDGET seconds
#   (default 3600) at 85 % of phase 1's speed. OUT/p2/last.zip is the policy.
# CPU pins both phases to one core with taskset (leave it out, or "-", to run unpinned).
# Needs VIVIDEX_DATA or DATA_DIR (default ../shared/vividex-data).
set -euo pipefail
SEQ=$1; OUT=$2; CPU=${3:--}
HOLD=${4:-'{"gate_hand_term": false, "hold_qvel_penalty": 0.5, "hold_approach_penalty": 50.0, "hold_approach_time": 0.05}'}
BUDGET=${BUDGET:-3600}; P1_STEPS=${P1_STEPS:-600000}; DATA=${DATA_DIR:-${VIVIDEX_DATA:-../shared/vividex-data}}
SLOWDOWN=${SLOWDOWN:-3.0}; OPEN=${OPEN:-0.35}; LOG_STD=${LOG_STD:--2.0}
PIN=(); [ "$CPU" != "-" ] && PIN=(taskset -c "$CPU")
mkdir -p "$OUT"
T0=$(date +%s)
"${PIN[@]}" vividex train-state --preset fast --trajectory "$SEQ" \
  --preset-overrides "{\"log_std_init\": $LOG_STD}" \
  --env-kwargs "{\"fit_root_in_range\": true, \"approach_slowdown\": $SLOWDOWN, \"approach_open\": $OPEN, \"reward\": {\"gate_hand_term\": false, \"pregrasp_contact_terminates\": false}}" \
  --data-dir "$DATA" --steps "$P1_STEPS" --out "$OUT/p1" --eval-every 100000 --eval-episodes 10 \
  --curriculum-every 100000 --checkpoint-every 100000 --no-progress > "$OUT/p1.log" 2>&1
HOLD=$(python -c "import json, sys; print(json.dumps({**json.loads(sys.argv[1]), 'pregrasp_contact_terminates': False}))" "$HOLD")
source "$(dirname "$0")/one_hour_phase2.sh"
