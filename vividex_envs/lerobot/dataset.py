"""Roll out state policies and write the successful episodes as a LeRobot dataset (format v3.0).

The third step of ViViDex (spec section 5): successful rollouts of state policies are distilled into
a visual policy. ``collect`` rolls a policy out at stage 2 (novel placements), ``mode="test"``
(full-length episodes), with deterministic actions, keeps the episodes that succeed by the task's
measure (default ``SR10``: final object-goal distance < 10 cm, the upstream filter) until
``episodes`` are kept per policy or ``max_attempts`` were tried, and writes them with LeRobot's
own writer (``LeRobotDataset.create`` / ``resume``, ``add_frame``, ``save_episode``, ``finalize``).

Per frame:

============================  =============  ==========================================================
key                           dtype/shape    value
============================  =============  ==========================================================
``observation.state``         f32 (D,)       robot proprioception: ``agent_pos`` of the point-cloud obs
                                             modes, else hand joint positions then velocities (60)
``observation.point_cloud``   f32 (N, C)     the env's ``point_cloud`` (only with a point-cloud obs mode)
``action``                    f32 (30,)      the action applied (clipped to [-1, 1]); with
                                             ``fold_servo``, the action of the env without the
                                             object servo that sets the same servo targets
``next.reward``               f32 (1,)       reward of that step
``next.done``                 bool (1,)      last step of the episode
``task``                      string         e.g. ``"relocate the tomato soup can to the goal"``
``observation.images.scene``  video (H,W,3)  optional (``video=``): the env's RGB render of the
                                             frame (``render_rgb``, target marker shown), for people to
                                             look at; the point-cloud policies do not read it
============================  =============  ==========================================================

Crash safety. LeRobot's parquet files are only readable once ``finalize`` wrote their footers, so
every kept episode is committed on its own: rolled out in memory, then ``resume`` (or ``create``),
``add_frame`` x T, ``save_episode``, ``finalize``, and the collector's journal
``meta/vividex_collect.json`` is replaced atomically. A SIGKILL between commits leaves a complete,
finalised dataset; one inside a commit is rolled back on the next start (``meta/`` is backed up in
``.vividex_commit/`` before each commit; files that the journal does not list are removed). Ctrl-C
and SIGTERM are deferred until the running commit has finished. Running ``collect`` again on the
same root resumes: attempt counters and seeds continue from the journal. The journal records the
source of each episode (``episode_sources``); ``drop_sources`` copies a dataset without the
episodes of some sources, so that a resume can replace a teacher.

Determinism: attempt ``k`` of a policy is reset with seed ``seed + k``; the same arguments give the
same dataset.

The object servo. A teacher trained with the task option ``object_servo`` (Adroit) has a feedback
of the object's position inside its env's controller: a student evaluated in that env reads the
object's state through it. ``fold_servo=True`` records instead the action that sets the same servo
targets without the servo (``TaskEnv.applied_action``: the servo's share folded into the root
slides' residuals, clipped to [-1, 1]), and each source's ``student_env_kwargs`` (its env with
``object_servo`` None) is the env a student of the dataset is trained for and evaluated in.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np

__all__ = [
    "JOURNAL",
    "STATE_KEY",
    "CLOUD_KEY",
    "VIDEO_KEY",
    "collect",
    "dataset_features",
    "drop_sources",
    "episode_sources",
    "load_journal",
    "merge_datasets",
    "proprioception",
    "recover",
    "task_string",
]

#: Keys of the dataset features.
STATE_KEY = "observation.state"
CLOUD_KEY = "observation.point_cloud"
VIDEO_KEY = "observation.images.scene"
#: Default size and camera of the optional rendered video (``collect(video=True)``).
VIDEO_DEFAULTS = {"width": 256, "height": 256, "camera": None}
#: Codec of the video: H.264, which every player reads; it encodes faster here than LeRobot's
#: default SVT-AV1 (a 60-frame 256 x 256 episode adds ~1.1 s to its commit, SVT-AV1 ~1.6 s).
VIDEO_CODEC = "h264"
#: ``info.json``'s ``robot_type`` per env ``hand``.
ROBOT_TYPES = {"adroit": "adroit", "allegro": "ur5_allegro"}
#: The collector's journal, relative to the dataset root.
JOURNAL = "meta/vividex_collect.json"
_BACKUP = ".vividex_commit"
_JOURNAL_FORMAT = "vividex-collect/1"
#: Success measures an episode can be filtered by (keys of ``info["episode_metrics"]``).
SUCCESS_METRICS = ("SR10", "SR5", "SR3")


def proprioception(obs: Any) -> np.ndarray:
    """Robot proprioception of an observation: ``agent_pos`` of a Dict observation, else hand joint
    positions and velocities (60) sliced from the 346-D state vector (no object state)."""
    if isinstance(obs, dict):
        return np.asarray(obs["agent_pos"], dtype=np.float32)
    from vividex_envs.envs.relocate import observation_slices

    s = observation_slices()
    o = np.asarray(obs, dtype=np.float32)
    return np.concatenate([o[s["hand_qpos"]], o[s["hand_qvel"]]])


def _policy_obs(obs: Any) -> np.ndarray:
    """The 346-D state vector a state policy reads."""
    if isinstance(obs, dict):
        if "state" not in obs:
            raise ValueError("a state policy needs obs_mode 'state+pointcloud' (the observation has no 'state')")
        return np.asarray(obs["state"], dtype=np.float32)
    return np.asarray(obs, dtype=np.float32)


def task_string(object_id: str) -> str:
    """The language task of an episode: ``"relocate the tomato soup can to the goal"``."""
    name = object_id.split("_", 1)[1] if object_id[:3].isdigit() else object_id
    return f"relocate the {name.replace('_', ' ')} to the goal"


def dataset_features(state_dim: int, action_dim: int = 30, cloud_shape: tuple[int, int] | None = None,
                     video_shape: tuple[int, int, int] | None = None) -> dict:
    """LeRobot ``features`` of a collected dataset (see the module table)."""
    from vividex_envs.envs.relocate import OBSERVATION_LAYOUT  # noqa: F401  (documents the state layout)

    feats: dict[str, dict[str, Any]] = {
        STATE_KEY: {"dtype": "float32", "shape": (int(state_dim),), "names": None},
        "action": {"dtype": "float32", "shape": (int(action_dim),), "names": None},
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
    }
    if cloud_shape is not None:
        feats[CLOUD_KEY] = {"dtype": "float32", "shape": tuple(int(x) for x in cloud_shape),
                            "names": ["point", "channel"]}
    if video_shape is not None:
        feats[VIDEO_KEY] = {"dtype": "video", "shape": tuple(int(x) for x in video_shape),
                            "names": ["height", "width", "channels"]}
    return feats


def _video_settings(video: bool | dict[str, Any] | None) -> dict[str, Any] | None:
    """``collect``'s ``video`` argument as ``{"width", "height", "camera"}``, or None for no video."""
    if video is None or video is False:
        return None
    if video is True:
        return dict(VIDEO_DEFAULTS)
    if not isinstance(video, dict):
        raise ValueError(f"video must be a bool or a dict of {sorted(VIDEO_DEFAULTS)}, got {video!r}")
    unknown = set(video) - set(VIDEO_DEFAULTS)
    if unknown:
        raise ValueError(f"unknown video option(s) {sorted(unknown)}: expected {sorted(VIDEO_DEFAULTS)}")
    out = {**VIDEO_DEFAULTS, **video}
    for k in ("width", "height"):
        if isinstance(out[k], bool) or not isinstance(out[k], int) or not 16 <= out[k] <= 2048 or out[k] % 2:
            raise ValueError(f"video {k} must be an even int in [16, 2048], got {out[k]!r}")
    return out


# ---------------------------------------------------------------------------------------- journal


def load_journal(root: str | os.PathLike) -> dict[str, Any] | None:
    p = Path(root) / JOURNAL
    if not p.is_file():
        return None
    j = json.loads(p.read_text())
    if j.get("format") != _JOURNAL_FORMAT:
        raise ValueError(f"{p}: not a vividex collect journal (format {j.get('format')!r})")
    return j


def _write_json_atomic(path: Path, obj: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=2, default=str)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _payload_files(root: Path) -> list[str]:
    """Files of the dataset outside meta/ (data parquet, videos), relative to root."""
    out = []
    for sub in ("data", "videos"):
        d = root / sub
        if d.is_dir():
            out += [str(p.relative_to(root)) for p in sorted(d.rglob("*")) if p.is_file()]
    return out


def recover(root: str | os.PathLike) -> bool:
    """Undo a commit that was interrupted (SIGKILL, power loss); True if one was rolled back."""
    root = Path(root)
    backup = root / _BACKUP
    if not backup.is_dir():
        return False
    journal = load_journal(backup) if (backup / JOURNAL).is_file() else None
    keep = set((journal or {}).get("files", []))
    for rel in _payload_files(root):
        if rel not in keep:
            (root / rel).unlink()
    if (backup / "meta").is_dir():
        shutil.rmtree(root / "meta", ignore_errors=True)
        shutil.copytree(backup / "meta", root / "meta")
    shutil.rmtree(backup)
    return True


# ---------------------------------------------------------------------------------------- sources of episodes


def episode_sources(root: str | os.PathLike, journal: dict[str, Any] | None = None) -> list[int]:
    """Index (into the journal's ``sources``) of the source policy of each episode of a dataset.

    Journals record it per episode (``episode_sources``). Older ones did not: their episodes are then
    taken in source order (one pass, as a collection without a resume writes them), checked against
    each episode's task string; a ``ValueError`` if the two disagree (a resumed collection).
    """
    from lerobot.datasets import LeRobotDatasetMetadata

    root = Path(root)
    journal = journal if journal is not None else load_journal(root)
    if journal is None:
        raise FileNotFoundError(f"{root}: no {JOURNAL}; not a dataset written by vividex collect")
    stored = journal.get("episode_sources")
    if stored is not None:
        if len(stored) != journal["episodes"]:
            raise ValueError(f"{root / JOURNAL}: episode_sources has {len(stored)} entries for "
                             f"{journal['episodes']} episodes")
        return [int(i) for i in stored]
    order = [i for i, s in enumerate(journal["sources"]) for _ in range(int(s["kept"]))]
    if len(order) != journal["episodes"]:
        raise ValueError(f"{root / JOURNAL}: its sources keep {len(order)} episodes, the dataset has "
                         f"{journal['episodes']}")
    meta = LeRobotDatasetMetadata(journal["repo_id"], root=root)
    tasks = [list(t) for t in meta.episodes["tasks"]]
    for ep, (src, t) in enumerate(zip(order, tasks)):
        if t != [journal["sources"][src]["task"]]:
            raise ValueError(
                f"{root}: episode {ep} has task {t}, but in source order it would come from "
                f"{journal['sources'][src]['policy']!r} ({journal['sources'][src]['task']!r}); this journal "
                "predates episode_sources and was resumed, so its episodes cannot be told apart")
    return order


def _finished_journal(root: Path, then: str) -> dict[str, Any]:
    """The journal of a dataset that ``collect`` wrote and no interrupted commit is left in."""
    journal = load_journal(root) if root.is_dir() else None
    if journal is None:
        raise FileNotFoundError(f"{root}: no {JOURNAL}; not a dataset written by vividex collect")
    if (root / _BACKUP).exists():
        raise ValueError(f"{root} holds an interrupted commit ({_BACKUP}); run vividex collect on it once to "
                         f"roll it back, then {then}")
    return journal


def drop_sources(root: str | os.PathLike, out: str | os.PathLike, policies: Sequence[str],
                 progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Copy the dataset at ``root`` to ``out`` without the episodes of the given source policies.

    The journal of ``out`` lists the remaining sources (their attempt counters kept), so
    ``collect`` on ``out`` resumes them and takes new policies listed after them: this replaces
    a teacher by a better one without collecting the others again. Uses LeRobot's
    ``dataset_tools.delete_episodes``; ``root`` is not modified.

    Returns ``{"root", "out", "dropped": [policy, ...], "episodes_dropped", "episodes", "frames"}``.
    """
    from lerobot.datasets import LeRobotDataset
    from lerobot.datasets.dataset_tools import delete_episodes

    from vividex_envs.rl.evaluate import _resolve_policy_path

    say = progress or (lambda _m: None)
    root, out = Path(root).expanduser().resolve(), Path(out).expanduser().resolve()
    journal = _finished_journal(root, "drop sources")
    if out.exists():
        raise FileExistsError(f"{out} exists; give a new directory for the copy")
    if not policies:
        raise ValueError("give at least one source policy to drop")
    stored = [s["policy"] for s in journal["sources"]]
    def where(p: str) -> Path | str:
        if p == "reference":
            return p
        try:
            return Path(_resolve_policy_path(p)).resolve()
        except (FileNotFoundError, ValueError):
            return Path(p).expanduser().resolve()

    drop: set[int] = set()
    for p in policies:
        hits = [i for i, s in enumerate(stored) if s == p or where(s) == where(p)]
        if not hits:
            raise ValueError(f"{p!r} is not a source of {root}; its sources are {stored}")
        drop.update(hits)
    if len(drop) == len(stored):
        raise ValueError(f"dropping {sorted(policies)} would leave {root} without a source")
    per_episode = episode_sources(root, journal)
    gone = [ep for ep, s in enumerate(per_episode) if s in drop]
    remap = {old: new for new, old in enumerate(i for i in range(len(stored)) if i not in drop)}
    new_journal = {**journal, "sources": [s for i, s in enumerate(journal["sources"]) if i not in drop],
                   "episode_sources": [remap[s] for s in per_episode if s not in drop]}
    staging = out.with_name(out.name + ".partial")
    if staging.exists():
        shutil.rmtree(staging)
    if gone:
        say(f"dropping {len(gone)} of {journal['episodes']} episodes")
        ds = delete_episodes(LeRobotDataset(journal["repo_id"], root=root), gone, output_dir=staging,
                             repo_id=journal["repo_id"])
        new_journal["episodes"], new_journal["frames"] = int(ds.meta.total_episodes), int(ds.meta.total_frames)
    else:  # the sources kept no episode: a plain copy
        shutil.copytree(root, staging)
    new_journal["files"] = _payload_files(staging)
    _write_json_atomic(staging / JOURNAL, new_journal)
    os.replace(staging, out)
    return {"root": str(root), "out": str(out), "dropped": [stored[i] for i in sorted(drop)],
            "episodes_dropped": len(gone), "episodes": new_journal["episodes"], "frames": new_journal["frames"]}


def merge_datasets(roots: Sequence[str | os.PathLike], out: str | os.PathLike, repo_id: str | None = None,
                   progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Merge datasets written by ``collect`` (for example by one collector per core) into ``out``.

    The parts must agree on features, fps and the collection settings (keep, success metric, stage,
    video, fold_servo); a source policy in several parts (same policy and env kwargs) becomes one
    source whose kept episodes and attempts add up. Parts with the same seed must not share a
    source: their episodes would repeat. The merged journal records the parts (``merged_from``) and
    each episode's source; it is not resumed by ``collect`` (collect into a new root and merge
    again). The parts are not modified.

    The episodes are written again with LeRobot's writer (``create``, ``add_frame``,
    ``save_episode``, one ``finalize``; 0.32 s an episode here, docs/lerobot.md), into one session, so the
    merged dataset has few data files. LeRobot's ``aggregate_datasets`` would copy the parquet
    files, but it cannot write the (N, C) point-cloud feature (lerobot 0.6.1: pandas hands pyarrow
    nested object arrays, ``ArrowTypeError: Did not pass numpy.dtype object``).

    Returns ``{"out", "repo_id", "episodes", "frames", "sources": [...]}``.
    """
    from lerobot.datasets import LeRobotDatasetMetadata

    say = progress or (lambda _m: None)
    roots = [Path(r).expanduser().resolve() for r in roots]
    out = Path(out).expanduser().resolve()
    if len(roots) < 2:
        raise ValueError(f"give at least two datasets to merge, got {[str(r) for r in roots]}")
    if out.exists():
        raise FileExistsError(f"{out} exists; give a new directory for the merged dataset")
    journals = []
    for r in roots:
        j = _finished_journal(r, "merge")
        if j["episodes"] == 0:
            raise ValueError(f"{r} has no episode")
        if j["settings"].get("video"):
            raise ValueError(f"{r} holds rendered video (collect --video): merging such datasets is not supported")
        journals.append(j)
    first = journals[0]
    for r, j in zip(roots[1:], journals[1:]):
        if j["features"] != first["features"] or j["fps"] != first["fps"]:
            raise ValueError(f"{r} has features {j['features']} at {j['fps']} fps; {roots[0]} has "
                             f"{first['features']} at {first['fps']} fps")
        for k in ("keep", "success_metric", "stage", "video", "fold_servo"):
            if j["settings"].get(k) != first["settings"].get(k):
                raise ValueError(f"{r} was collected with {k}={j['settings'].get(k)!r}, {roots[0]} with "
                                 f"{k}={first['settings'].get(k)!r}")
    keys: list[str] = []
    merged: dict[str, dict[str, Any]] = {}
    seeds_of: dict[str, list[tuple[Any, Path]]] = {}
    per_episode: list[int] = []
    for r, j in zip(roots, journals):
        local = []
        for src in j["sources"]:
            key = json.dumps([src["policy"], src["env_kwargs"]], sort_keys=True, default=str)
            seed = j["settings"].get("seed")
            for other_seed, other_root in seeds_of.get(key, []):
                if seed is not None and seed == other_seed:
                    raise ValueError(f"{r} and {other_root} both collected {src['policy']!r} with seed {seed}: "
                                     "their episodes would repeat; collect the parts with different --seed")
            seeds_of.setdefault(key, []).append((seed, r))
            if key not in merged:
                keys.append(key)
                merged[key] = {**src, "attempts": 0, "kept": 0}
            merged[key]["attempts"] += int(src["attempts"])
            merged[key]["kept"] += int(src["kept"])
            local.append(keys.index(key))
        per_episode += [local[i] for i in episode_sources(r, j)]
    repo_id = repo_id or first["repo_id"]
    staging = out.with_name(out.name + ".partial")
    if staging.exists():
        shutil.rmtree(staging)
    say(f"merging {sum(j['episodes'] for j in journals)} episodes from {len(roots)} datasets")
    _write_episodes_of(roots, journals, repo_id, staging, say)
    meta = LeRobotDatasetMetadata(repo_id, root=staging)
    if meta.total_episodes != len(per_episode):
        raise RuntimeError(f"the merge gave {meta.total_episodes} episodes, the parts have {len(per_episode)}")
    settings = {k: first["settings"].get(k) for k in ("keep", "success_metric", "stage", "video", "fold_servo")}
    journal = {"format": _JOURNAL_FORMAT, "repo_id": repo_id, "settings": {"seed": None, **settings},
               "sources": [merged[k] for k in keys], "episode_sources": per_episode,
               "merged_from": [{"root": str(r), "repo_id": j["repo_id"], "seed": j["settings"].get("seed"),
                                "episodes": j["episodes"],
                                "sources": [{"policy": s["policy"], "attempts": s["attempts"], "kept": s["kept"]}
                                            for s in j["sources"]]} for r, j in zip(roots, journals)],
               "episodes": int(meta.total_episodes), "frames": int(meta.total_frames),
               "files": _payload_files(staging), "features": first["features"], "fps": first["fps"]}
    _write_json_atomic(staging / JOURNAL, journal)
    os.replace(staging, out)
    return {"out": str(out), "repo_id": repo_id, "episodes": journal["episodes"], "frames": journal["frames"],
            "sources": journal["sources"]}


_AUTO_FEATURES = frozenset({"timestamp", "frame_index", "episode_index", "index", "task_index"})


def written_features(ds: Any) -> dict[str, Any]:
    """The features of a ``LeRobotDataset`` that ``add_frame`` takes (LeRobot adds the rest itself)."""
    return {k: v for k, v in ds.meta.features.items() if k not in _AUTO_FEATURES}


def episode_frames(ds: Any, episode: int) -> tuple[list[dict[str, np.ndarray]], str]:
    """Episode ``episode`` of a ``LeRobotDataset`` as ``add_frame`` dicts (without the task) and its task."""
    feats = written_features(ds)
    eps = ds.meta.episodes
    lo, hi = int(eps["dataset_from_index"][episode]), int(eps["dataset_to_index"][episode])
    table = ds.hf_dataset.with_format("numpy")
    cols = {k: np.asarray(table[k][lo:hi]) for k in feats}
    frames = [{k: cols[k][i].reshape(feats[k]["shape"]) for k in feats} for i in range(hi - lo)]
    return frames, eps["tasks"][episode][0]


def _write_episodes_of(roots: Sequence[Path], journals: Sequence[dict[str, Any]], repo_id: str, out: Path,
                       say: Callable[[str], None]) -> None:
    """Write every episode of the datasets at ``roots``, in order, into a new dataset at ``out``."""
    from lerobot.datasets import LeRobotDataset

    out_ds = None
    try:
        for r, j in zip(roots, journals):
            part = LeRobotDataset(j["repo_id"], root=r)
            feats = written_features(part)
            if out_ds is None:
                out_ds = LeRobotDataset.create(repo_id, fps=part.meta.fps, features=feats, root=out,
                                               robot_type=part.meta.robot_type, use_videos=False)
            for e in range(part.meta.total_episodes):
                frames, task = episode_frames(part, e)
                for f in frames:
                    out_ds.add_frame({**f, "task": task})
                out_ds.save_episode()
            say(f"{r}: {part.meta.total_episodes} episodes written")
    finally:
        if out_ds is not None:
            out_ds.finalize()


# ---------------------------------------------------------------------------------------- sources


@dataclass
class _Source:
    """One state policy (or the reference replay) and the env it runs in."""

    policy: str
    env_kwargs: dict[str, Any]
    attempts: int = 0
    kept: int = 0
    task: str = ""
    object_id: str = ""
    model: Any = None
    fold_servo: bool = False

    def student_env_kwargs(self) -> dict[str, Any]:
        """The env the recorded actions act in: the rollout env, without its object servo when
        the servo is folded into the actions."""
        if self.fold_servo and self.env_kwargs.get("object_servo") is not None:
            return {**self.env_kwargs, "object_servo": None}
        return dict(self.env_kwargs)

    def as_json(self) -> dict[str, Any]:
        return {"policy": self.policy, "env_kwargs": self.env_kwargs, "attempts": self.attempts,
                "kept": self.kept, "task": self.task, "object": self.object_id,
                "student_env_kwargs": self.student_env_kwargs()}


def _source_for(policy: str, env_kwargs: dict[str, Any] | None) -> _Source:
    from vividex_envs.rl.evaluate import _resolve_policy_path, load_policy_metadata

    if policy == "reference":
        return _Source("reference", dict(env_kwargs or {}))
    path = _resolve_policy_path(policy)
    kw = dict(load_policy_metadata(path)["env_kwargs"])
    kw.update(env_kwargs or {})
    return _Source(str(path), kw)


# ---------------------------------------------------------------------------------------- collect


@dataclass
class _Deferred:
    """Defers SIGINT / SIGTERM while a commit runs."""

    pending: list[int] = field(default_factory=list)

    @contextlib.contextmanager
    def signals(self) -> Iterator[None]:
        try:
            old = {s: signal.signal(s, lambda n, _f: self.pending.append(n)) for s in (signal.SIGINT, signal.SIGTERM)}
        except ValueError:  # not in the main thread: signals cannot be handled here
            yield
            return
        try:
            yield
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            if self.pending:
                self.pending.clear()
                raise KeyboardInterrupt


def _sigterm_as_interrupt() -> contextlib.AbstractContextManager:
    @contextlib.contextmanager
    def cm():
        def handler(_n, _f):
            raise KeyboardInterrupt

        try:
            old = signal.signal(signal.SIGTERM, handler)
        except ValueError:
            yield
            return
        try:
            yield
        finally:
            signal.signal(signal.SIGTERM, old)

    return cm()


def _rollout(env, source: _Source, seed: int, obs_has_cloud: bool,
             video: dict[str, Any] | None = None) -> tuple[list[dict[str, Any]], dict[str, float]]:
    """One deterministic episode; frames in memory and the episode metrics."""
    obs, _ = env.reset(seed=int(seed))
    ref = env.unwrapped.reference_actions() if source.model is None else None
    frames: list[dict[str, Any]] = []
    t, info = 0, {}
    while True:
        if ref is not None:
            a = ref[min(t, len(ref) - 1)]
        else:
            a = source.model.predict(_policy_obs(obs), deterministic=True)[0]
        a = np.clip(np.asarray(a, dtype=np.float32), -1.0, 1.0)
        frame = {STATE_KEY: proprioception(obs), "action": a}
        if obs_has_cloud:
            frame[CLOUD_KEY] = np.asarray(obs["point_cloud"], dtype=np.float32)
        if video is not None:
            frame[VIDEO_KEY] = env.unwrapped.render_rgb(video["width"], video["height"], video["camera"])
        obs, r, terminated, truncated, info = env.step(a)
        if source.fold_servo:
            frame["action"] = np.clip(env.unwrapped.applied_action(), -1.0, 1.0).astype(np.float32)
        frame["next.reward"] = np.array([r], dtype=np.float32)
        frame["next.done"] = np.array([bool(terminated or truncated)])
        frames.append(frame)
        t += 1
        if terminated or truncated:
            break
    m = info.get("episode_metrics") or env.unwrapped.metrics()
    return frames, {k: float(v) for k, v in m.items()}


def collect(
    policies: Sequence[str],
    root: str | os.PathLike,
    repo_id: str,
    episodes: int = 100,
    *,
    seed: int = 0,
    max_attempts: int | None = None,
    keep: str = "success",
    success_metric: str = "SR10",
    data_dir: str | os.PathLike | None = None,
    env_kwargs: dict[str, Any] | None = None,
    stage: int = 2,
    point_cloud: dict[str, Any] | None | bool = True,
    video: bool | dict[str, Any] | None = None,
    fold_servo: bool = False,
    push_to_hub: bool = False,
    private: bool = False,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Collect ``episodes`` kept episodes per policy into the LeRobot dataset at ``root``.

    Args:
        policies: SB3 PPO zips or run directories (their ``<zip>.json`` gives the env), or
            ``"reference"`` (replay of the episode's reference; give its trajectory in env_kwargs).
        root: dataset directory; created, or resumed when it holds a collect journal. A resume
            takes the stored policies (or none); policies listed after them are new sources,
            collected in the dataset's point-cloud settings (a dataset grows by sequences).
        repo_id: LeRobot repo id (``user/name``; ``local/name`` for a dataset that stays here).
        episodes: kept episodes wanted per policy.
        seed: attempt k of a policy is reset with seed ``seed + k``.
        max_attempts: attempts per policy before giving up (default ``10 * episodes``).
        keep: ``"success"`` (the real filter, default) or ``"all"`` (keep every episode: for tests
            and for policies that do not succeed yet).
        success_metric: ``SR10`` (default; upstream: final object-goal distance < 0.1 m), ``SR5``, ``SR3``.
        data_dir: data directory (default ``$VIVIDEX_DATA``, else the policy's training one, else built-in).
        env_kwargs: gym.make kwargs merged over each policy's own.
        stage: augmentation stage (2: novel placements).
        point_cloud: ``True`` (default: the env's point-cloud defaults, 2048 world-frame points), a
            dict of the env's ``point_cloud`` options (``num_points``, ``frame``, ``sampling``, ...),
            or ``False`` for a state-only dataset. The env then runs with
            ``obs_mode="state+pointcloud"``: the state policy reads ``state``, the dataset gets
            ``agent_pos`` and ``point_cloud``.
        video: ``True`` (256 x 256 from the env's default render camera), a dict of ``width``,
            ``height``, ``camera`` (a camera name or dict, as for ``render_rgb``), or None / False
            (default: none; on a resume, the dataset's own setting). Adds ``observation.images.scene``,
            the RGB render of each frame, encoded as H.264 mp4 by LeRobot's writer.
        fold_servo: record the actions of the env without ``object_servo`` (module docstring, "The
            object servo"); a student of the dataset then runs without the object's state. No
            effect on a source without the servo. A resume must give the dataset's setting (another
            one is refused, as for ``seed``).
        push_to_hub: upload the dataset at the end (``LeRobotDataset.push_to_hub``).

    Returns:
        ``{"root", "repo_id", "episodes": kept total, "frames", "sources": [...], "timing": {...},
        "resumed": bool, "recovered": bool, "interrupted": bool}``.
    """
    import gymnasium as gym
    from lerobot.datasets import LeRobotDataset

    import vividex_envs  # noqa: F401
    from vividex_envs.paths import resolve_data_dir

    if keep not in ("success", "all"):
        raise ValueError(f"keep must be 'success' or 'all', got {keep!r}")
    if success_metric not in SUCCESS_METRICS:
        raise ValueError(f"success_metric must be one of {SUCCESS_METRICS}, got {success_metric!r}")
    if int(episodes) <= 0:
        raise ValueError(f"episodes must be positive, got {episodes!r}")
    max_attempts = int(max_attempts) if max_attempts is not None else 10 * int(episodes)
    if max_attempts <= 0:
        raise ValueError(f"max_attempts must be positive, got {max_attempts!r}")
    requested_video = _video_settings(video)
    say = progress or (lambda _m: None)
    root = Path(root).expanduser().resolve()
    staging = root.with_name(root.name + ".partial")
    if staging.exists():  # the first commit was interrupted: nothing of it was kept
        shutil.rmtree(staging)

    recovered = root.is_dir() and recover(root)
    journal = load_journal(root) if root.is_dir() else None
    if root.is_dir() and journal is None:
        raise FileExistsError(f"{root} exists and is not a dataset written by vividex collect (no {JOURNAL})")
    if journal is not None:
        if journal["repo_id"] != repo_id:
            raise ValueError(f"{root} holds repo_id {journal['repo_id']!r}, not {repo_id!r}")
        if journal.get("merged_from"):
            raise ValueError(f"{root} was merged from {len(journal['merged_from'])} collections and is not "
                             "resumed; collect into a new root and merge again")
        stored = [s["policy"] for s in journal["sources"]]
        settings = journal["settings"]
        settings.setdefault("fold_servo", False)  # journals before the option
        sources = [_Source(s["policy"], s["env_kwargs"], s["attempts"], s["kept"], s["task"], s["object"],
                           fold_servo=settings["fold_servo"]) for s in journal["sources"]]
        given = [_source_for(p, env_kwargs).policy for p in policies or []]
        if given and given[:len(stored)] != stored:
            raise ValueError(f"{root} was collected from {stored}; resume with the same policies (or none), "
                             "optionally followed by new ones")
        if given[len(stored):]:
            # Extend: new sources are collected in the dataset's vision settings (obs mode, cloud).
            first = journal["sources"][0]["env_kwargs"] if journal["sources"] else {}
            vision = {k: first[k] for k in ("obs_mode", "point_cloud") if k in first}
            sources += [_source_for(p, {**vision, **(env_kwargs or {})}) for p in policies[len(stored):]]
            for src in sources:
                src.fold_servo = settings["fold_servo"]
        for k, v in (("seed", seed), ("keep", keep), ("success_metric", success_metric), ("stage", stage),
                     ("fold_servo", bool(fold_servo))):
            if settings[k] != v:
                raise ValueError(f"{root} was collected with {k}={settings[k]!r}; got {k}={v!r}")
        settings.setdefault("video", None)  # journals before the video option
        if requested_video is not None and requested_video != settings["video"]:
            raise ValueError(f"{root} was collected with video={settings['video']!r}; got video={requested_video!r}")
    else:
        if not policies:
            raise ValueError("give at least one policy (a PPO zip, a run directory or 'reference')")
        vision: dict[str, Any] = {}
        if point_cloud is not False and point_cloud is not None:
            vision = {"obs_mode": "state+pointcloud", "point_cloud": None if point_cloud is True else dict(point_cloud)}
        sources = [_source_for(p, {**vision, **(env_kwargs or {})}) for p in policies]
        for src in sources:
            src.fold_servo = bool(fold_servo)
        settings = {"seed": int(seed), "keep": keep, "success_metric": success_metric, "stage": int(stage),
                    "video": requested_video, "fold_servo": bool(fold_servo)}
        journal = {"format": _JOURNAL_FORMAT, "repo_id": repo_id, "settings": settings, "sources": [],
                   "episodes": 0, "frames": 0, "files": [], "features": None, "fps": None}
    resumed = journal["episodes"] > 0
    if "episode_sources" not in journal:  # a journal from before the record: recover it if it can be
        try:
            journal["episode_sources"] = episode_sources(root, journal) if resumed else []
        except ValueError:
            journal["episode_sources"] = None

    data = resolve_data_dir(data_dir)
    t_roll = t_write = 0.0
    frames_written = 0
    interrupted = False
    deferred = _Deferred()
    try:
        with _sigterm_as_interrupt():
            for src_index, src in enumerate(sources):
                if src.kept >= episodes or src.attempts >= max_attempts:
                    continue
                src_data = data
                if src_data is None and src.policy != "reference":
                    from vividex_envs.rl.evaluate import load_policy_metadata

                    trained = load_policy_metadata(src.policy).get("data_dir")
                    if trained and Path(trained).is_dir():
                        src_data = Path(trained)
                env = gym.make("ViViDex-Relocate-v0", **src.env_kwargs, data_dir=src_data, mode="test", stage=stage)
                try:
                    if src.policy != "reference" and src.model is None:
                        from stable_baselines3 import PPO

                        src.model = PPO.load(src.policy, device="cpu")
                    src.object_id = env.unwrapped.object_id
                    src.task = src.task or task_string(src.object_id)
                    obs_space = env.observation_space
                    has_cloud = isinstance(obs_space, gym.spaces.Dict) and "point_cloud" in obs_space.spaces
                    fps = int(env.metadata["render_fps"])
                    while src.kept < episodes and src.attempts < max_attempts:
                        t0 = time.perf_counter()
                        frames, metrics = _rollout(env, src, settings["seed"] + src.attempts, has_cloud,
                                                   settings["video"])
                        t_roll += time.perf_counter() - t0
                        src.attempts += 1
                        ok = keep == "all" or metrics.get(success_metric, 0.0) >= 0.5
                        say(f"{src.object_id}: attempt {src.attempts} {success_metric}={metrics.get(success_metric, 0):.0f} "
                            f"{'kept' if ok else 'dropped'} ({src.kept + ok}/{episodes})")
                        if not ok:
                            journal["sources"] = [s.as_json() for s in sources]
                            if root.is_dir():
                                _write_json_atomic(root / JOURNAL, journal)
                            continue
                        feats = dataset_features(
                            frames[0][STATE_KEY].shape[0], frames[0]["action"].shape[0],
                            frames[0][CLOUD_KEY].shape if has_cloud else None,
                            frames[0][VIDEO_KEY].shape if VIDEO_KEY in frames[0] else None)
                        if journal["features"] is None:
                            journal["features"], journal["fps"] = _jsonable(feats), fps
                        elif _jsonable(feats) != journal["features"] or fps != journal["fps"]:
                            raise ValueError(
                                f"policy {src.policy!r} gives features {_jsonable(feats)} at {fps} fps; the dataset "
                                f"has {journal['features']} at {journal['fps']} fps")
                        t0 = time.perf_counter()
                        with deferred.signals():
                            src.kept += 1
                            journal["sources"] = [s.as_json() for s in sources]
                            if journal["episode_sources"] is not None:
                                journal["episode_sources"].append(src_index)
                            _commit(LeRobotDataset, root, staging, repo_id, fps, feats, frames, src.task, journal,
                                    robot_type=ROBOT_TYPES.get(env.unwrapped.hand, env.unwrapped.hand))
                        t_write += time.perf_counter() - t0
                        frames_written += len(frames)
                finally:
                    env.close()
    except KeyboardInterrupt:
        interrupted = True
        say("interrupted: every committed episode is kept; run the same command again to resume")
    summary = {
        "root": str(root), "repo_id": repo_id, "episodes": journal["episodes"], "frames": journal["frames"],
        "sources": [s.as_json() for s in sources], "resumed": resumed, "recovered": recovered,
        "interrupted": interrupted,
        "timing": {"rollout_s": t_roll, "write_s": t_write, "frames_written": frames_written,
                   "frames_written_per_s": frames_written / t_write if t_write > 0 else float("nan")},
    }
    if push_to_hub and not interrupted:
        if journal["episodes"] == 0:
            raise ValueError("nothing to push: no episode was kept")
        push_dataset(root, repo_id, private=private)
        summary["pushed"] = True
    return summary


def push_dataset(root: str | os.PathLike, repo_id: str, private: bool = False) -> None:
    """Upload a collected dataset with ``LeRobotDataset.push_to_hub`` (needs network and a token)."""
    from lerobot.datasets import LeRobotDataset

    ds = LeRobotDataset(repo_id, root=root)
    ds.push_to_hub(private=private, tags=["vividex", "dexterous-manipulation", "point-cloud"])


#: ``_commit`` compacts ``meta/episodes`` once it holds more files than this (see ``_compact_episode_metadata``).
EPISODE_META_FILES_MAX = 32


def _compact_episode_metadata(root: Path) -> bool:
    """Rewrite ``meta/episodes/`` as one parquet file; True if it held more than one.

    Each commit's ``finalize`` closes LeRobot's episodes-metadata writer, so every kept episode adds
    a file there, and ``LeRobotDataset.resume`` reads them all back: without this the commit grows
    from about 1 s to about 20 s at 750 episodes (``benchmarks/commit_growth.py``). The rows are
    kept as they are but for their ``meta/episodes/chunk_index`` and ``file_index`` (now 0, 0); the
    data files are not touched. Runs inside a commit, so a crash is rolled back with ``meta/``.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder = root / "meta" / "episodes"
    files = sorted(folder.rglob("*.parquet"))
    if len(files) <= 1:
        return False
    table = pa.concat_tables([pq.read_table(f) for f in files], promote_options="default")
    table = table.sort_by("episode_index")
    for col in ("meta/episodes/chunk_index", "meta/episodes/file_index"):
        if col in table.column_names:
            i = table.column_names.index(col)
            table = table.set_column(i, table.schema.field(i), pa.array(np.zeros(table.num_rows, dtype=np.int64),
                                                                       type=table.schema.field(i).type))
    target = folder / "chunk-000" / "file-000.parquet"
    tmp = target.with_name(target.name + ".tmp")
    target.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, tmp)
    for f in files:
        f.unlink()
    for d in sorted(folder.glob("chunk-*"), reverse=True):
        if d != target.parent and not any(d.iterdir()):
            d.rmdir()
    os.replace(tmp, target)
    return True


def _jsonable(feats: dict) -> dict:
    return json.loads(json.dumps({k: {**v, "shape": list(v["shape"])} for k, v in feats.items()}))


def _commit(LeRobotDataset, root: Path, staging: Path, repo_id: str, fps: int, feats: dict,
            frames: list[dict[str, Any]], task: str, journal: dict[str, Any], robot_type: str = "adroit") -> None:
    """Write one episode and finalise (see the module docstring: crash safety)."""
    from lerobot.configs.video import RGBEncoderConfig

    first = not root.is_dir()
    videos = {"rgb_encoder": RGBEncoderConfig(vcodec=VIDEO_CODEC)} if VIDEO_KEY in feats else {}
    if first:
        ds = LeRobotDataset.create(repo_id, fps=fps, features=feats, root=staging, robot_type=robot_type,
                                   use_videos=bool(videos), **videos)
        target = staging
    else:
        backup = root / _BACKUP
        if backup.exists():
            shutil.rmtree(backup)
        backup.mkdir()
        shutil.copytree(root / "meta", backup / "meta")  # holds the journal of the last commit
        ds = LeRobotDataset.resume(repo_id, root=root, **videos)
        target = root
    try:
        for f in frames:
            ds.add_frame({**f, "task": task})
        ds.save_episode()
    finally:
        ds.finalize()
    if len(list((target / "meta" / "episodes").rglob("*.parquet"))) > EPISODE_META_FILES_MAX:
        _compact_episode_metadata(target)
    journal["episodes"] += 1
    journal["frames"] += len(frames)
    journal["files"] = _payload_files(target)
    _write_json_atomic(target / JOURNAL, journal)
    if first:
        os.replace(staging, root)
    else:
        shutil.rmtree(root / _BACKUP)
