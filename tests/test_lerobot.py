"""LeRobot export, policies, training and evaluation (skipped when lerobot is not importable).

Runs on the built-in env (no data needed) with the reference replay as the state policy, since the
PPO checkpoints do not succeed yet; the success filter is tested against the env's own metrics.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("lerobot", reason="lerobot is not installed (the 'lerobot' extra, Python >= 3.12)")
pytest.importorskip("diffusers", reason="lerobot[diffusion] is not installed")

import torch  # noqa: E402
from lerobot.datasets import LeRobotDataset  # noqa: E402

from vividex_envs.lerobot import dataset as lrd  # noqa: E402
from vividex_envs.lerobot.evaluate import evaluate_lerobot, load_lerobot_policy  # noqa: E402
from vividex_envs.lerobot.train import resume_visual, train_visual  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
#: A small UNet so that the training tests stay cheap on 2 shared cores.
#: Small clouds keep the tests cheap; "target" gives 6 channels (p, p - goal).
CLOUD = {"num_points": 256, "frame": "target"}
TINY = {"down_dims": [32, 64, 128], "diffusion_step_embed_dim": 32}
#: ... trained at a rate that shows progress within a few dozen steps (no warm-up).
TINY_FAST = {**TINY, "optimizer_lr": 1e-3, "scheduler_warmup_steps": 0}


@pytest.fixture(autouse=True)
def _offline(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    torch.set_num_threads(1)


@contextlib.contextmanager
def _built_in_env():
    """The built-in env for a module-scoped fixture: conftest's per-test removal of ``$VIVIDEX_DATA``
    does not reach it, and the tests replay these datasets in the built-in env."""
    with pytest.MonkeyPatch.context() as mp:
        mp.delenv("VIVIDEX_DATA", raising=False)
        yield


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory) -> Path:
    """Four reference-replay episodes, every one kept, with 256-point target-frame clouds (C = 6)."""
    root = tmp_path_factory.mktemp("lr") / "ds"
    os.environ["HF_HUB_OFFLINE"] = "1"
    with _built_in_env():
        s = lrd.collect(["reference"], root=root, repo_id="local/test", episodes=4, keep="all", seed=3, point_cloud=CLOUD)
    assert s["episodes"] == 4
    return root


def test_collected_dataset_loads_with_lerobot(small_dataset):
    ds = LeRobotDataset("local/test", root=small_dataset)
    assert ds.num_episodes == 4
    assert json.loads((small_dataset / "meta" / "info.json").read_text())["codebase_version"] == "v3.0"
    assert ds.num_frames == 4 * 60  # test mode: full 60-step episodes
    feats = ds.features
    assert feats["observation.state"]["shape"] == (60,) and feats["action"]["shape"] == (30,)
    item = ds[5]
    assert item["observation.state"].shape == (60,) and item["observation.state"].dtype == torch.float32
    assert item["action"].shape == (30,) and item["next.reward"].numel() == 1
    assert item["task"] == "relocate the mustard bottle to the goal"
    assert feats["observation.point_cloud"]["shape"] == (256, 6)
    assert item["observation.point_cloud"].shape == (256, 6) and item["observation.point_cloud"].dtype == torch.float32
    # Stats are per element of the state; actions lie in [-1, 1] (clipped before stepping).
    stats = ds.meta.stats
    assert np.asarray(stats["observation.state"]["min"]).shape == (60,)
    assert np.asarray(stats["action"]["max"]).max() <= 1.0 and np.asarray(stats["action"]["min"]).min() >= -1.0
    # Cloud stats are per channel, pooled over points and frames (DP3's per-xyz normaliser).
    clouds = np.asarray(ds.hf_dataset.with_format("numpy")["observation.point_cloud"][:])
    assert clouds.shape == (240, 256, 6)
    np.testing.assert_allclose(np.asarray(stats["observation.point_cloud"]["min"]).reshape(-1), clouds.min(axis=(0, 1)), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(stats["observation.point_cloud"]["max"]).reshape(-1), clouds.max(axis=(0, 1)), rtol=1e-6)
    # The last frame of every episode is flagged done and no other.
    done = np.asarray(ds.hf_dataset.with_format("numpy")["next.done"][:]).reshape(-1)
    assert done.sum() == 4 and done[59] and not done[:59].any()


def test_collected_frames_are_the_env_rollout(small_dataset):
    """The stored state and actions replay the same episode in a fresh env (same seed)."""
    import gymnasium as gym

    ds = LeRobotDataset("local/test", root=small_dataset)
    cols = ds.hf_dataset.with_format("numpy")
    env = gym.make("ViViDex-Relocate-v0", mode="test", stage=2, obs_mode="state+pointcloud", point_cloud=CLOUD)
    obs, _ = env.reset(seed=3)  # attempt 0 has seed 3
    ref = env.unwrapped.reference_actions()
    np.testing.assert_array_equal(np.asarray(cols["action"][:60]), np.clip(ref[:60], -1, 1).astype(np.float32))
    np.testing.assert_allclose(np.asarray(cols["observation.state"][0]), obs["agent_pos"])
    np.testing.assert_array_equal(np.asarray(cols["observation.point_cloud"][0]), obs["point_cloud"])
    env.close()


def test_success_filter_keeps_what_the_env_calls_success(tmp_path):
    """Default keep='success' keeps exactly the attempts whose SR10 is 1 (checked against evaluate)."""
    from vividex_envs.rl.evaluate import evaluate

    ref = evaluate("reference", episodes=4, seed=0, mode="test", stage=2, env_kwargs={})
    want = [int(r["SR10"]) for r in ref["episodes"]]
    s = lrd.collect(["reference"], root=tmp_path / "ds", repo_id="local/f", episodes=4, max_attempts=4, seed=0,
                    point_cloud=False)
    assert s["sources"][0]["attempts"] == 4
    assert s["episodes"] == sum(want)
    if sum(want):
        ds = LeRobotDataset("local/f", root=tmp_path / "ds")
        assert ds.num_episodes == sum(want)
        assert "observation.point_cloud" not in ds.features and ds.features["observation.state"]["shape"] == (60,)


def test_collection_is_deterministic(tmp_path, small_dataset):
    lrd.collect(["reference"], root=tmp_path / "again", repo_id="local/test", episodes=4, keep="all", seed=3,
                point_cloud=CLOUD)
    a = LeRobotDataset("local/test", root=small_dataset).hf_dataset.with_format("numpy")
    b = LeRobotDataset("local/test", root=tmp_path / "again").hf_dataset.with_format("numpy")
    for key in ("observation.state", "observation.point_cloud", "action", "next.reward"):
        np.testing.assert_array_equal(np.asarray(a[key][:]), np.asarray(b[key][:]))


def test_resume_continues_seeds_and_refuses_other_settings(tmp_path, small_dataset):
    root = tmp_path / "ds"
    lrd.collect(["reference"], root=root, repo_id="local/test", episodes=2, keep="all", seed=3, point_cloud=CLOUD)
    s = lrd.collect([], root=root, repo_id="local/test", episodes=4, keep="all", seed=3)
    assert s["resumed"] and s["episodes"] == 4
    a = LeRobotDataset("local/test", root=small_dataset).hf_dataset.with_format("numpy")
    b = LeRobotDataset("local/test", root=root).hf_dataset.with_format("numpy")
    np.testing.assert_array_equal(np.asarray(a["action"][:]), np.asarray(b["action"][:]))
    with pytest.raises(ValueError, match="seed"):
        lrd.collect([], root=root, repo_id="local/test", episodes=5, keep="all", seed=4)
    with pytest.raises(FileExistsError, match="not a dataset written by vividex collect"):
        lrd.collect(["reference"], root=tmp_path, repo_id="local/test", episodes=1)


_CAN = "ycb-005_tomato_soup_can-20200709-subject-01-20200709_142853"


def test_resume_with_more_policies_extends_the_dataset_in_its_cloud_settings(tmp_path):
    root = tmp_path / "ds"
    lrd.collect(["reference"], root=root, repo_id="local/ext", episodes=1, keep="all", seed=3, point_cloud=CLOUD)
    # A second source, given after the stored one, without point-cloud settings: it gets the dataset's.
    s = lrd.collect(["reference", "reference"], root=root, repo_id="local/ext", episodes=1, keep="all", seed=3,
                    env_kwargs={"tail_ease_steps": 4})
    assert s["resumed"] and s["episodes"] == 2
    j = lrd.load_journal(root)
    assert [x["kept"] for x in j["sources"]] == [1, 1]
    assert j["sources"][1]["env_kwargs"]["point_cloud"] == CLOUD
    assert j["sources"][1]["env_kwargs"]["tail_ease_steps"] == 4
    ds = LeRobotDataset("local/ext", root=root)
    assert ds.meta.total_episodes == 2 and ds[ds.meta.episodes["dataset_from_index"][1]]["observation.point_cloud"].shape == (256, 6)
    with pytest.raises(ValueError, match="same policies"):
        lrd.collect([str(REPO / "policies" / "relocate" / f"{_CAN}.zip")], root=root, repo_id="local/ext", episodes=1, keep="all", seed=3)


def test_drop_sources_copies_the_dataset_without_a_teacher_and_collect_replaces_it(tmp_path, data_dir):
    """`drop_sources`: the copy keeps the other source's episodes (the same frames), its journal lists
    that source only, and a resume with a new policy after it adds the new teacher's episodes as a
    collection from scratch would; the original is not touched. Old journals (no
    `episode_sources`) are read in source order, checked against each episode's task."""
    import shutil

    teacher = tmp_path / "teacher.zip"  # a second, distinct source policy: a copy of the can policy
    shutil.copy(REPO / "policies" / "relocate" / f"{_CAN}.zip", teacher)
    shutil.copy(REPO / "policies" / "relocate" / f"{_CAN}.json", tmp_path / "teacher.json")
    pc = {"num_points": 64, "frame": "target"}
    root, out = tmp_path / "ds", tmp_path / "without"
    lrd.collect(["reference", str(teacher)], root=root, repo_id="local/drop", episodes=2, keep="all", seed=3,
                point_cloud=pc, data_dir=data_dir)
    journal = lrd.load_journal(root)
    assert journal["episode_sources"] == [0, 0, 1, 1]
    tasks = [s["task"] for s in journal["sources"]]
    assert tasks[0] != tasks[1], "the test needs two objects"

    s = lrd.drop_sources(root, out, [str(teacher)])
    assert (s["episodes_dropped"], s["episodes"]) == (2, 2)
    j = lrd.load_journal(out)
    assert [x["policy"] for x in j["sources"]] == ["reference"] and j["episode_sources"] == [0, 0]
    assert lrd.load_journal(root)["episodes"] == 4
    full = LeRobotDataset("local/drop", root=root).hf_dataset.with_format("numpy")
    kept = LeRobotDataset("local/drop", root=out)
    n = int(kept.meta.total_frames)
    np.testing.assert_array_equal(np.asarray(kept.hf_dataset.with_format("numpy")["action"][:]),
                                  np.asarray(full["action"][:n]))

    s = lrd.collect(["reference", str(teacher)], root=out, repo_id="local/drop", episodes=2, keep="all", seed=3,
                    data_dir=data_dir)
    assert s["episodes"] == 4 and lrd.load_journal(out)["episode_sources"] == [0, 0, 1, 1]
    again = LeRobotDataset("local/drop", root=out).hf_dataset.with_format("numpy")
    for key in ("action", "observation.point_cloud"):
        np.testing.assert_array_equal(np.asarray(again[key][:]), np.asarray(full[key][:]))

    with pytest.raises(ValueError, match="is not a source"):
        lrd.drop_sources(root, tmp_path / "x", ["policies/relocate/nothing.zip"])
    with pytest.raises(FileExistsError, match="exists"):
        lrd.drop_sources(root, out, ["reference"])
    with pytest.raises(ValueError, match="without a source"):
        lrd.drop_sources(root, tmp_path / "y", ["reference", str(teacher)])
    # A journal from before the record: source order, checked against the episodes' tasks.
    del journal["episode_sources"]
    assert lrd.episode_sources(root, journal) == [0, 0, 1, 1]
    journal["sources"][0]["kept"], journal["sources"][1]["kept"] = 1, 3
    with pytest.raises(ValueError, match="episode 1 has task"):
        lrd.episode_sources(root, journal)


def test_merge_datasets_joins_parallel_collections_of_one_source(tmp_path, small_dataset):
    """Two collections of the same source with other seeds merge into one source (kept and attempts
    add up, episodes in part order, frames unchanged); the same seed twice, other features, and a
    resume of the merged dataset are refused."""
    with _built_in_env():
        lrd.collect(["reference"], root=tmp_path / "b", repo_id="local/test", episodes=2, keep="all", seed=7,
                    point_cloud=CLOUD)
        lrd.collect(["reference"], root=tmp_path / "c", repo_id="local/test", episodes=1, keep="all", seed=3,
                    point_cloud=CLOUD)
        lrd.collect(["reference"], root=tmp_path / "d", repo_id="local/test", episodes=1, keep="all", seed=9,
                    point_cloud={"num_points": 128, "frame": "target"})
    s = lrd.merge_datasets([small_dataset, tmp_path / "b"], tmp_path / "m")
    assert (s["episodes"], len(s["sources"])) == (6, 1)
    assert (s["sources"][0]["kept"], s["sources"][0]["attempts"]) == (6, 6)
    j = lrd.load_journal(tmp_path / "m")
    assert j["episode_sources"] == [0] * 6 and [p["seed"] for p in j["merged_from"]] == [3, 7]
    merged = LeRobotDataset("local/test", root=tmp_path / "m")
    a = LeRobotDataset("local/test", root=small_dataset).hf_dataset.with_format("numpy")
    b = LeRobotDataset("local/test", root=tmp_path / "b").hf_dataset.with_format("numpy")
    m = merged.hf_dataset.with_format("numpy")
    for key in ("action", "observation.point_cloud"):
        np.testing.assert_array_equal(np.asarray(m[key][:]), np.concatenate([np.asarray(a[key][:]), np.asarray(b[key][:])]))
    assert merged.meta.total_episodes == 6 and list(merged.meta.episodes["episode_index"]) == list(range(6))

    with pytest.raises(ValueError, match="with seed 3: their episodes would repeat"):
        lrd.merge_datasets([small_dataset, tmp_path / "c"], tmp_path / "x")
    with pytest.raises(ValueError, match="has features"):
        lrd.merge_datasets([small_dataset, tmp_path / "d"], tmp_path / "y")
    with pytest.raises(FileExistsError):
        lrd.merge_datasets([small_dataset, tmp_path / "b"], tmp_path / "m")
    with pytest.raises(ValueError, match="merged from 2 collections"):
        lrd.collect([], root=tmp_path / "m", repo_id="local/test", episodes=8, keep="all", seed=3)


def test_episode_metadata_is_compacted_and_the_dataset_unchanged(tmp_path, small_dataset, monkeypatch):
    """Once meta/episodes holds more than EPISODE_META_FILES_MAX files, a commit rewrites it as one
    file: the dataset reads the same episodes and frames as one collected without it, and resumes."""
    monkeypatch.setattr(lrd, "EPISODE_META_FILES_MAX", 2)
    root = tmp_path / "ds"
    with _built_in_env():
        lrd.collect(["reference"], root=root, repo_id="local/test", episodes=4, keep="all", seed=3, point_cloud=CLOUD)
    files = sorted((root / "meta" / "episodes").rglob("*.parquet"))
    assert len(files) <= 2, files  # 4 commits, one file each, compacted at the third
    a, b = LeRobotDataset("local/test", root=small_dataset), LeRobotDataset("local/test", root=root)
    for col in ("episode_index", "tasks", "length", "dataset_from_index", "dataset_to_index", "data/file_index"):
        assert list(a.meta.episodes[col]) == list(b.meta.episodes[col]), col
    for key in ("action", "observation.point_cloud"):
        np.testing.assert_array_equal(np.asarray(a.hf_dataset.with_format("numpy")[key][:]),
                                      np.asarray(b.hf_dataset.with_format("numpy")[key][:]))
    np.testing.assert_array_equal(a[150]["observation.point_cloud"].numpy(), b[150]["observation.point_cloud"].numpy())
    with _built_in_env():
        s = lrd.collect([], root=root, repo_id="local/test", episodes=6, keep="all", seed=3)
    c = LeRobotDataset("local/test", root=root)
    assert s["episodes"] == 6 and c.meta.total_episodes == 6 and list(c.meta.episodes["episode_index"]) == list(range(6))
    assert len(c) == int(c.meta.episodes["dataset_to_index"][-1])


_COLLECT_SCRIPT = """
import sys
from vividex_envs.lerobot.dataset import collect
collect(["reference"], root=sys.argv[1], repo_id="local/kill", episodes=int(sys.argv[2]), keep="all",
        point_cloud={"num_points": 128})
"""


def _env():
    return {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""),
            "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}


def test_sigkill_mid_collection_leaves_finished_episodes_readable(tmp_path):
    root = tmp_path / "ds"
    proc = subprocess.Popen([sys.executable, "-c", _COLLECT_SCRIPT, str(root), "500"], env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 300
        while time.time() < deadline:
            j = lrd.load_journal(root) if (root / lrd.JOURNAL).is_file() else None
            if j is not None and j["episodes"] >= 2:
                break
            assert proc.poll() is None, "collector ended early"
            time.sleep(0.02)
        else:
            pytest.fail("collector did not commit 2 episodes in time")
        time.sleep(0.1)  # into the next rollout
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    if (root / ".vividex_commit").exists():  # the kill landed inside a commit: roll it back
        assert lrd.recover(root)
    committed = lrd.load_journal(root)["episodes"]
    assert committed >= 2
    ds = LeRobotDataset("local/kill", root=root)
    assert ds.num_episodes == committed and ds.num_frames == 60 * committed
    assert ds[ds.num_frames - 1]["episode_index"] == committed - 1
    # Resuming finishes the job on top of what was kept.
    s = lrd.collect([], root=root, repo_id="local/kill", episodes=committed + 1, keep="all")
    assert s["episodes"] == committed + 1
    assert LeRobotDataset("local/kill", root=root).num_episodes == committed + 1


_CRASH_IN_COMMIT = """
import os, signal, sys
from lerobot.datasets import LeRobotDataset
import vividex_envs.lerobot.dataset as lrd
# Die inside the LeRobot writer: after save_episode, before finalize wrote the parquet footers.
LeRobotDataset.finalize = lambda self: os.kill(os.getpid(), signal.SIGKILL)
lrd.collect([], root=sys.argv[1], repo_id="local/crash", episodes=3, keep="all")
"""


def test_commit_killed_inside_the_writer_is_rolled_back(tmp_path):
    root = tmp_path / "ds"
    lrd.collect(["reference"], root=root, repo_id="local/crash", episodes=2, keep="all", point_cloud={"num_points": 128})
    r = subprocess.run([sys.executable, "-c", _CRASH_IN_COMMIT, str(root)], env=_env(), capture_output=True)
    assert r.returncode == -signal.SIGKILL
    assert (root / ".vividex_commit").is_dir()
    s = lrd.collect([], root=root, repo_id="local/crash", episodes=3, keep="all")
    assert s["recovered"] and s["episodes"] == 3
    ds = LeRobotDataset("local/crash", root=root)
    assert ds.num_episodes == 3 and ds.num_frames == 180


def test_video_is_the_render_of_each_frame_and_policies_do_not_read_it(tmp_path):
    """``video=``: an H.264 ``observation.images.scene`` whose frames decode to the env's render of
    the same state; a resume asking for another size is refused; trained policies list no video input."""
    import gymnasium as gym

    root = tmp_path / "ds"
    size = {"width": 64, "height": 48}
    s = lrd.collect(["reference"], root=root, repo_id="local/vid", episodes=1, keep="all", seed=3,
                    point_cloud={"num_points": 64}, video=size)
    assert s["episodes"] == 1
    ds = LeRobotDataset("local/vid", root=root)
    ft = ds.meta.features[lrd.VIDEO_KEY]
    assert ft["dtype"] == "video" and tuple(ft["shape"]) == (48, 64, 3) and ft["info"]["video.codec"] == "h264"
    assert ds.meta.robot_type == "adroit"
    env = gym.make("ViViDex-Relocate-v0", mode="test", stage=2, obs_mode="state+pointcloud",
                   point_cloud={"num_points": 64})
    env.reset(seed=3)
    want = torch.from_numpy(env.unwrapped.render_rgb(64, 48)).permute(2, 0, 1).float() / 255.0
    for _ in range(55):
        env.step(env.unwrapped.reference_actions()[_])
    later = torch.from_numpy(env.unwrapped.render_rgb(64, 48)).permute(2, 0, 1).float() / 255.0
    env.close()
    got0, got55 = ds[0][lrd.VIDEO_KEY], ds[55][lrd.VIDEO_KEY]
    assert got0.shape == (3, 48, 64)
    assert (got0 - want).abs().mean() < 0.03  # lossy codec, same picture
    # Frame 55 decodes to the render after 55 steps (0.016 here), not to the first one (0.033).
    assert (got55 - later).abs().mean() < min(0.03, 0.7 * (got55 - want).abs().mean())
    with pytest.raises(ValueError, match="video"):
        lrd.collect(["reference"], root=root, repo_id="local/vid", episodes=2, keep="all", seed=3,
                    video={"width": 32, "height": 32})
    with pytest.raises(ValueError, match="width"):
        lrd.collect(["reference"], root=tmp_path / "bad", repo_id="local/bad", episodes=1, video={"width": 63})
    train_visual(root, tmp_path / "run", policy_type="vividex_pointnet_bc", steps=2, batch_size=4)
    policy, *_ = load_lerobot_policy(tmp_path / "run")
    assert lrd.VIDEO_KEY not in policy.config.input_features
    assert set(policy.config.input_features) == {"observation.state", "observation.point_cloud"}


def test_fold_servo_records_the_servo_free_actions_and_the_student_env(tmp_path, data_dir):
    """`fold_servo`: the served can replay's actions are recorded as the servo-free env's (the
    slides' servo share folded in); the student's env (journal, checkpoint) has no object servo,
    and the recorded actions replayed in it end where the served episode ends."""
    import gymnasium as gym

    seq = "ycb-005_tomato_soup_can-20200709-subject-01-20200709_142853"
    kw = dict(trajectory=seq, action_mode="residual",
              residual_scale=0.3, grasp_squeeze=1.0, hand_init="reference", sim={"timestep": 0.005, "substeps": 5},
              tail_ease_steps=8, fit_root_in_range=True, approach_slowdown=3.0, approach_open=0.35,
              object_servo=[4.0, 0.36])
    s = lrd.collect(["reference"], root=tmp_path / "d", repo_id="local/fold", episodes=1, keep="all", seed=0,
                    point_cloud={"num_points": 64, "frame": "target"}, env_kwargs=kw, data_dir=data_dir,
                    fold_servo=True)
    src = s["sources"][0]
    assert src["env_kwargs"]["object_servo"] == [4.0, 0.36] and src["student_env_kwargs"]["object_servo"] is None
    ds = LeRobotDataset("local/fold", root=tmp_path / "d")
    actions = np.stack([ds[i]["action"].numpy() for i in range(ds.num_frames)])
    assert np.abs(actions[:, :3]).max() > 0.1 and np.all(actions[:, 3:] == 0.0)

    def final_distance(env_kwargs, acts):
        env = gym.make("ViViDex-Relocate-v0", **env_kwargs, data_dir=data_dir, mode="test", stage=2)
        env.reset(seed=0)
        for a in acts:
            env.step(a)
        return env.unwrapped.metrics()["final_goal_distance"]

    served = final_distance(src["env_kwargs"], np.zeros_like(actions))
    assert served < 0.03 and abs(final_distance(src["student_env_kwargs"], actions) - served) < 2e-3
    # The student's checkpoint runs in the servo-free env.
    train_visual(tmp_path / "d", tmp_path / "run", policy_type="vividex_pointnet_bc", steps=1, batch_size=4, log_every=1)
    side = json.loads((tmp_path / "run" / "checkpoints" / "last" / "pretrained_model" / "vividex.json").read_text())
    assert side["env_kwargs"]["object_servo"] is None and side["sources"][0]["env_kwargs"]["object_servo"] is None
    # A resume must repeat the setting.
    with pytest.raises(ValueError, match="fold_servo"):
        lrd.collect([], root=tmp_path / "d", repo_id="local/fold", episodes=2, keep="all", seed=0, data_dir=data_dir)


def test_push_to_hub_goes_up_to_the_upload(small_dataset, monkeypatch):
    """push_dataset drives LeRobot's push_to_hub up to the upload call (the network is cut there)."""
    import huggingface_hub

    calls = {}

    class UploadReached(Exception):
        pass

    def create_repo(self, repo_id, **kw):
        calls["create_repo"] = (repo_id, kw)

    def upload_folder(self, **kw):
        calls["upload_folder"] = kw
        raise UploadReached

    monkeypatch.setattr(huggingface_hub.HfApi, "create_repo", create_repo)
    monkeypatch.setattr(huggingface_hub.HfApi, "upload_folder", upload_folder)
    with pytest.raises(UploadReached):
        lrd.push_dataset(small_dataset, "local/test", private=True)
    assert calls["create_repo"] == ("local/test", {"private": True, "repo_type": "dataset", "exist_ok": True})
    up = calls["upload_folder"]
    assert Path(up["folder_path"]) == small_dataset and up["repo_type"] == "dataset"
    assert (Path(up["folder_path"]) / "meta" / "info.json").is_file()


def test_plugin_types_are_registered():
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class

    import vividex_envs.lerobot.policies as P

    for name in P.POLICY_TYPES:
        assert name in PreTrainedConfig.get_known_choices()
        assert get_policy_class(name).name == name
    cfg = P.VividexDP3Config()
    assert (cfg.horizon, cfg.n_obs_steps, cfg.n_action_steps, cfg.num_inference_steps) == (16, 2, 8, 10)
    assert cfg.noise_scheduler_type == "DDIM" and cfg.prediction_type == "sample"
    with pytest.raises(ValueError, match="n_action_steps"):
        P.VividexDP3Config(n_action_steps=16)


def test_dp3_encoder_is_permutation_invariant_and_uses_the_cloud():
    from vividex_envs.lerobot.policies.pointnet import DP3PointNet

    torch.manual_seed(0)
    net = DP3PointNet(3)
    pts = torch.randn(2, 512, 3)
    out = net(pts)
    assert out.shape == (2, 64)
    torch.testing.assert_close(net(pts[:, torch.randperm(512)]), out)
    assert not torch.allclose(net(pts + 0.5), out)
    with pytest.raises(ValueError, match="channels"):
        net(torch.randn(1, 10, 6))


@pytest.mark.parametrize("layernorm", [True, False])
def test_dp3_encoder_reordered_forward_is_the_layer_stack(layernorm):
    """The in-place ReLUs and the last ReLU after the max-pool give the same values and gradients
    as ``head(max(point_mlp(x)))``, the layers applied in order."""
    from vividex_envs.lerobot.policies.pointnet import DP3PointNet

    torch.manual_seed(1)
    net = DP3PointNet(6, (32, 64, 128), 64, use_layernorm=layernorm).double()
    pts = torch.randn(3, 2, 200, 6, dtype=torch.float64)
    out = net(pts)
    plain = net.head(net.point_mlp(pts).max(dim=-2).values)
    torch.testing.assert_close(out, plain, rtol=0, atol=0)
    g = torch.randn_like(out)
    params = list(net.parameters())
    for a, b in zip(torch.autograd.grad(out, params, g), torch.autograd.grad(plain, params, g)):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


@pytest.mark.parametrize("policy_type,overrides", [("vividex_dp3_cpu", TINY_FAST), ("vividex_pointnet_bc", {})])
def test_training_lowers_the_loss_and_the_checkpoint_reloads(tmp_path, small_dataset, policy_type, overrides):
    s = train_visual(small_dataset, tmp_path / "run", policy_type=policy_type, steps=60, batch_size=16,
                     overrides=overrides, log_every=10, seed=0)
    first, last = s["losses"][1][1], s["losses"][-1][1]  # means over steps 1-10 and 51-60
    assert last < 0.8 * first, s["losses"]
    policy, pre, post, side = load_lerobot_policy(tmp_path / "run")
    assert side["repo_id"] == "local/test" and policy.config.type == policy_type
    policy.reset()
    obs = {"observation.state": torch.zeros(60), "observation.point_cloud": torch.zeros(1, 256, 6)}
    a = post(policy.select_action(pre(obs)))
    assert tuple(a.shape) == (1, 30)


def _weights(run: Path) -> dict:
    from safetensors.torch import load_file

    return load_file(str(run / "checkpoints" / "last" / "pretrained_model" / "model.safetensors"))


def test_interrupted_training_saves_its_last_step_and_resume_gives_the_uninterrupted_weights(tmp_path, small_dataset):
    """DP3 (cosine scheduler, diffusion noise from torch's RNG): stopped by Ctrl-C after step 2 of
    4 and resumed, it ends with the weights and losses of the run that was never stopped."""
    kw = dict(policy_type="vividex_dp3_cpu", steps=4, batch_size=4, overrides=TINY, log_every=1, seed=2)
    whole = train_visual(small_dataset, tmp_path / "whole", **kw)

    def stop_at_step_2(msg: str) -> None:
        if msg.startswith("step 2/"):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_visual(small_dataset, tmp_path / "cut", progress=stop_at_step_2, **kw)
    cut = tmp_path / "cut"
    assert os.readlink(cut / "checkpoints" / "last") == "000002"
    state = json.loads((cut / "checkpoints" / "000002" / "training_state" / "vividex_state.json").read_text())
    assert state["step"] == 2 and [s for s, _ in state["losses"]] == [1, 2]
    res = resume_visual(cut)
    assert res["resumed_from_step"] == 2 and res["steps"] == 4
    a, b = _weights(tmp_path / "whole"), _weights(cut)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert res["losses"] == whole["losses"]
    # The run is done: resuming it again asks for more steps; a fresh run refuses its directory.
    with pytest.raises(ValueError, match="at step 4"):
        resume_visual(cut)
    with pytest.raises(FileExistsError, match="--resume"):
        train_visual(small_dataset, cut, **kw)


def test_resume_extends_a_run_and_refuses_other_settings(tmp_path, small_dataset, capsys):
    from vividex_envs.cli import main

    kw = dict(policy_type="vividex_pointnet_bc", batch_size=4, log_every=1, seed=1)
    train_visual(small_dataset, tmp_path / "six", steps=6, **kw)
    train_visual(small_dataset, tmp_path / "three", steps=3, **kw)
    # BC has no scheduler, so 3 steps then 3 more are the 6-step run.
    assert main(["train-visual", "--resume", "--out", str(tmp_path / "three"), "--steps", "6",
                 "--dataset", str(small_dataset)]) == 0
    a, b = _weights(tmp_path / "six"), _weights(tmp_path / "three")
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert sorted(os.listdir(tmp_path / "three" / "checkpoints")) == ["000003", "000006", "last"]
    capsys.readouterr()
    assert main(["train-visual", "--resume", "--out", str(tmp_path / "three"), "--steps", "8", "--seed", "5"]) == 2
    err = capsys.readouterr().err
    assert "seed=5 differs from the run's 1" in err and "train_args.json" in err
    with pytest.raises(FileNotFoundError, match="train_args.json"):
        resume_visual(tmp_path / "nothing_here")
    # A checkpoint without a training state (written before resume existed) is named.
    import shutil

    shutil.rmtree(tmp_path / "six" / "checkpoints" / "000006" / "training_state")
    with pytest.raises(FileNotFoundError, match="vividex_state.json"):
        resume_visual(tmp_path / "six", steps=8)


def test_evaluate_respects_action_chunks(tmp_path, small_dataset, monkeypatch):
    train_visual(small_dataset, tmp_path / "run", policy_type="vividex_dp3_cpu", steps=2, batch_size=4,
                 overrides=TINY, log_every=1)
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionModel

    calls = []
    orig = DiffusionModel.generate_actions

    def counting(self, batch, noise=None):
        calls.append(batch["observation.state"].shape)
        return orig(self, batch, noise)

    monkeypatch.setattr(DiffusionModel, "generate_actions", counting)
    res = evaluate_lerobot(tmp_path / "run", episodes=1, seed=0)
    assert res["mean"]["episodes"] == 1 and "SR10" in res["mean"] and res["episodes"][0]["length"] == 60
    # 60 steps, 8-action chunks: ceil(60 / 8) = 8 plans, each from (1, n_obs=2, 60) states.
    assert len(calls) == 8 and calls[0] == (1, 2, 60)
    again = evaluate_lerobot(tmp_path / "run", episodes=1, seed=0)
    assert again["episodes"][0]["return"] == res["episodes"][0]["return"]


def test_cli_collect_train_evaluate(tmp_path, small_dataset, capsys):
    from vividex_envs.cli import main

    assert main(["collect", "--policy", "reference", "--episodes", "1", "--root", str(tmp_path / "d"),
                 "--repo-id", "local/cli", "--keep", "all", "--quiet", "--points", "64",
                 "--video", "--video-size", "32", "24"]) == 0
    vid = LeRobotDataset("local/cli", root=tmp_path / "d").meta.features[lrd.VIDEO_KEY]
    assert tuple(vid["shape"]) == (24, 32, 3)
    assert main(["train-visual", "--dataset", str(tmp_path / "d"), "--policy", "vividex_pointnet_bc",
                 "--steps", "2", "--batch-size", "4", "--threads", "2", "--out", str(tmp_path / "run")]) == 0
    assert torch.get_num_threads() == 2
    assert main(["evaluate", str(tmp_path / "run"), "--episodes", "1", "--out", str(tmp_path / "ev")]) == 0
    assert json.loads((tmp_path / "ev.json").read_text())["policy_type"] == "vividex_pointnet_bc"
    # --override reaches a LeRobot checkpoint's env (it was dropped before session 33), and a bad
    # value fails in the env, naming the option.
    assert main(["evaluate", str(tmp_path / "run"), "--episodes", "1", "--out", str(tmp_path / "ev2"),
                 "--override", '{"approach_slowdown": 2.0}']) == 0
    ev2 = json.loads((tmp_path / "ev2.json").read_text())
    assert ev2["env_kwargs"]["approach_slowdown"] == 2.0
    assert ev2["episodes"][0]["length"] > json.loads((tmp_path / "ev.json").read_text())["episodes"][0]["length"]
    capsys.readouterr()
    assert main(["evaluate", str(tmp_path / "run"), "--episodes", "1", "--override", '{"approach_slowdown": -1.0}']) == 2
    assert "approach_slowdown" in capsys.readouterr().err
    assert main(["train-visual", "--dataset", str(tmp_path / "d"), "--steps", "2", "--out", str(tmp_path / "run")]) == 2


def _plugin_installed() -> bool:
    try:
        importlib.metadata.distribution("lerobot_policy_vividex")
        return True
    except importlib.metadata.PackageNotFoundError:
        return False


@pytest.mark.skipif(not _plugin_installed(), reason="plugin distribution lerobot_policy_vividex not installed")
def test_lerobot_train_discovers_the_plugin(tmp_path, small_dataset):
    """`lerobot-train --policy.type=vividex_dp3_cpu` (LeRobot's own CLI) trains and checkpoints."""
    exe = Path(sys.executable).with_name("lerobot-train")
    out = tmp_path / "out"
    r = subprocess.run(
        [str(exe), "--dataset.repo_id=local/test", f"--dataset.root={small_dataset}", "--policy.type=vividex_dp3_cpu",
         "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.down_dims=[32,64,128]", "--steps=2",
         "--batch_size=4", "--num_workers=0", f"--output_dir={out}", "--wandb.enable=false", "--save_freq=2"],
        env=_env(), capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    ckpt = out / "checkpoints" / "last" / "pretrained_model"
    assert json.loads((ckpt / "config.json").read_text())["type"] == "vividex_dp3_cpu"
    policy, pre, post, _ = load_lerobot_policy(ckpt)
    obs = {"observation.state": torch.zeros(60), "observation.point_cloud": torch.zeros(1, 256, 6)}
    assert tuple(post(policy.select_action(pre(obs))).shape) == (1, 30)


@pytest.fixture(scope="module")
def all_frame_dataset(tmp_path_factory) -> Path:
    """Two reference-replay episodes with 64-point frame='all' clouds (Adroit: 6 + 3 x 6 = 24 channels)."""
    root = tmp_path_factory.mktemp("lr_all") / "ds"
    os.environ["HF_HUB_OFFLINE"] = "1"
    with _built_in_env():
        s = lrd.collect(["reference"], root=root, repo_id="local/all", episodes=2, keep="all", seed=5,
                        point_cloud={"num_points": 64, "frame": "all"})
    assert s["episodes"] == 2
    return root


def test_cloud_frame_variants_read_only_their_channels(tmp_path, all_frame_dataset, small_dataset):
    from vividex_envs.lerobot.policies.pointnet import cloud_frame_channels

    assert cloud_frame_channels("world", 24) == (0, 1, 2)
    assert cloud_frame_channels("target", 21) == (0, 1, 2, 3, 4, 5)
    assert cloud_frame_channels("hand", 21) == (0, 1, 2) + tuple(range(6, 21))
    assert cloud_frame_channels("all", 24) == tuple(range(24))
    torch.manual_seed(0)
    cloud = torch.randn(1, 64, 24)
    for frame, read in (("world", 3), ("hand", 21)):
        train_visual(all_frame_dataset, tmp_path / frame, policy_type="vividex_pointnet_bc", steps=2, batch_size=4,
                     cloud_frame=frame)
        policy, pre, post, _ = load_lerobot_policy(tmp_path / frame)
        assert tuple(policy.config.point_cloud_channels) == cloud_frame_channels(frame, 24)
        assert policy.encoder.pointnet.in_channels == read

        def act(c):
            policy.reset()
            return post(policy.select_action(pre({"observation.state": torch.zeros(60), "observation.point_cloud": c})))

        base = act(cloud)
        target_changed = cloud.clone()
        target_changed[..., 3:6] += 1.0  # p - goal: read by neither variant
        torch.testing.assert_close(act(target_changed), base)
        world_changed = cloud.clone()
        world_changed[..., 0] += 1.0
        assert not torch.allclose(act(world_changed), base)
    with pytest.raises(ValueError, match="frame='all'.*target"):
        train_visual(small_dataset, tmp_path / "bad", policy_type="vividex_pointnet_bc", steps=1, cloud_frame="world")
    with pytest.raises(ValueError, match="point_cloud_channels"):
        train_visual(all_frame_dataset, tmp_path / "bad2", policy_type="vividex_pointnet_bc", steps=1,
                     overrides={"point_cloud_channels": [0, 0, 30]})


def test_evaluate_sources_writes_one_row_per_sequence_and_the_mean(tmp_path, all_frame_dataset):
    from vividex_envs.cli import main

    assert main(["train-visual", "--dataset", str(all_frame_dataset), "--policy", "vividex_pointnet_bc",
                 "--steps", "2", "--batch-size", "4", "--cloud-frame", "target", "--out", str(tmp_path / "run")]) == 0
    out = tmp_path / "suite"
    assert main(["evaluate", str(tmp_path / "run"), "--sources", "--episodes", "1", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["cases"]) == 1 and summary["episodes_per_case"] == 1
    case = summary["cases"][0]
    per_case = json.loads((out / f"{case['case']}.json").read_text())
    assert per_case["mean"]["SR10"] == case["SR10"] == summary["mean"]["SR10"]
    assert per_case["env_kwargs"]["point_cloud"]["frame"] == "all" and per_case["env_kwargs"]["obs_mode"] == "pointcloud"
    assert "mean of 1" in (out / "summary.md").read_text()
    # A PPO zip has no sources: the flag is refused with the path in the message.
    assert main(["evaluate", "reference", "--sources", "--episodes", "1"]) == 2


def test_cloud_augmentation_moves_every_frame_channel_with_the_world_points(tmp_path, all_frame_dataset):
    from vividex_envs.lerobot.augment import PAD_POINT, CloudAugmentation

    ds = LeRobotDataset("local/all", root=all_frame_dataset)
    cloud = np.stack([np.asarray(ds.hf_dataset[i]["observation.point_cloud"], dtype=np.float32) for i in (0, 5, 40)])
    cloud[:, -3:] = np.concatenate([PAD_POINT, np.full(21, 7.0, np.float32)])  # padding rows stay as they are
    rng = np.random.default_rng(0)
    out = CloudAugmentation(jitter=0.004, frame="all")(cloud, rng)
    assert out.shape == cloud.shape
    np.testing.assert_array_equal(out[:, -3:], cloud[:, -3:])
    moved = out[:, :-3, :3] - cloud[:, :-3, :3]
    assert 0.0035 < moved.std() < 0.0045
    np.testing.assert_allclose(out[:, :-3, 3:6] - out[:, :-3, :3], cloud[:, :-3, 3:6] - cloud[:, :-3, :3], atol=1e-6)
    for k in range(6, 24, 3):  # each hand block is still one rigid transform of the (new) world points
        for m in range(len(cloud)):
            p, q, q0 = out[m, :-3, :3], out[m, :-3, k:k + 3], cloud[m, :-3, k:k + 3]
            r, *_ = np.linalg.lstsq(np.c_[cloud[m, :-3, :3], np.ones(len(p))], q0, rcond=None)
            np.testing.assert_allclose(r[:3].T @ r[:3], np.eye(3), atol=1e-4)
            np.testing.assert_allclose(p @ r[:3] + r[3], q, atol=2e-5)
            assert np.abs(q - q0).max() > 1e-3
    again = CloudAugmentation(jitter=0.004, frame="all")(cloud, np.random.default_rng(0))
    np.testing.assert_array_equal(again, out)
    sub = CloudAugmentation(resample=True, frame="all")(cloud, rng)
    for m in range(len(cloud)):
        rows = {r.tobytes() for r in cloud[m]}
        assert all(r.tobytes() in rows for r in sub[m]) and len({r.tobytes() for r in sub[m]}) < len(rows)
    with pytest.raises(ValueError, match="jitter.*-0.1"):
        CloudAugmentation(jitter=-0.1)
    with pytest.raises(ValueError, match="frame='target'.*24 channels"):
        CloudAugmentation(jitter=0.01, frame="target")(cloud, rng)
    s = train_visual(all_frame_dataset, tmp_path / "aug", policy_type="vividex_pointnet_bc", steps=2, batch_size=4,
                     cloud_jitter=0.004, cloud_resample=True)
    assert s["augmentation"] == {"jitter": 0.004, "resample": True, "frame": "all"}
