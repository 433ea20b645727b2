"""Evaluate a state policy (an SB3 PPO zip) or the reference replay on ViViDex-Relocate-v0.

Metrics per episode are the env's ``info["episode_metrics"]`` at the episode end (spec section 7):
SR10 / SR5 / SR3 (final object-goal distance below 10 / 5 / 3 cm), E_o (mean object error to the
reference), E_h (mean fingertip error), SR_o (fraction of frames with object error <= 1 cm), SR_h
(fraction of frames with fingertip error <= 5 cm), plus max_lift and pre-grasp success.

Episode ``k`` is reset with seed ``seed + k``, so two evaluations with the same seed see the same
goals and augmentations (and a policy and the reference replay can be compared episode by episode).

Which env a policy is evaluated in: ``env_kwargs`` if given, else the ``<policy>.json`` written
beside each zip by ``train()`` (key ``env_kwargs``; a flat dict of gym.make keyword arguments is
accepted too), else the ``config.json`` of the run directory. ``data_dir``, ``mode`` and ``stage``
never come from there: they are arguments here.

Example::

    from vividex_envs.rl.evaluate import evaluate
    res = evaluate("runs/soup/best.zip", episodes=100, data_dir="../shared/vividex-data")
    print(res["mean"]["SR10"])
    base = evaluate("reference", episodes=100, data_dir="../shared/vividex-data",
                    env_kwargs={"trajectory": "ycb-005_tomato_soup_can-20200709-subject-01-20200709_142853"})
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

__all__ = [
    "METRIC_KEYS",
    "evaluate",
    "load_policy_metadata",
    "markdown_table",
    "run_episodes",
    "sidecar_path",
    "summarize",
    "write_outputs",
]

#: Metrics of the results table, in order.
METRIC_KEYS = ("SR10", "SR5", "SR3", "E_o", "E_h", "SR_o", "SR_h")
#: Gymnasium id -> task name of the state-policy envs.
ENV_TASKS = {"ViViDex-Relocate-v0": "relocate", "ViViDex-Pour-v0": "pour", "ViViDex-PlaceInside-v0": "place_inside"}
#: Further per-episode values kept in the rows.
_EXTRA_KEYS = ("success", "max_lift", "final_goal_distance", "pregrasp_success", "pregrasp_error")
#: Env kwargs that are never taken from stored metadata (they are evaluation arguments).
_NOT_STORED = ("data_dir", "mode", "stage", "render_mode")

ActFn = Callable[[np.ndarray, Any], np.ndarray]


def sidecar_path(policy_zip: str | os.PathLike) -> Path:
    """``<policy>.json`` beside ``<policy>.zip``: the env kwargs and training state of that policy."""
    p = Path(policy_zip)
    return p.with_suffix(".json") if p.suffix == ".zip" else p.with_name(p.name + ".json")


def _resolve_policy_path(policy_path: str | os.PathLike) -> Path:
    p = Path(policy_path).expanduser()
    if p.is_dir():  # a run directory: its best policy, else its last one
        for name in ("best.zip", "last.zip"):
            if (p / name).is_file():
                return p / name
        raise FileNotFoundError(f"run directory {str(p)!r} holds neither best.zip nor last.zip")
    if not p.exists() and p.suffix != ".zip" and p.with_suffix(".zip").is_file():
        p = p.with_suffix(".zip")  # SB3 style: the path without .zip
    if not p.is_file():
        raise FileNotFoundError(f"policy {str(p)!r} does not exist (give a .zip, a run directory or 'reference')")
    return p


def load_policy_metadata(policy_zip: str | os.PathLike) -> dict[str, Any]:
    """What is known about how a policy zip was trained: ``{"env_kwargs", "source", ...}``.

    Looks at ``<policy>.json``, then ``config.json`` in the zip's folder and the folder above it
    (``checkpoints/ppo_N.zip`` lives one level below its run). Empty env_kwargs if none is found.
    """
    p = Path(policy_zip)
    side = sidecar_path(p)
    if side.is_file():
        meta = json.loads(side.read_text())
        if not isinstance(meta, dict):
            raise ValueError(f"{side}: expected a JSON object, got {type(meta).__name__}")
        kw = meta.get("env_kwargs", None)
        if kw is None:  # a flat dict of gym.make keyword arguments
            kw, meta = meta, {}
        return {**meta, "env_kwargs": _strip(kw), "source": str(side)}
    for folder in (p.parent, p.parent.parent):
        cfg = folder / "config.json"
        if cfg.is_file():
            c = json.loads(cfg.read_text())
            return {"env_kwargs": _strip(c.get("env_kwargs", {})), "data_dir": c.get("data_dir"),
                    "preset": c.get("preset", {}).get("name"), "source": str(cfg)}
    return {"env_kwargs": {}, "source": None}


def _strip(kw: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in dict(kw).items() if k not in _NOT_STORED}


def run_episodes(
    env,
    act: ActFn | str,
    seeds: Iterable[int],
    *,
    deterministic: bool = True,
) -> list[dict[str, Any]]:
    """Run one episode per seed in a single ``ViViDex-Relocate-v0`` env; one row per episode.

    Args:
        env: a ``gym.make("ViViDex-Relocate-v0", ...)`` env.
        act: ``"reference"`` (replay ``env.unwrapped.reference_actions()``), an SB3 model (anything
            with ``predict``), or a callable ``(obs, env) -> action``.
        seeds: reset seed of each episode.
        deterministic: passed to ``model.predict``.
    """
    if isinstance(act, str):
        if act != "reference":
            raise ValueError(f"act must be 'reference', a model or a callable, got {act!r}")
        fn = None
    elif hasattr(act, "predict"):
        model = act

        def fn(obs, _env):
            return model.predict(obs, deterministic=deterministic)[0]
    else:
        fn = act
    rows = []
    for k, s in enumerate(seeds):
        obs, _ = env.reset(seed=int(s))
        ref = env.unwrapped.reference_actions() if fn is None else None
        ret, t, info = 0.0, 0, {}
        while True:
            a = ref[min(t, len(ref) - 1)] if fn is None else fn(obs, env)
            a = np.clip(np.asarray(a, dtype=np.float32), -1.0, 1.0)
            obs, r, terminated, truncated, info = env.step(a)
            ret += float(r)
            t += 1
            if terminated or truncated:
                break
        m = info.get("episode_metrics") or env.unwrapped.metrics()
        row: dict[str, Any] = {"episode": k, "seed": int(s), "return": ret, "length": t,
                               "terminated": bool(terminated)}
        for key in METRIC_KEYS + _EXTRA_KEYS:
            if key in m:
                row[key] = float(m[key])
        rows.append(row)
    return rows


def summarize(rows: list[dict[str, Any]]) -> dict[str, float]:
    """Mean of every numeric column (booleans as fractions), plus ``return_std``."""
    if not rows:
        return {}
    out: dict[str, float] = {}
    for key in rows[0]:
        if key in ("episode", "seed"):
            continue
        vals = [r[key] for r in rows if key in r]
        out[key] = float(np.mean(np.asarray(vals, dtype=np.float64)))
    out["return_std"] = float(np.std([r["return"] for r in rows]))
    out["episodes"] = len(rows)
    return out


def evaluate(
    policy_path: str | os.PathLike,
    episodes: int = 100,
    seed: int = 0,
    data_dir: str | os.PathLike | None = None,
    env_kwargs: dict[str, Any] | None = None,
    mode: str = "test",
    stage: int = 2,
    deterministic: bool = True,
    *,
    trajectory: str | os.PathLike | None = None,
    object: str | None = None,
    out: str | os.PathLike | None = None,
    verbose: bool = False,
    env_overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Evaluate a PPO zip (or ``"reference"``: the reference replay) for ``episodes`` episodes.

    Args:
        policy_path: an SB3 PPO ``.zip``, a run directory (its best.zip, else last.zip) or
            ``"reference"``.
        episodes: number of episodes; episode k is reset with seed ``seed + k``.
        data_dir: data directory; None = ``$VIVIDEX_DATA``, else the one the policy was trained with
            (if it still exists), else the built-in default env.
        env_kwargs: gym.make keyword arguments (minus data_dir/mode/stage); None = the policy's stored
            ones (see the module docstring); ``{}`` for the reference.
        mode: ``"test"`` (fixed 60-step episodes) or ``"train"`` (early termination).
        stage: augmentation stage (2 = full randomisation).
        deterministic: mean action (True) or sampled actions.
        trajectory, object: override the env's trajectory / object (a new trajectory drops the
            stored object, which then follows from the trajectory).
        out: if given, write ``<out>.md`` (table), ``<out>.csv`` (episodes) and ``<out>.json`` (all).
        env_overrides: gym.make keyword arguments merged over the env kwargs chosen above (e.g. the
            policy's stored ones with ``{"tail_ease_steps": 8}``).

    Returns:
        ``{"policy", "mean": {metric: value}, "episodes": [rows], "env_kwargs", "data_dir", "mode",
        "stage", "deterministic", "seed", "timing": {...}}``. SR values are fractions, errors metres.

    Raises:
        FileNotFoundError: missing policy or data directory. ValueError: bad arguments or a policy
        whose spaces do not match the env.
    """
    import gymnasium as gym

    import vividex_envs  # noqa: F401  (registers the env)
    from vividex_envs.paths import resolve_data_dir

    if int(episodes) <= 0:
        raise ValueError(f"episodes must be positive, got {episodes!r}")
    if mode not in ("train", "test"):
        raise ValueError(f"mode must be 'train' or 'test', got {mode!r}")
    if stage not in (0, 1, 2):
        raise ValueError(f"stage must be 0, 1 or 2, got {stage!r}")
    is_ref = str(policy_path) == "reference"
    notes: list[str] = []
    meta: dict[str, Any] = {}
    path: Path | None = None
    if not is_ref:
        path = _resolve_policy_path(policy_path)
        meta = load_policy_metadata(path)
    if env_kwargs is None:
        kw = dict(meta.get("env_kwargs", {}))
        if not is_ref and meta.get("source") is None:
            notes.append(f"no {sidecar_path(path).name} or config.json found: default env kwargs")
    else:
        kw = _strip(env_kwargs)
    kw.update(_strip(env_overrides or {}))
    if trajectory is not None:
        kw["trajectory"] = os.fspath(trajectory)
        if object is None:
            kw.pop("object", None)
    if object is not None:
        kw["object"] = object

    data = resolve_data_dir(data_dir)
    if data is None and meta.get("data_dir"):
        trained = Path(meta["data_dir"])
        if trained.is_dir():
            data = trained
            notes.append(f"data_dir not given: using the training data directory {str(trained)!r}")
        else:
            notes.append(f"trained with data {str(trained)!r}, which is missing: built-in default env")
    for n in notes:
        print(f"vividex evaluate: note: {n}", file=sys.stderr)

    env_id = str(meta.get("env_id") or "ViViDex-Relocate-v0")  # pour / place policies name theirs
    env = gym.make(env_id, **kw, data_dir=data, mode=mode, stage=stage)
    torch_threads = None
    try:
        if is_ref:
            act: Any = "reference"
        else:
            import torch
            from stable_baselines3 import PPO

            # One observation at a time: more torch threads only add synchronisation (Preset.torch_threads).
            torch_threads = torch.get_num_threads()
            torch.set_num_threads(1)

            act = PPO.load(str(path), device="cpu")
            if act.observation_space.shape != env.observation_space.shape or act.action_space.shape != env.action_space.shape:
                raise ValueError(
                    f"policy {str(path)!r} expects observations {act.observation_space.shape} / actions "
                    f"{act.action_space.shape}, the env has {env.observation_space.shape} / {env.action_space.shape}"
                )
        t0 = time.perf_counter()
        rows = run_episodes(env, act, [int(seed) + k for k in range(int(episodes))], deterministic=deterministic)
        dt = time.perf_counter() - t0
        object_id = env.unwrapped.object_id
        ref_source = env.unwrapped.reference_source
    finally:
        env.close()
        if torch_threads is not None:
            import torch

            torch.set_num_threads(torch_threads)
    steps = sum(r["length"] for r in rows)
    result = {
        "policy": "reference" if is_ref else str(path),
        "env_id": env_id,
        "task": ENV_TASKS.get(env_id, "relocate"),
        "mean": summarize(rows),
        "episodes": rows,
        "env_kwargs": kw,
        "metadata_source": meta.get("source"),
        "data_dir": None if data is None else str(data),
        "object": object_id,
        "reference": ref_source,
        "mode": mode,
        "stage": stage,
        "deterministic": bool(deterministic),
        "seed": int(seed),
        "notes": notes,
        "timing": {"seconds": dt, "env_steps": steps, "env_steps_per_s": steps / dt if dt > 0 else math.nan},
    }
    if verbose:
        print(markdown_table(result))
    if out is not None:
        result["written"] = [str(p) for p in write_outputs(result, out)]
    return result


def _fmt(key: str, v: float | None) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if key.startswith("SR") or key == "pregrasp_success":
        return f"{100 * v:.1f}"
    if key.startswith("E_"):
        return f"{100 * v:.2f}"
    return f"{v:.2f}"


def markdown_table(results: dict[str, Any] | list[dict[str, Any]]) -> str:
    """A markdown table, one row per result: SR in %, E_o / E_h in cm."""
    if isinstance(results, dict):
        results = [results]
    # Pour and place inside: their own success measure (particle / volume fraction), in %.
    with_success = any(r.get("task", "relocate") != "relocate" and "success" in r["mean"] for r in results)
    head = (["policy", "episodes"] + [f"{k} (%)" if k.startswith("SR") else f"{k} (cm)" for k in METRIC_KEYS]
            + (["success (%)"] if with_success else []) + ["pre-grasp (%)", "return"])
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for r in results:
        m = r["mean"]
        cells = [str(r["policy"]), str(m.get("episodes", len(r.get("episodes", []))))]
        cells += [_fmt(k, m.get(k)) for k in METRIC_KEYS]
        if with_success:
            cells += [_fmt("SR", m.get("success"))]
        cells += [_fmt("pregrasp_success", m.get("pregrasp_success")), _fmt("return", m.get("return"))]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_outputs(result: dict[str, Any], out: str | os.PathLike) -> list[Path]:
    """Write ``<out>.md`` (table and settings), ``<out>.csv`` (one row per episode), ``<out>.json``."""
    out = Path(out)
    stem = out.with_suffix("") if out.suffix in (".md", ".csv", ".json") else out
    stem.parent.mkdir(parents=True, exist_ok=True)
    md, cs, js = stem.with_suffix(".md"), stem.with_suffix(".csv"), stem.with_suffix(".json")
    settings = (
        f"\n\n{result['mean'].get('episodes', 0)} episodes, seeds {result['seed']}.., mode {result['mode']}, "
        f"stage {result['stage']}, {'deterministic' if result['deterministic'] else 'stochastic'} actions; "
        f"object {result['object']}, reference {result['reference']}; env kwargs "
        f"`{json.dumps(result['env_kwargs'])}`; data {result['data_dir'] or 'built-in'}.\n"
    )
    md.write_text(markdown_table(result) + settings)
    rows = result["episodes"]
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    with cs.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    js.write_text(json.dumps(result, indent=2, default=str) + "\n")
    return [md, cs, js]
