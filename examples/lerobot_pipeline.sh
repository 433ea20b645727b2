#!/usr/bin/env bash
# State policy -> LeRobot dataset -> point-cloud policy -> evaluation (docs/lerobot.md).
# Needs the lerobot extra (VIVIDEX_LEROBOT=1 bash scripts/setup.sh). A tiny CPU run by default;
# POLICY=path/to/best.zip uses a PPO state policy (its <zip>.json gives the env) instead of the
# reference replay, and KEEP=success (the default of vividex collect) keeps successful episodes only.
set -euo pipefail
POLICY=${POLICY:-reference}
KEEP=${KEEP:-all}
OUT=${OUT:-runs/lerobot-example}
export HF_HUB_OFFLINE=1
vividex collect --policy "$POLICY" --episodes "${EPISODES:-4}" --keep "$KEEP" --points 512 \
    --root "$OUT/dataset" --repo-id local/vividex-relocate-example
vividex train-visual --dataset "$OUT/dataset" --policy vividex_dp3_cpu --steps "${STEPS:-200}" \
    --batch-size 64 --out "$OUT/dp3"
vividex evaluate "$OUT/dp3" --episodes "${EVAL_EPISODES:-5}" --out "$OUT/eval_dp3"
