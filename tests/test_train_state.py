"""PPO training plumbing: a tiny run on the built-in env (no data), normalisation, resume, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vividex_envs.rl.presets import get_preset
from vividex_envs.rl.train_state import train

TINY = dict(n_envs=2, num_threads=1, n_steps=32, batch_size=32, n_epochs=1, eval_every=64, eval_episodes=1,
            checkpoint_every=64, curriculum_every=64, curriculum_episodes=1, normalization_steps=16)


def tiny(**kw):
    return get_preset("fast", **{**TINY, **kw})


def test_tiny_run_normalises_observations_and_resumes(tmp_path):
    from stable_baselines3 import PPO

    from vividex_envs.rl.normalize import ObservationNormalizer

    out = tmp_path / "run"
    s = train(tiny(), total_steps=64, out_dir=out, seed=3, data_dir=None, progress=False, verbose=False)
    assert s["num_timesteps"] >= 64
    for f in ("config.json", "eval.csv", "last.zip", "last.json", "best.zip", "summary.json"):
        assert (out / f).is_file(), f
    model = PPO.load(out / "last.zip", device="cpu")
    norm = [m for m in model.policy.modules() if isinstance(m, ObservationNormalizer)]
    assert len(norm) == 1
    mean, std = norm[0].mean.numpy(), norm[0].std.numpy()
    assert mean.shape == (346,) and np.all(std >= 1e-2)
    assert np.abs(mean).max() > 0.05 and std.max() > 0.5  # measured, not the identity placeholder
    side = json.loads((out / "last.json").read_text())
    assert side["env_kwargs"]["hand_init"] == "reference" and side["env_kwargs"]["grasp_squeeze"] == 1.0
    assert side["env_kwargs"]["reward"] == {"gate_hand_term": False}
    # Resume continues the step count with the stored normaliser untouched.
    s2 = train("fast", total_steps=128, out_dir=out, resume=True, progress=False, verbose=False)
    assert s2["num_timesteps"] >= 128
    again = PPO.load(out / "last.zip", device="cpu")
    n2 = [m for m in again.policy.modules() if isinstance(m, ObservationNormalizer)][0]
    np.testing.assert_array_equal(n2.mean.numpy(), mean)


def test_init_from_fine_tunes_a_policy_in_its_env_with_overrides(tmp_path):
    from stable_baselines3 import PPO

    from vividex_envs.rl.normalize import ObservationNormalizer

    src = tmp_path / "src"
    train(tiny(), total_steps=64, out_dir=src, seed=3, data_dir=None, progress=False, verbose=False)
    ft = tmp_path / "ft"
    s = train(tiny(), total_steps=64, out_dir=ft, seed=11, data_dir=None, progress=False, verbose=False,
              init_from=src / "last.zip", extra_env_kwargs={"tail_ease_steps": 4})
    assert s["num_timesteps"] >= 64
    config = json.loads((ft / "config.json").read_text())
    source_kw = json.loads((src / "last.json").read_text())["env_kwargs"]
    assert config["env_kwargs"] == {**source_kw, "tail_ease_steps": 4}
    assert config["init_from"]["policy"].endswith("last.zip") and config["init_from"]["num_timesteps"] >= 64
    norm = lambda z: [m for m in PPO.load(z, device="cpu").policy.modules() if isinstance(m, ObservationNormalizer)][0]
    # The normaliser is the source's (seed 11 would have measured other statistics), then left alone.
    np.testing.assert_array_equal(norm(ft / "last.zip").mean.numpy(), norm(src / "last.zip").mean.numpy())
    assert json.loads((ft / "last.json").read_text())["env_kwargs"]["tail_ease_steps"] == 4
    from vividex_envs.rl.export import export_policy

    exported = export_policy(ft / "last.zip", tmp_path / "policies" / "ft.zip")
    assert json.loads(exported.with_suffix(".json").read_text())["init_from"] == config["init_from"]
    from vividex_envs.rl.evaluate import evaluate

    # `vividex evaluate --override`: the stored kwargs with one changed.
    res = evaluate(ft / "last.zip", episodes=1, env_overrides={"tail_ease_steps": 0})
    assert res["env_kwargs"] == {**source_kw, "tail_ease_steps": 0}
    with pytest.raises(ValueError, match="resume"):
        train(tiny(), total_steps=64, out_dir=tmp_path / "x", init_from=src / "last.zip", resume=True,
              progress=False, verbose=False)
    with pytest.raises(FileNotFoundError):
        train(tiny(), total_steps=64, out_dir=tmp_path / "y", init_from=tmp_path / "missing.zip",
              progress=False, verbose=False)


def test_precision_fine_tune_sets_log_std_and_preset_fields(tmp_path):
    from stable_baselines3 import PPO

    src = tmp_path / "src"
    train(tiny(), total_steps=64, out_dir=src, seed=3, data_dir=None, progress=False, verbose=False)
    source_log_std = PPO.load(src / "last.zip", device="cpu").policy.log_std.detach().numpy()
    assert np.all(source_log_std > -1.2)  # the fast preset's -1.0 after one small update
    ft = tmp_path / "ft"
    train(tiny(), total_steps=64, out_dir=ft, seed=5, data_dir=None, progress=False, verbose=False,
          init_from=src / "last.zip", log_std=-2.5, preset_overrides={"learning_rate": 5e-5})
    config = json.loads((ft / "config.json").read_text())
    assert config["preset"]["learning_rate"] == 5e-5 and config["init_from"]["log_std"] == -2.5
    model = PPO.load(ft / "last.zip", device="cpu")
    # Set before training, then moved by one epoch at 5e-5 only.
    np.testing.assert_allclose(model.policy.log_std.detach().numpy(), -2.5, atol=0.05)
    assert model.learning_rate == 5e-5
    # A resume keeps the stored fields (and refuses new ones).
    train("fast", total_steps=128, out_dir=ft, resume=True, progress=False, verbose=False)
    assert json.loads((ft / "config.json").read_text())["preset"]["learning_rate"] == 5e-5
    with pytest.raises(ValueError, match="preset_overrides"):
        train("fast", total_steps=192, out_dir=ft, resume=True, progress=False, verbose=False,
              preset_overrides={"learning_rate": 1e-3})
    with pytest.raises(ValueError, match="init_from"):
        train(tiny(), total_steps=64, out_dir=tmp_path / "x", log_std=-2.0, progress=False, verbose=False)
    with pytest.raises(ValueError, match="log_std must lie"):
        train(tiny(), total_steps=64, out_dir=tmp_path / "y", init_from=src / "last.zip", log_std=3.0,
              progress=False, verbose=False)
    with pytest.raises(ValueError, match="unknown preset field"):
        train(tiny(), total_steps=64, out_dir=tmp_path / "z", preset_overrides={"learning_rat": 1e-4},
              progress=False, verbose=False)


def test_policy_warmup_trains_only_the_value_net_first(tmp_path):
    """policy_warmup_steps: the update after the first 64-step rollout leaves the action net (zero
    at the start) and the log-std as they were while the value net moves; the next one moves the
    policy. Without the warm-up the first update already moves it."""
    import torch as th
    from stable_baselines3 import PPO

    def params(path):
        pol = PPO.load(path, device="cpu").policy
        return (th.cat([q.flatten() for q in pol.action_net.parameters()]).clone(), pol.log_std.detach().clone(),
                th.cat([q.flatten() for q in pol.mlp_extractor.value_net.parameters()]).clone())

    out = tmp_path / "warm"
    train(tiny(policy_warmup_steps=64, learning_rate=1e-3, target_kl=None), total_steps=128, out_dir=out, seed=3,
          data_dir=None, progress=False, verbose=False)
    act64, std64, v64 = params(out / "checkpoints" / "ppo_64.zip")
    act128, std128, v128 = params(out / "checkpoints" / "ppo_128.zip")
    assert th.count_nonzero(act64) == 0 and th.allclose(std64, th.full_like(std64, -1.0))
    assert th.count_nonzero(act128) > 0 and not th.equal(v64, v128)
    cold = tmp_path / "cold"
    train(tiny(learning_rate=1e-3, target_kl=None), total_steps=64, out_dir=cold, seed=3, data_dir=None,
          progress=False, verbose=False)
    assert th.count_nonzero(params(cold / "checkpoints" / "ppo_64.zip")[0]) > 0
    with pytest.raises(ValueError, match="policy_warmup_steps"):
        get_preset("fast", policy_warmup_steps=-1)


def test_same_seed_same_statistics(tmp_path):
    from stable_baselines3 import PPO

    from vividex_envs.rl.normalize import ObservationNormalizer

    means = []
    for k in range(2):
        out = tmp_path / f"r{k}"
        train(tiny(eval_episodes=0), total_steps=32, out_dir=out, seed=5, progress=False, verbose=False)
        m = PPO.load(out / "last.zip", device="cpu")
        means.append([x for x in m.policy.modules() if isinstance(x, ObservationNormalizer)][0].mean.numpy())
    np.testing.assert_array_equal(means[0], means[1])


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="hand_init"):
        get_preset("fast", hand_init="floor")
    with pytest.raises(ValueError, match="normalization_steps"):
        get_preset("fast", normalization_steps=0)
    with pytest.raises(ValueError, match="extra_env_kwargs"):
        train(tiny(), total_steps=32, out_dir=tmp_path / "x", extra_env_kwargs={"mode": "test"}, verbose=False)
    (tmp_path / "y").mkdir()
    train(tiny(eval_episodes=0), total_steps=32, out_dir=tmp_path / "y", progress=False, verbose=False)
    with pytest.raises(FileExistsError, match="resume"):
        train(tiny(), total_steps=32, out_dir=tmp_path / "y", verbose=False)


def test_export_policy_keeps_the_network_and_drops_optimizer_moments(tmp_path):
    from stable_baselines3 import PPO

    from vividex_envs.cli import main
    from vividex_envs.rl.evaluate import load_policy_metadata

    out = tmp_path / "run"
    train(tiny(eval_episodes=0), total_steps=64, out_dir=out, seed=1, progress=False, verbose=False)
    dest = tmp_path / "policies" / "relocate" / "builtin.zip"
    assert main(["export-policy", str(out / "last.zip"), "--out", str(dest)]) == 0
    assert dest.stat().st_size < 0.6 * (out / "last.zip").stat().st_size
    meta = json.loads(dest.with_suffix(".json").read_text())
    assert meta["env_id"] == "ViViDex-Relocate-v0" and meta["env_kwargs"]["action_mode"] == "residual"
    assert "data_dir" not in meta["env_kwargs"] and "mode" not in meta["env_kwargs"]
    assert load_policy_metadata(dest)["env_kwargs"]["grasp_squeeze"] == 1.0
    a, b = PPO.load(out / "last.zip", device="cpu"), PPO.load(dest, device="cpu")
    obs = np.random.default_rng(0).normal(size=(4, 346)).astype(np.float32)
    np.testing.assert_array_equal(a.predict(obs, deterministic=True)[0], b.predict(obs, deterministic=True)[0])
    assert main(["export-policy", str(tmp_path / "nothing.zip"), "--out", str(dest)]) == 2
    from vividex_envs.rl.export import export_policy

    with pytest.raises(FileNotFoundError, match="nothing.zip"):
        export_policy(tmp_path / "nothing.zip", dest)


def test_pour_run_records_and_evaluates_its_success_fraction(tmp_path):
    """A pour policy is evaluated in the pour env (its json names it), and the particle fraction
    reaches eval.csv and the evaluation table."""
    import csv

    from vividex_envs.rl.evaluate import evaluate, markdown_table

    out = tmp_path / "pour"
    train(tiny(), total_steps=64, out_dir=out, seed=2, env_id="ViViDex-Pour-v0", progress=False, verbose=False)
    rows = list(csv.DictReader((out / "eval.csv").open()))
    assert rows and "success" in rows[0] and 0.0 <= float(rows[-1]["success"]) <= 1.0
    res = evaluate(out / "last.zip", episodes=1)
    assert res["env_id"] == "ViViDex-Pour-v0" and res["task"] == "pour"
    assert res["episodes"][0]["length"] == 100  # pour's horizon, not relocate's 60
    assert "success (%)" in markdown_table(res)


def test_cli_fine_tune_flags_reach_train(tmp_path, capsys):
    from vividex_envs.cli import main

    # --log-std without --init-from is refused with the reason, before anything is written.
    assert main(["train-state", "--steps", "64", "--out", str(tmp_path / "a"), "--log-std", "-2"]) == 2
    assert "init_from" in capsys.readouterr().err and not (tmp_path / "a").exists()
    assert main(["train-state", "--steps", "64", "--out", str(tmp_path / "b"),
                 "--preset-overrides", '{"n_envs": 0}']) == 2
    assert "n_envs" in capsys.readouterr().err


_SIGTERM_RUN = """
import sys
from vividex_envs.rl.presets import get_preset
from vividex_envs.rl.train_state import train
p = get_preset("fast", n_envs=2, num_threads=1, n_steps=32, batch_size=32, n_epochs=1, eval_every=10**9,
               eval_episodes=1, checkpoint_every=10**9, curriculum_every=10**9, curriculum_episodes=1,
               normalization_steps=16)
print("started", flush=True)
train(p, total_steps=10**7, out_dir=sys.argv[1], seed=0, data_dir=None, progress=False, verbose=True)
"""


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_kill_stops_a_background_run_and_saves_last_zip(tmp_path, sig):
    """``kill`` (SIGTERM) and ``kill -INT`` on a run started the way a shell starts a background job
    (SIGINT ignored) stop it like Ctrl-C: last.zip and summary.json are written."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-c", _SIGTERM_RUN, str(out)], stdout=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    assert proc.stdout.readline().strip() == "started"
    deadline = time.time() + 120
    while not (out / "config.json").is_file() and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(3.0)  # inside model.learn
    proc.send_signal(getattr(signal, sig))
    rest, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0, rest
    assert "interrupted at step" in rest
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] and 0 < summary["num_timesteps"] < 10**7
    assert (out / "last.zip").is_file()


def test_an_interrupted_checkpoint_write_keeps_the_previous_checkpoint(tmp_path):
    """save_policy writes through a temporary file: a stop (KeyboardInterrupt from the SIGTERM /
    SIGINT handler) in the middle of model.save leaves the previous last.zip and its json whole."""
    from vividex_envs.rl.train_state import _RunState

    class Model:
        num_timesteps = 100

        def __init__(self, payload: bytes, fail: bool):
            self.payload, self.fail = payload, fail

        def save(self, path):
            with open(path, "wb") as f:
                f.write(self.payload[: len(self.payload) // 2])
                if self.fail:
                    raise KeyboardInterrupt
                f.write(self.payload[len(self.payload) // 2:])

    state = _RunState(tmp_path, stage=1, meta={"env_kwargs": {}})
    last = tmp_path / "last.zip"
    state.save_policy(Model(b"first checkpoint", fail=False), last)
    assert last.read_bytes() == b"first checkpoint"
    with pytest.raises(KeyboardInterrupt):
        state.save_policy(Model(b"second checkpoint", fail=True), last)
    assert last.read_bytes() == b"first checkpoint"
    assert json.loads(last.with_suffix(".json").read_text())["num_timesteps"] == 100
    assert sorted(p.name for p in tmp_path.iterdir()) == ["last.json", "last.zip"]
