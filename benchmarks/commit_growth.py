"""How the cost of one ``vividex collect`` commit grows with the dataset it is added to.

``collect`` commits every kept episode on its own (``LeRobotDataset.resume``, ``add_frame`` x T,
``save_episode``, ``finalize``, the journal), so that a SIGKILL loses nothing (docs/lerobot.md,
"Crash safety"). Each commit starts a new data file and a new episodes-metadata file, and
``resume`` reads them all back: the commit got slower as the dataset grew, until ``_commit``
began to compact ``meta/episodes`` into one file once it holds more than
``EPISODE_META_FILES_MAX`` (32) files. On a dataset written before that, the first timed commit
does the compaction, and the ones after it show the cost with it.

This copies a collected dataset (``--root``) to a temporary directory, then times ``--commits``
commits of episodes taken from it, through the collector's own ``_commit``. Peer in the same run:
LeRobot's writer in one session (``create``, the same episodes with ``add_frame`` and
``save_episode``, one ``finalize``), what ``vividex merge-datasets`` uses. The last line is
``ratio_commit_vs_one_session: X`` (the median of our seconds per episode / the peer's).

    PYTHONPATH=. .venv/bin/python benchmarks/commit_growth.py --root data/lr-allegro-unified15-512 [--no-compact]
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", required=True, help="a dataset written by vividex collect")
    ap.add_argument("--commits", type=int, default=3, help="commits to time (default 3)")
    ap.add_argument("--no-compact", action="store_true",
                    help="commit without the compaction of meta/episodes (the collector before it)")
    a = ap.parse_args()

    from lerobot.datasets import LeRobotDataset

    from vividex_envs.lerobot import dataset as lrd

    if a.no_compact:
        lrd.EPISODE_META_FILES_MAX = 10**9
    root = Path(a.root).resolve()
    journal = lrd.load_journal(root)
    if journal is None:
        raise SystemExit(f"{root}: no {lrd.JOURNAL}; not a dataset written by vividex collect")
    src = LeRobotDataset(journal["repo_id"], root=root)
    feats = lrd.written_features(src)
    episodes = [lrd.episode_frames(src, e) for e in range(a.commits)]
    n_files = len(list((root / "data").rglob("*.parquet")))
    print(f"dataset: {journal['episodes']} episodes, {n_files} data files, {journal['frames']} frames")

    with tempfile.TemporaryDirectory(dir=root.parent) as tmp:
        copy = Path(tmp) / root.name
        shutil.copytree(root, copy)
        ours = []
        for frames, task in episodes:
            t0 = time.perf_counter()
            lrd._commit(LeRobotDataset, copy, copy.with_name(copy.name + ".partial"), journal["repo_id"],
                        journal["fps"], feats, frames, task, journal, robot_type=src.meta.robot_type)
            ours.append(time.perf_counter() - t0)
        print("commit s per episode: " + ", ".join(f"{t:.2f}" for t in ours))
        t0 = time.perf_counter()
        peer = LeRobotDataset.create("local/peer", fps=journal["fps"], features=feats, root=Path(tmp) / "peer",
                                     robot_type=src.meta.robot_type, use_videos=False)
        for frames, task in episodes:
            for f in frames:
                peer.add_frame({**f, "task": task})
            peer.save_episode()
        peer.finalize()
        one_session = (time.perf_counter() - t0) / len(episodes)
    median = sorted(ours)[len(ours) // 2]
    print(f"one-session writer s per episode: {one_session:.2f}")
    print(f"ratio_commit_vs_one_session: {median / one_session:.1f}")


if __name__ == "__main__":
    main()
