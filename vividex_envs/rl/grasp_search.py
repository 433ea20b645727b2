"""Grasp search: a palm offset under which the zero-residual replay holds the object.

PPO with residual actions starts from the replay of the reference (the zero action). Where the
human's grasp, replayed on the Adroit hand, does not hold the object (the mug: the fingers slide
down its side as the hand rises), PPO starts from episodes that never lift, and the lift term
gives it nothing to follow. This search looks for a constant world-frame displacement of the
palm over the manipulation phase (the env's task option ``grasp_palm_offset``, added to the root
slides' reference targets from the end of the pre-grasp on) under which the replay itself lifts
and carries the object. With the UR5 + Allegro (``hand="allegro"``) the same option moves the
palm targets of the per-reset arm IK instead, ramped in over the approach; the human's handle
grasp of the mug ``-143304`` throws it there. It replays stage 2, test-mode episodes with zero
actions:

| Step | Candidates | Seeds per candidate | Kept |
|---|---|---|---|
| grid | ``grid`` ** 3 offsets: fractions in [-1, 1] of each slide's residual bound along its world axis (x: ARTx, y: ARTz, z: ARTy; Allegro: of :data:`ALLEGRO_PALM_REACH`), for each ``grasp_squeeze`` in ``squeezes`` | ``seeds`` | the ``refine`` best |
| refine | those, plus no offset | ``refine_seeds`` (other seeds) | the best |

Candidates rank by mean SR10 + SR3 (the issue's two targets; SR10 alone prefers offsets that carry
the object but end it 3-10 cm from the goal: the mug with no vertical offset, SR10 0.97 and SR3
0.03 over 30 episodes), then the largest lift. The seeds start at
:data:`SEARCH_SEED`, away from the evaluation seeds (0-99, 1000-1099, 2000-2099), so an
evaluation of the trained policy is not on the episodes the offset was picked on.

Example::

    from vividex_envs.rl.grasp_search import grasp_search
    from vividex_envs.rl.presets import get_preset
    res = grasp_search({**get_preset("fast").env_kwargs(), "fit_root_in_range": True,
                        "trajectory": "ycb-025_mug-20200709-subject-01-20200709_150949",
                        "approach_slowdown": 3.0, "approach_open": 0.35, "object_servo": [4.0, 0.36]},
                       data_dir="../shared/vividex-data", squeezes=[1.0, 1.5])
    res["env_kwargs"]  # {"grasp_palm_offset": [dx, dy, dz], "grasp_squeeze": s}
"""

from __future__ import annotations

import itertools
import json
import os
import sys
import time
from pathlib import Path
from typing import Any, Iterable

import numpy as np

__all__ = ["grasp_search", "slide_bounds", "search_bounds", "SEARCH_SEED", "SLIDE_AXES", "ALLEGRO_PALM_REACH",
           "markdown_table"]

#: First reset seed of the search's episodes (the refine step starts 10 000 further on).
SEARCH_SEED = 500_000
#: (root slide, world axis 0/1/2 = x/y/z, sign): the Adroit slides' directions at the palm
#: (`root_slide_axes` in rust/core/src/tasks/imitation.rs; the slides come before every hinge).
SLIDE_AXES = (("ARTx", 0, -1.0), ("ARTz", 1, 1.0), ("ARTy", 2, 1.0))
_KEYS = ("SR10", "SR5", "SR3", "max_lift", "E_o", "pregrasp_success")
#: UR5 + Allegro: the half width (m) of the searched offsets along each axis of the episode's
#: frame (ours: the Allegro's fingertips reach about 10 cm from the palm, and the human's handle
#: grasp of the mug `-143304` leaves its two far fingertips 10-12 cm from the mug's centre).
ALLEGRO_PALM_REACH = 0.08


def slide_bounds(env_kwargs: dict[str, Any], data_dir: str | os.PathLike | None) -> np.ndarray:
    """World-frame (x, y, z) reach in metres of the policy's residual on the root slides:
    ``residual_scale`` times each slide's half range (the fast preset: 0.075, 0.12, 0.06 m)."""
    from vividex_envs import _vividex

    if env_kwargs.get("hand", "adroit") != "adroit" or env_kwargs.get("action_mode") != "residual":
        raise ValueError("grasp_search needs hand 'adroit' with action_mode 'residual' (grasp_palm_offset moves the "
                         f"root slides' reference targets), got hand={env_kwargs.get('hand', 'adroit')!r}, "
                         f"action_mode={env_kwargs.get('action_mode')!r}")
    info = _vividex.robot_info("adroit", None if data_dir is None else str(data_dir))
    names = list(info["joint_names"])
    limits = np.asarray(info["joint_limits"], dtype=float)
    scale = float(env_kwargs.get("residual_scale", 1.0))
    out = np.zeros(3)
    for name, axis, _ in SLIDE_AXES:
        lo, hi = limits[names.index(name)]
        out[axis] = scale * 0.5 * (hi - lo)
    return out


def search_bounds(env_kwargs: dict[str, Any], data_dir: str | os.PathLike | None) -> np.ndarray:
    """Half widths (m, x, y, z) of the offset grid: :func:`slide_bounds` for the Adroit hand,
    :data:`ALLEGRO_PALM_REACH` on each axis for the UR5 + Allegro (whose offset moves the arm IK's
    palm targets; any arm action mode)."""
    if env_kwargs.get("hand", "adroit") == "allegro":
        return np.full(3, ALLEGRO_PALM_REACH)
    return slide_bounds(env_kwargs, data_dir)


def _replay(env_kwargs: dict[str, Any], data_dir: Any, seeds: Iterable[int]) -> dict[str, float]:
    from vividex_envs.rl.evaluate import evaluate

    seeds = list(seeds)
    res = evaluate("reference", episodes=len(seeds), seed=seeds[0], data_dir=data_dir, env_kwargs=env_kwargs,
                   mode="test", stage=2)
    return {k: float(res["mean"][k]) for k in _KEYS}


def _rank(row: dict[str, Any]) -> tuple[float, float]:
    return (row["SR10"] + row["SR3"], row["max_lift"])


def grasp_search(
    env_kwargs: dict[str, Any],
    data_dir: str | os.PathLike | None = None,
    *,
    grid: int = 5,
    seeds: int = 6,
    refine: int = 8,
    refine_seeds: int = 30,
    squeezes: Iterable[float] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Search ``grasp_palm_offset`` (and ``grasp_squeeze``) for the zero-residual replay.

    Args:
        env_kwargs: gym.make keyword arguments of the env PPO will train in (a preset's plus the
            recipe's; minus data_dir / mode / stage). The Adroit hand with residual actions, or
            the UR5 + Allegro (``hand="allegro"``) in an arm action mode.
        data_dir: data directory (None: ``$VIVIDEX_DATA``, else built-in).
        grid: offsets per axis (odd, >= 3: the grid holds 0); fractions ``linspace(-1, 1, grid)``
            of :func:`search_bounds`.
        seeds: episodes per grid candidate; refine: candidates re-run; refine_seeds: their episodes.
        squeezes: ``grasp_squeeze`` values to cross with the grid (None: the env kwargs' own).
        progress: print one line per squeeze and the refine step to stderr.

    Returns:
        ``{"env_kwargs": {"grasp_palm_offset": [dx, dy, dz], "grasp_squeeze": s}, "best": row,
        "refine": [rows], "grid": [rows], "bounds": [bx, by, bz], "wall_s": t, ...}``; a row holds
        the offset, the squeeze and the means of SR10, SR5, SR3, max_lift (m), E_o (m) and
        pre-grasp success. ``best`` may be the no-offset row: then the offset is None.

    Raises:
        ValueError: bad arguments (grid, seeds, squeezes) or env kwargs the option does not take.
    """
    if isinstance(grid, bool) or not isinstance(grid, int) or grid < 3 or grid % 2 == 0:
        raise ValueError(f"grid must be an odd int >= 3 (the grid holds the zero offset), got {grid!r}")
    for name, v in (("seeds", seeds), ("refine", refine), ("refine_seeds", refine_seeds)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{name} must be an int >= 1, got {v!r}")
    kwargs = {k: v for k, v in env_kwargs.items() if k not in ("grasp_palm_offset", "data_dir", "mode", "stage")}
    squeezes = [float(kwargs.get("grasp_squeeze", 0.0))] if squeezes is None else [float(s) for s in squeezes]
    if not squeezes or any(not np.isfinite(s) or abs(s) > 2.0 for s in squeezes):
        raise ValueError(f"squeezes must be a non-empty list of numbers in [-2, 2] rad, got {squeezes!r}")
    bounds = search_bounds(kwargs, data_dir)
    fractions = np.linspace(-1.0, 1.0, grid)
    t0 = time.perf_counter()
    grid_rows: list[dict[str, Any]] = []
    for squeeze in squeezes:
        for f in itertools.product(fractions, repeat=3):
            offset = [round(float(v), 6) for v in np.asarray(f) * bounds]
            m = _replay({**kwargs, "grasp_squeeze": squeeze, "grasp_palm_offset": offset}, data_dir,
                        range(SEARCH_SEED, SEARCH_SEED + seeds))
            grid_rows.append({"grasp_palm_offset": offset, "grasp_squeeze": squeeze, **m})
        if progress:
            best = max((r for r in grid_rows if r["grasp_squeeze"] == squeeze), key=_rank)
            print(f"grasp-search: squeeze {squeeze:g}: best of {grid ** 3} offsets {best['grasp_palm_offset']} "
                  f"SR10 {best['SR10']:.2f} SR3 {best['SR3']:.2f} lift {100 * best['max_lift']:.1f} cm "
                  f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    top = sorted(grid_rows, key=_rank, reverse=True)[:refine]
    candidates = [(r["grasp_palm_offset"], r["grasp_squeeze"]) for r in top]
    candidates.append((None, float(kwargs.get("grasp_squeeze", 0.0))))
    refine_rows = []
    start = SEARCH_SEED + 10_000
    for offset, squeeze in candidates:
        kw = {**kwargs, "grasp_squeeze": squeeze}
        if offset is not None:
            kw["grasp_palm_offset"] = offset
        m = _replay(kw, data_dir, range(start, start + refine_seeds))
        refine_rows.append({"grasp_palm_offset": offset, "grasp_squeeze": squeeze, **m})
    best = max(refine_rows, key=_rank)
    if progress:
        print(f"grasp-search: refine on {refine_seeds} seeds: best {best['grasp_palm_offset']} squeeze "
              f"{best['grasp_squeeze']:g} SR10 {best['SR10']:.2f} SR3 {best['SR3']:.2f} "
              f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    found: dict[str, Any] = {"grasp_squeeze": best["grasp_squeeze"]}
    if best["grasp_palm_offset"] is not None:
        found["grasp_palm_offset"] = best["grasp_palm_offset"]
    return {"env_kwargs": found, "best": best, "refine": refine_rows, "grid": grid_rows,
            "bounds": [float(b) for b in bounds], "grid_size": grid, "seeds": seeds, "refine_seeds": refine_seeds,
            "search_seed": SEARCH_SEED, "searched_env_kwargs": kwargs, "wall_s": time.perf_counter() - t0}


def markdown_table(rows: list[dict[str, Any]]) -> str:
    """The refine rows as a markdown table (offsets in cm, lift in cm)."""
    lines = ["| palm offset x, y, z (cm) | squeeze (rad) | SR10 | SR5 | SR3 | max lift (cm) | pre-grasp success |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        off = "none" if r["grasp_palm_offset"] is None else ", ".join(f"{100 * v:.1f}" for v in r["grasp_palm_offset"])
        lines.append(f"| {off} | {r['grasp_squeeze']:g} | {r['SR10']:.2f} | {r['SR5']:.2f} | {r['SR3']:.2f} | "
                     f"{100 * r['max_lift']:.1f} | {r['pregrasp_success']:.2f} |")
    return "\n".join(lines)


def write_result(result: dict[str, Any], out: str | os.PathLike) -> Path:
    """Writes ``out`` (JSON, atomically) and ``out`` with suffix .md (the refine table)."""
    path = Path(out).expanduser()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(result, indent=1))
    os.replace(tmp, path)
    path.with_suffix(".md").write_text(markdown_table(result["refine"]) + "\n")
    return path
