#!/usr/bin/env bash
# A state policy from scratch with the object servo (docs/results.md, "Session 26" and "Session 27"):
# one phase of the fast preset from the zero-residual start, whose replay already lifts the tomato
# soup can and the large clamp and, with the servo, ends them within 3 cm of the goal. The committed
# can and clamp policies are this script's runs: 19 and 30 min on one core, SR10 / SR3 over 300
# episodes 0.99 / 0.96 and 0.99 / 0.89.
#
#   bash examples/servo_from_scratch.sh SEQUENCE OUT [CPU] [OPEN] [STEPS]
#
# Env: fit_root_in_range, approach_slowdown 3, approach_open OPEN (default 0.35; 0.2 for the
#   clamp), object_servo (4, 0.36): the root slides track the held object's reference position.
# Reward: the fast preset's (gate_hand_term off) with pregrasp_contact_terminates off (the slowed
#   approach touches the object) and imitation_success_err 0.2 m (the served object trails the
#   reference's last frames by 10-16 cm and reaches the goal only in the hold phase, which
#   upstream's 5 cm check ends in train mode).
# PPO: log-std -3.0 (at -2.0 the exploration noise loses the replay's grasp in half the
#   episodes), rate 1e-4 decaying linearly, STEPS env steps (default 600000), eval, curriculum and
#   checkpoints every 100000. The first WARMUP env steps (default 100000, "Session 27") train
#   only the value net: without it PPO's first updates, on a critic that has fitted no return
#   yet, take the can from the replay's SR10 0.98 down to 0.53-0.83 (seed 0) and to 0.60-0.85 after
#   its first checkpoint (seed 1); with it every checkpoint of three runs keeps SR10 >= 0.86.
#   OUT/best.zip is the best 20-episode evaluation (SR10, then SR3).
# GRASP=1 (default 0) first runs `vividex grasp-search` in the same env kwargs (docs/results.md,
#   "Session 28"): a palm offset over the manipulation phase (and a grasp_squeeze) under which the
#   zero-residual replay lifts the object (the mug: its replayed grasp slides off), written to
#   OUT/grasp.json and added to the env kwargs; its time counts in the total. SQUEEZE (default
#   "1.0 1.5") lists the grasp_squeeze values it tries.
# SEED (default 0) is train-state's --seed.
# AT_LIFT=1 (default 0) adds grasp_squeeze_at_lift: the squeeze starts at the reference's lift
#   frame, not at the end of the pre-grasp (the mustard bottle's replay lifts only so, "Session 30").
# SERVO (default "4.0, 0.36") is the object servo's (gain, damping[, integral]); "4.0, 0.36, 4.0"
#   adds the integral term (it removes most of the sugar box's sag in its replay, not the
#   bottle's; "Session 30").
# CPU pins the run to one core with taskset (leave it out, or "-", to run unpinned).
# Needs VIVIDEX_DATA or DATA_DIR (default ../shared/vividex-data).
set -euo pipefail
SEQ=$1; OUT=$2; CPU=${3:--}; OPEN=${4:-0.35}; STEPS=${5:-600000}; WARMUP=${WARMUP:-100000}
DATA=${DATA_DIR:-${VIVIDEX_DATA:-../shared/vividex-data}}
PIN=(); [ "$CPU" != "-" ] && PIN=(taskset -c "$CPU")
GRASP=${GRASP:-0}; SQUEEZE=${SQUEEZE:-1.0 1.5}; SEED=${SEED:-0}; SERVO=${SERVO:-4.0, 0.36}; AT_LIFT=${AT_LIFT:-0}
mkdir -p "$OUT"
T0=$(date +%s)
LIFT=""; [ "$AT_LIFT" = 1 ] && LIFT="\"grasp_squeeze_at_lift\": true, "
ENV="{$LIFT\"fit_root_in_range\": true, \"approach_slowdown\": 3.0, \"approach_open\": $OPEN, \"object_servo\": [$SERVO], \"reward\": {\"gate_hand_term\": false, \"pregrasp_contact_terminates\": false, \"imitation_success_err\": 0.2}}"
if [ "$GRASP" = 1 ]; then
  "${PIN[@]}" vividex grasp-search --trajectory "$SEQ" --env-kwargs "$ENV" --data-dir "$DATA" \
    --squeeze $SQUEEZE --out "$OUT/grasp.json" > "$OUT.grasp.log" 2>&1
  ENV=$(python -c 'import json, sys; e = json.loads(sys.argv[1]); e.update(json.load(open(sys.argv[2]))["env_kwargs"]); print(json.dumps(e))' "$ENV" "$OUT/grasp.json")
fi
"${PIN[@]}" vividex train-state --preset fast --trajectory "$SEQ" \
  --preset-overrides "{\"log_std_init\": -3.0, \"learning_rate\": 1e-4, \"lr_schedule\": \"linear\", \"policy_warmup_steps\": $WARMUP}" \
  --env-kwargs "$ENV" --seed "$SEED" \
  --data-dir "$DATA" --steps "$STEPS" --out "$OUT" --eval-every 100000 --eval-episodes 20 \
  --curriculum-every 100000 --checkpoint-every 100000 --no-progress > "$OUT.log" 2>&1
echo "total $(( $(date +%s) - T0 )) s; policy $OUT/best.zip"
