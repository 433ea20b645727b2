"""Export a trained state policy for the repository's ``policies/`` folder.

``export_policy(src, dest)`` writes ``dest`` (an SB3 PPO zip, loadable with ``PPO.load``) and
``dest.json`` beside it with the ``gym.make`` keyword arguments the policy was trained with (everything
but ``data_dir`` and ``mode``), its env id, preset, seed, step count and curriculum stage. The Adam
moment estimates are dropped (a fresh optimizer state is stored instead), which cuts the zip to about
a third; the network, its observation normaliser and the action distribution are kept bit for bit,
so evaluation, resumed fine-tuning and data collection behave as with the source checkpoint.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from vividex_envs.rl.evaluate import sidecar_path

__all__ = ["export_policy"]


def export_policy(src: str | os.PathLike, dest: str | os.PathLike, extra: dict[str, Any] | None = None) -> Path:
    """Copies the policy ``src`` (a ``.zip`` with its ``.json`` sidecar, or a run directory: its
    ``best.zip``) to ``dest`` and ``dest.json``. Raises FileNotFoundError naming a missing file."""
    from stable_baselines3 import PPO

    src = Path(src)
    if src.is_dir():
        src = src / "best.zip"
    if not src.is_file():
        raise FileNotFoundError(f"policy {str(src)!r} does not exist")
    side_path = sidecar_path(src)
    if not side_path.is_file():
        raise FileNotFoundError(f"policy sidecar {str(side_path)!r} does not exist (written by vividex train-state)")
    side = json.loads(side_path.read_text())
    model = PPO.load(str(src), device="cpu")
    pol = model.policy
    pol.optimizer = pol.optimizer_class(pol.parameters(), lr=model.lr_schedule(1.0), **pol.optimizer_kwargs)
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(dest))
    kwargs = {k: v for k, v in side.get("env_kwargs", {}).items() if k not in ("data_dir", "mode")}
    meta = {
        "env_id": side.get("env_id", "ViViDex-Relocate-v0"),
        "env_kwargs": kwargs,
        "preset": side.get("preset"),
        "seed": side.get("seed"),
        "num_timesteps": side.get("num_timesteps"),
        "stage": side.get("stage"),
        **({"init_from": side["init_from"]} if side.get("init_from") else {}),
        **(extra or {}),
    }
    sidecar_path(dest).write_text(json.dumps(meta, indent=2, default=str) + "\n")
    return dest
