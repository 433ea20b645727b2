"""Train a ViViDex state policy with PPO, then evaluate it against the reference replay.

Usage (from the repository root, in the project's venv)::

    python examples/train_state_ppo.py                                   # built-in default env, no data
    python examples/train_state_ppo.py --data-dir ../shared/vividex-data \
        --trajectory ycb-005_tomato_soup_can-20200709-subject-01-20200709_142853 --steps 1000000

The same through the command line::

    vividex train-state --preset fast --trajectory NAME --steps 1000000 --out runs/soup --data-dir DATA
    vividex evaluate runs/soup/best.zip --episodes 100 --data-dir DATA
    vividex evaluate reference --preset fast --episodes 100 --data-dir DATA --trajectory NAME

What it does:

1. ``train()`` with the ``"fast"`` preset (residual actions around the reference, 16 envs stepped in
   Rust, see ``vividex_envs/rl/presets.py``) writes ``config.json``, TensorBoard logs (``OUT/tb``:
   ``tensorboard --logdir OUT/tb``), ``eval.csv``, checkpoints, ``last.zip`` and ``best.zip`` into
   ``--out``. Run it again with ``--resume`` and a larger ``--steps`` to continue.
2. ``evaluate()`` runs the best policy and the reference replay on the same seeds (test mode, stage 2)
   and prints both as a markdown table (SR in %, E_o / E_h in cm).

The default of 20k steps takes about a minute on 2 cores and only checks that everything runs: the
policy still is close to the reference replay then. Success needs ~1e6 steps or more.
"""

from __future__ import annotations

import argparse

from vividex_envs.rl.evaluate import evaluate, markdown_table
from vividex_envs.rl.presets import get_preset
from vividex_envs.rl.train_state import train


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data-dir", default=None, help="data directory (default: $VIVIDEX_DATA, else built-in)")
    ap.add_argument("--trajectory", default=None, help="sequence name or npz path (default: the object's first)")
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--out", default="runs/example_ppo")
    ap.add_argument("--episodes", type=int, default=20, help="evaluation episodes")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()

    summary = train(
        "fast",
        total_steps=a.steps,
        out_dir=a.out,
        seed=a.seed,
        data_dir=a.data_dir,
        trajectory=a.trajectory,
        resume=True,  # continue the run in --out if there is one
        eval_every=max(a.steps // 4, 1024),
        eval_episodes=5,
    )
    print(f"trained to step {summary['num_timesteps']}, curriculum stage {summary['stage']}")

    # The best policy and the reference replay, on the same seeds; the reference runs in the same env
    # settings as the policy (the preset's action mode and simulator options).
    policy = evaluate(f"{a.out}/best.zip", episodes=a.episodes, seed=1000, data_dir=a.data_dir)
    ref_kwargs = {**get_preset("fast").env_kwargs(), **({"trajectory": a.trajectory} if a.trajectory else {})}
    reference = evaluate("reference", episodes=a.episodes, seed=1000, data_dir=a.data_dir, env_kwargs=ref_kwargs)
    print(markdown_table([policy, reference]))


if __name__ == "__main__":
    main()
