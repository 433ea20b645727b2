# Phase 2 of examples/transfer_one_hour.sh and examples/scratch_one_hour.sh, sourced by both after
# their phase 1: the low-noise fine-tune (log-std -2.0, rate 1e-4 decaying linearly) with the
# hold-phase penalties HOLD, from OUT/p1/last.zip, sized to the rest of BUDGET seconds since T0 at
# 85 % of phase 1's speed. Uses the caller's T0, BUDGET, P1_STEPS, OUT, HOLD, DATA and PIN.
T1=$(date +%s); LEFT=$(( BUDGET - (T1 - T0) ))
STEPS=$(python -c "print(max(2048, int(0.85 * $LEFT * $P1_STEPS / max(1, $T1 - $T0)) // 2048 * 2048))")
echo "phase 1: $((T1 - T0)) s; phase 2: $STEPS env steps in the $LEFT s left"
"${PIN[@]}" vividex train-state --init-from "$OUT/p1/last.zip" --log-std -2.0 \
  --preset-overrides '{"learning_rate": 1e-4, "lr_schedule": "linear"}' \
  --env-kwargs "{\"fit_root_in_range\": true, \"reward\": $HOLD}" \
  --data-dir "$DATA" --steps "$STEPS" --out "$OUT/p2" --eval-every 100000 --eval-episodes 10 \
  --checkpoint-every 100000 --no-progress > "$OUT/p2.log" 2>&1
T2=$(date +%s); echo "total $((T2 - T0)) s (phase 1 $((T1 - T0)) s, phase 2 $((T2 - T1)) s); policy $OUT/p2/last.zip"
