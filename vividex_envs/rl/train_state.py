"""Train a ViViDex state policy with PPO (stable-baselines3) on the Rust-batched relocate env.

``train()`` writes into ``out_dir``::

    config.json            preset, env kwargs, seed, data dir, versions (+ one entry per resume)
    tb/PPO_1/              TensorBoard: SB3's rollout/train/time scalars, eval/*, curriculum/*,
                           rollout_metrics/* (SR10, E_o, ... of the training episodes)
    eval.csv               one row per evaluation: step, SR10, SR5, SR3, E_o, E_h, SR_o, SR_h, return, ...
    curriculum.csv         one row per curriculum check: step, stage, pre-grasp success, new stage
    checkpoints/ppo_<N>.zip (+ .json)   every checkpoint_every env steps
    last.zip, last.json    the latest policy; last.json holds its env kwargs, curriculum stage and step
    best.zip, best.json    the best evaluated policy (highest SR10, ties: highest SR3, then lowest E_o)
    summary.json           timings, final stage, best evaluation
    learning_curve.png     from eval.csv (only if matplotlib is installed)

Every ``<policy>.json`` carries the gym.make keyword arguments the policy was trained with (all but
data_dir / mode / stage), which ``vividex_envs.rl.evaluate.evaluate`` reads.

Evaluation: deterministic actions, ``mode="test"`` (fixed 60 steps), stage 2, episode k reset with
seed ``eval_seed + k``, so ``evaluate(<zip>, episodes=eval_episodes, seed=eval_seed)`` reproduces a
row of eval.csv. Curriculum: upstream's rule (stochastic episodes in train mode at the current stage;
stage += 1 when their mean pre-grasp success exceeds the threshold).

Example::

    from vividex_envs.rl.train_state import train
    train("fast", total_steps=1_000_000, out_dir="runs/soup", seed=0, data_dir="../shared/vividex-data",
          trajectory="ycb-005_tomato_soup_can-20200709-subject-01-20200709_142853")
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import platform
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from vividex_envs.rl.evaluate import ENV_TASKS, METRIC_KEYS, run_episodes, sidecar_path, summarize
from vividex_envs.rl.presets import Preset, get_preset, preset_from_dict

__all__ = ["train", "initial_action_mean", "make_model", "EVAL_COLUMNS"]

#: Columns of eval.csv.
EVAL_COLUMNS = ("step", *METRIC_KEYS, "success", "return", "stage", "pregrasp_success", "max_lift", "wall_s")
#: Env kwargs a user may set through ``extra_env_kwargs`` (data_dir / mode / stage are train's own).
#: The env ids train() accepts and the Rust task of each (the SB3 VecEnv is built from the task).
_ENV_KEYS = ("object", "trajectory", "action_mode", "residual_scale", "residual_finger_scale", "grasp_squeeze",
             "hand_init", "reward", "sim", "hand", "tail_ease_steps",
             "approach_open", "pregrasp_window", "arm_ik_max_step", "approach_slowdown", "fit_root_in_range",
             "object_servo", "grasp_palm_offset", "grasp_squeeze_at_lift", "grasp_carry_offset")
#: Seed base of the curriculum's stochastic episodes (apart from the evaluation seeds).
_CURRICULUM_SEED = 1_000_000


class LinearLR:
    """Linear learning-rate decay from ``start`` to ``end`` over the run (picklable for SB3 zips)."""

    def __init__(self, start: float, end: float) -> None:
        self.start, self.end = float(start), float(end)

    def __call__(self, progress_remaining: float) -> float:
        return self.end + (self.start - self.end) * progress_remaining

    def __repr__(self) -> str:
        return f"LinearLR({self.start}, {self.end})"


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    import vividex_envs

    return {
        "vividex_envs": vividex_envs.__version__,
        "vividex_build_profile": vividex_envs.build_profile,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "numpy": np.__version__,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
    }


def _normalise_trajectory(trajectory: str | os.PathLike | None) -> str | None:
    """A sequence name stays a name; a path to an existing file becomes absolute (run from anywhere)."""
    if trajectory is None:
        return None
    t = os.fspath(trajectory)
    p = Path(t).expanduser()
    if p.is_file():
        return str(p.resolve())
    return t


@contextlib.contextmanager
def stop_signals_interrupt():
    """While training, SIGTERM and SIGINT raise KeyboardInterrupt, so ``kill <pid>`` stops a run as
    Ctrl-C does (last.zip saved). A shell starts its background jobs with SIGINT ignored, which
    Python keeps: without this, ``kill -INT`` on a ``nohup ... &`` run does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, frame):
        raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")

    old = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    for s in old:
        signal.signal(s, stop)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def initial_action_mean(data_dir: str | os.PathLike | None, sim: dict[str, Any] | None = None,
                        hand: str = "adroit") -> np.ndarray:
    """Upstream warm start: the normalised action of qpos = 0, +0.2 on index 1 and 6..29, clipped to +-1.

    Normalised action of a control target c of actuator i: (c - mid_i) / half_range_i (the inverse
    of the absolute action mapping). ``hand="allegro"`` (twist actions): zero palm twist and the
    normalised finger action of the open hand (finger joints 0 clipped into their limits); the
    spec gives no [SP] warm start.
    """
    from vividex_envs import _vividex
    from vividex_envs.envs.relocate import env_kwargs

    if hand == "allegro":
        kw = env_kwargs(None, None, data_dir, "train", None, None, None, None, sim, hand="allegro")
        sim_ = _vividex.Simulator(data_dir=kw["data_dir"], hand="allegro")
        lo, hi = np.asarray(sim_.joint_ranges, dtype=np.float64).T
        a = np.zeros(len(lo))
        a[6:] = (np.clip(0.0, lo[6:], hi[6:]) - (lo[6:] + hi[6:]) / 2) / ((hi[6:] - lo[6:]) / 2)
        return np.clip(a, -1.0, 1.0)

    kw = env_kwargs(None, None, data_dir, "train", None, "absolute", None, None, sim)
    sim_ = _vividex.Simulator(data_dir=kw["data_dir"], gym_adroit_xml=kw["gym_adroit_xml"], sim=sim)
    lo, hi = np.asarray(sim_.ctrl_ranges, dtype=np.float64).T
    ctrl0 = np.asarray(sim_.ctrl_for_qpos(np.zeros(len(lo))), dtype=np.float64)
    a = (ctrl0 - (lo + hi) / 2) / ((hi - lo) / 2)
    a[1] += 0.2
    a[6:] += 0.2
    return np.clip(a, -1.0, 1.0)


def make_model(preset: Preset, venv, seed: int, tensorboard_log: str | None, data_dir: str | None, device: str = "cpu",
               hand: str = "adroit"):
    """A fresh SB3 PPO for ``preset`` on ``venv``, with the preset's action-mean initialisation."""
    import torch as th
    from stable_baselines3 import PPO

    lr: Any = preset.learning_rate
    if preset.lr_schedule == "linear":
        lr = LinearLR(preset.learning_rate, preset.learning_rate * preset.lr_final_fraction)
    policy_kwargs = dict(
        net_arch=dict(pi=list(preset.net_arch_pi), vf=list(preset.net_arch_vf)),
        activation_fn={"tanh": th.nn.Tanh, "relu": th.nn.ReLU}[preset.activation],
        ortho_init=preset.ortho_init,
        log_std_init=preset.log_std_init,
        optimizer_kwargs=dict(eps=preset.adam_eps),
    )
    if preset.normalize_observations:
        from vividex_envs.rl.normalize import ObservationNormalizer

        policy_kwargs["features_extractor_class"] = ObservationNormalizer
    model = PPO(
        "MlpPolicy", venv, learning_rate=lr, n_steps=preset.n_steps, batch_size=preset.batch_size,
        n_epochs=preset.n_epochs, gamma=preset.gamma, gae_lambda=preset.gae_lambda,
        clip_range=preset.clip_range, target_kl=preset.target_kl, ent_coef=preset.ent_coef, vf_coef=preset.vf_coef,
        max_grad_norm=preset.max_grad_norm, policy_kwargs=policy_kwargs, tensorboard_log=tensorboard_log,
        verbose=0, seed=seed, device=device,
    )
    net = model.policy.action_net
    with th.no_grad():
        if preset.action_init == "zero":
            net.weight.zero_()
            net.bias.zero_()
        else:
            bias = initial_action_mean(data_dir, preset.sim, hand)
            net.bias.copy_(th.as_tensor(bias, dtype=net.bias.dtype))
    if preset.normalize_observations:
        from vividex_envs.rl.normalize import install_statistics, observation_statistics

        mean, std = observation_statistics(model, venv, preset.normalization_steps)
        install_statistics(model, mean, std)
    return model


class _RunState:
    """What the callbacks share: curriculum stage, best evaluation, time spent outside sampling."""

    def __init__(self, out: Path, stage: int, meta: dict[str, Any]) -> None:
        self.out = out
        self.stage = stage
        self.meta = meta  # written into every <policy>.json
        self.best: dict[str, Any] | None = None
        self.overhead_s = 0.0  # eval / curriculum / checkpoint time spent inside rollouts
        self.sample_s = 0.0
        self.sample_steps = 0
        self.train_s = 0.0
        self.last_eval_step = -1
        self.evals = 0

    def save_policy(self, model, path: Path, extra: dict[str, Any] | None = None) -> None:
        """Writes ``path`` and its json atomically (temporary file, then rename): a stop or a
        kill during the write leaves the previous file whole."""
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.stem}.partial.zip")
        try:
            model.save(str(tmp))
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        side = {**self.meta, "stage": self.stage, "num_timesteps": int(model.num_timesteps), **(extra or {})}
        side_path = sidecar_path(path)
        side_tmp = side_path.with_name(f".{side_path.name}.partial")
        side_tmp.write_text(json.dumps(side, indent=2, default=str) + "\n")
        os.replace(side_tmp, side_path)


def _callbacks(state: _RunState, *, env_kwargs: dict[str, Any], data_dir: str | None, eval_every: int,
               env_id: str = "ViViDex-Relocate-v0",
               eval_episodes: int, eval_seed: int, curriculum: dict[str, Any], checkpoint_every: int,
               verbose: bool, policy_warmup_steps: int = 0):
    """The callbacks of a run, in the order they act on the same step: eval, curriculum, checkpoint
    (and, with ``policy_warmup_steps``, the value-only warm-up before them)."""
    import gymnasium as gym
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    import vividex_envs  # noqa: F401

    # Pour and place inside score themselves by info["success"] (particle / volume fraction).
    task_has_success = ENV_TASKS[env_id] != "relocate"

    def say(msg: str) -> None:
        if verbose:
            print(msg, flush=True)

    class _Periodic(BaseCallback):
        """Fires when the step count crosses a multiple of ``every``, checked at rollout starts (the
        policy has then been updated on every step counted) and at the end of training."""

        every = 1

        def _on_training_start(self) -> None:
            self._next = (self.model.num_timesteps // self.every + 1) * self.every

        def _on_step(self) -> bool:
            return True

        def _check(self) -> None:
            n = self.model.num_timesteps
            if n >= self._next:
                self._next = (n // self.every + 1) * self.every
                t0 = time.perf_counter()
                self.fire()
                state.overhead_s += time.perf_counter() - t0

        def _on_rollout_start(self) -> None:
            self._check()

        def _on_training_end(self) -> None:
            self._check()

        def fire(self) -> None:
            raise NotImplementedError

    class RolloutMetricsCallback(BaseCallback):
        """Means of the training episodes' metrics per rollout (rollout_metrics/*), stage, timings."""

        def _on_rollout_start(self) -> None:
            self._acc: dict[str, list[float]] = {}
            self._t0 = time.perf_counter()
            self._o0 = state.overhead_s
            self._n0 = self.model.num_timesteps
            if getattr(self, "_train_t0", None) is not None:
                state.train_s += self._t0 - self._train_t0

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", ()):
                m = info.get("episode_metrics")
                if m:
                    for k, v in m.items():
                        self._acc.setdefault(k, []).append(float(v))
            return True

        def _on_rollout_end(self) -> None:
            now = time.perf_counter()
            dt = now - self._t0 - (state.overhead_s - self._o0)
            n = self.model.num_timesteps - self._n0
            state.sample_s += dt
            state.sample_steps += n
            self._train_t0 = now
            for k, v in self._acc.items():
                self.logger.record(f"rollout_metrics/{k}", float(np.mean(v)))
            self.logger.record("curriculum/stage", state.stage)
            if dt > 0:
                self.logger.record("time/env_steps_per_s", n / dt)

        def _on_training_end(self) -> None:
            if getattr(self, "_train_t0", None) is not None:
                state.train_s += time.perf_counter() - self._train_t0
                self._train_t0 = None

    class EvalCallback(_Periodic):
        """Deterministic evaluation (test mode, stage 2) -> eval.csv, TensorBoard eval/*, best.zip."""

        every = eval_every

        def _on_training_start(self) -> None:
            super()._on_training_start()
            self._env = None

        def fire(self) -> None:
            if eval_episodes <= 0:
                return
            if self._env is None:
                self._env = gym.make(env_id, **env_kwargs, data_dir=data_dir, mode="test", stage=2)
            t0 = time.perf_counter()
            rows = run_episodes(self._env, self.model, [eval_seed + k for k in range(eval_episodes)], deterministic=True)
            m = summarize(rows)
            step = int(self.model.num_timesteps)
            row = {"step": step, **{k: m.get(k, float("nan")) for k in METRIC_KEYS},
                   "success": m.get("success", float("nan")), "return": m["return"],
                   "stage": state.stage, "pregrasp_success": m.get("pregrasp_success", float("nan")),
                   "max_lift": m.get("max_lift", float("nan")), "wall_s": time.perf_counter() - t0}
            path = state.out / "eval.csv"
            new = not path.exists()
            columns = EVAL_COLUMNS
            if not new:  # a run started by an older version keeps its own header
                with path.open(newline="") as f:
                    columns = tuple(next(csv.reader(f), EVAL_COLUMNS))
            with path.open("a", newline="") as f:
                w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
                if new:
                    w.writeheader()
                w.writerow(row)
            for k in (*METRIC_KEYS, "success", "return", "pregrasp_success", "max_lift"):
                self.logger.record(f"eval/{k}", row[k])
            self.logger.dump(step)
            state.last_eval_step = step
            state.evals += 1
            # Relocate: SR10, then SR3 (the two target metrics), then E_o. Pour / place inside: the
            # task's own success fraction first.
            def rank(r: dict) -> tuple:
                succ = r.get("success", float("nan"))
                return ((succ if succ == succ else 0.0) if task_has_success else 0.0, r["SR10"], r["SR3"], -r["E_o"])

            improved = state.best is None or rank(row) > rank(state.best)
            if improved:
                state.best = row
                state.save_policy(self.model, state.out / "best.zip", {"eval": row})
            say(
                f"[eval] step {step:>9d}  SR10 {100 * row['SR10']:5.1f}%  SR5 {100 * row['SR5']:5.1f}%  "
                f"SR3 {100 * row['SR3']:5.1f}%  E_o {100 * row['E_o']:.2f} cm  E_h {100 * row['E_h']:.2f} cm  "
                + (f"success {100 * row['success']:5.1f}%  " if task_has_success else "")
                + f"return {row['return']:.1f}  ({eval_episodes} ep, {row['wall_s']:.1f} s)"
                + ("  -> best.zip" if improved else "")
            )

        def _on_training_end(self) -> None:
            # Always end on an evaluated policy (for best.zip and the learning curve).
            if eval_episodes > 0 and state.last_eval_step != self.model.num_timesteps:
                t0 = time.perf_counter()
                self.fire()
                state.overhead_s += time.perf_counter() - t0
                self._next = (self.model.num_timesteps // self.every + 1) * self.every
            if self._env is not None:
                self._env.close()

    class CurriculumCallback(_Periodic):
        """Upstream curriculum: stage += 1 when stochastic pre-grasp success > threshold."""

        every = curriculum["every"]

        def _on_training_start(self) -> None:
            super()._on_training_start()
            self._env = None
            self._checks = 0

        def fire(self) -> None:
            if state.stage >= 2:
                return
            if self._env is None:
                self._env = gym.make(env_id, **env_kwargs, data_dir=data_dir, mode="train",
                                     stage=state.stage)
            self._env.unwrapped.set_stage(state.stage)
            n = curriculum["episodes"]
            step = int(self.model.num_timesteps)
            base = _CURRICULUM_SEED + (step // self.every) * n
            rows = run_episodes(self._env, self.model, [base + k for k in range(n)], deterministic=False)
            success = float(np.mean([r.get("pregrasp_success", 0.0) for r in rows]))
            old = state.stage
            if success > curriculum["threshold"]:
                state.stage = old + 1
                self.training_env.set_stage(state.stage)
            path = state.out / "curriculum.csv"
            new = not path.exists()
            with path.open("a", newline="") as f:
                w = csv.writer(f)
                if new:
                    w.writerow(["step", "stage", "pregrasp_success", "new_stage"])
                w.writerow([step, old, success, state.stage])
            self.logger.record("curriculum/pregrasp_success", success)
            self.logger.record("curriculum/stage", state.stage)
            self.logger.dump(step)
            say(f"[curriculum] step {step:>9d}  pre-grasp success {100 * success:5.1f}% "
                f"({n} ep)  stage {old}" + (f" -> {state.stage}" if state.stage != old else ""))

        def _on_training_end(self) -> None:
            super()._on_training_end()
            if self._env is not None:
                self._env.close()

    class CheckpointCallback(_Periodic):
        """checkpoints/ppo_<N>.zip and last.zip (+ json) every checkpoint_every steps."""

        every = checkpoint_every

        def fire(self) -> None:
            n = int(self.model.num_timesteps)
            state.save_policy(self.model, state.out / "checkpoints" / f"ppo_{n}.zip")
            state.save_policy(self.model, state.out / "last.zip")
            say(f"[checkpoint] step {n:>9d}  checkpoints/ppo_{n}.zip, last.zip")

    class PolicyWarmupCallback(BaseCallback):
        """Value-only updates while the run is within its first ``policy_warmup_steps`` env steps:
        at each rollout's end (just before the update on it) the policy net, the action net and the
        log-std stop or resume taking gradients (Adam skips parameters without one), so the critic
        fits the start policy's returns before the actor moves."""

        def _actor_parameters(self):
            pol = self.model.policy
            return [*pol.mlp_extractor.policy_net.parameters(), *pol.action_net.parameters(), pol.log_std]

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            frozen = self.model.num_timesteps <= policy_warmup_steps
            was = getattr(self, "_frozen", False)
            for p in self._actor_parameters():
                p.requires_grad_(not frozen)
            self.logger.record("train/policy_frozen", float(frozen))
            if was and not frozen:
                say(f"[warmup] step {self.model.num_timesteps:>9d}  value warm-up done: the policy trains from here")
            self._frozen = frozen

        def _on_training_end(self) -> None:
            for p in self._actor_parameters():
                p.requires_grad_(True)

    warmup = [PolicyWarmupCallback()] if policy_warmup_steps > 0 else []
    return CallbackList([RolloutMetricsCallback(), *warmup, EvalCallback(), CurriculumCallback(), CheckpointCallback()])


def _first(*values):
    return next(v for v in values if v is not None)


def _progress_available() -> bool:
    try:
        import rich  # noqa: F401
        import tqdm  # noqa: F401
    except ImportError:
        return False
    return True


def _truncate_csv(path: Path, max_step: int) -> None:
    """Drop rows past ``max_step`` (evaluated after last.zip was saved, before an interruption)."""
    if not path.exists():
        return
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return
    keep = [rows[0]] + [r for r in rows[1:] if r and int(float(r[0])) <= max_step]
    if len(keep) != len(rows):
        with path.open("w", newline="") as f:
            csv.writer(f).writerows(keep)


def plot_learning_curve(eval_csv: str | os.PathLike, png: str | os.PathLike) -> Path | None:
    """SR10 / SR5 / SR3 and E_o against env steps from eval.csv; None if matplotlib is missing."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    with Path(eval_csv).open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return None
    step = np.array([float(r["step"]) for r in rows])
    fig, ax = plt.subplots(figsize=(7, 4))
    for k in ("SR10", "SR5", "SR3"):
        ax.plot(step, [100 * float(r[k]) for r in rows], marker="o", label=k)
    ax.set_xlabel("env steps")
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(-2, 102)
    ax2 = ax.twinx()
    ax2.plot(step, [100 * float(r["E_o"]) for r in rows], "k--", marker="x", label="E_o")
    ax2.set_ylabel("E_o (cm)")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper left")
    ax.set_title("deterministic evaluation (test mode, stage 2)")
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return Path(png)


def train(
    preset: str | Preset = "fast",
    total_steps: int = 1_000_000,
    out_dir: str | os.PathLike = "runs/ppo",
    seed: int = 0,
    data_dir: str | os.PathLike | None = None,
    trajectory: str | os.PathLike | None = None,
    object: str | None = None,
    resume: bool = False,
    eval_every: int | None = None,
    eval_episodes: int | None = None,
    progress: bool = True,
    extra_env_kwargs: dict[str, Any] | None = None,
    *,
    checkpoint_every: int | None = None,
    curriculum_every: int | None = None,
    curriculum_episodes: int | None = None,
    eval_seed: int = 0,
    overwrite: bool = False,
    device: str = "cpu",
    verbose: bool = True,
    env_id: str | None = None,
    init_from: str | os.PathLike | None = None,
    preset_overrides: dict[str, Any] | None = None,
    log_std: float | None = None,
) -> dict[str, Any]:
    """Train (or resume) a PPO state policy; returns the run summary (also in summary.json).

    Args:
        preset: ``"fast"``, ``"upstream"`` or a Preset. On resume the run's stored preset is used;
            a Preset / name that differs from it is an error.
        total_steps: env steps to train to, counted over resumes (a resume trains the difference).
        out_dir: run directory (see the module docstring for its contents).
        seed: seeds PPO (torch, numpy) and the training envs (env i gets seed + i). On resume the
            run's seed is used (offset by the step count, so the continuation sees new episodes).
        data_dir: data directory; None = ``$VIVIDEX_DATA``, else the built-in default env.
        trajectory: sequence name in ``<data_dir>/trajectories/ycb`` or an npz path; None = the
            object's first Protocol #1 sequence (with data) or the built-in reference.
        object: YCB object id or short name; None = from the trajectory.
        resume: continue ``out_dir/last.zip`` (timestep count, curriculum stage, eval history);
            starts fresh if there is no last.zip.
        eval_every, eval_episodes: deterministic evaluation period / episodes (None = on resume the
            run's, else the preset's; eval_episodes 0 disables evaluation).
        progress: show SB3's tqdm/rich progress bar (if both are installed).
        extra_env_kwargs: further env kwargs (``reward``, ``sim``, ``residual_scale``, ...),
            overriding the preset's.
        checkpoint_every, curriculum_every, curriculum_episodes: override the preset's (or, on
            resume, the run's).
        eval_seed: evaluation episode k is reset with seed ``eval_seed + k``.
        overwrite: allow starting a fresh run in a directory that already holds one.
        device: torch device (``"cpu"``).
        verbose: print evaluation / curriculum / checkpoint lines.
        env_id: ``ViViDex-Relocate-v0`` (default), ``ViViDex-Pour-v0`` or ``ViViDex-PlaceInside-v0``;
            on resume the run's (stored in config.json; a different one is an error).
        init_from: fine-tune: a new run whose network (and observation normaliser, log-std) start
            from this policy zip (or run directory), in the env of its ``.json`` sidecar with
            ``extra_env_kwargs`` merged over it, at its curriculum stage. The step count starts at 0.
            Not with ``resume``.
        preset_overrides: preset fields to change for a new run or fine-tune (e.g.
            ``{"learning_rate": 5e-5}``); stored in config.json, so a resume keeps them. Not with
            ``resume``.
        log_std: fine-tune only: set every action dimension's log-std to this value after loading
            ``init_from`` (which otherwise keeps the policy's learned log-std). Lower exploration
            noise for a precision fine-tune.

    Raises:
        FileExistsError: ``out_dir`` holds a run and neither resume nor overwrite was given.
        ValueError: bad arguments, or resume arguments contradicting the stored run.
    """
    from vividex_envs.paths import resolve_data_dir

    out = Path(out_dir).expanduser()
    if env_id is not None and env_id not in ENV_TASKS:
        raise ValueError(f"env_id must be one of {sorted(ENV_TASKS)}, got {env_id!r}")
    total_steps = int(total_steps)
    if total_steps <= 0:
        raise ValueError(f"total_steps must be positive, got {total_steps}")
    extra = dict(extra_env_kwargs or {})
    bad = sorted(set(extra) - set(_ENV_KEYS))
    if bad:
        raise ValueError(f"extra_env_kwargs: unknown or reserved key(s) {bad}; allowed: {list(_ENV_KEYS)}")
    last = out / "last.zip"
    init_meta: dict[str, Any] | None = None
    if init_from is not None:
        if resume:
            raise ValueError("init_from starts a new run: it cannot be combined with resume")
        from vividex_envs.rl.evaluate import _resolve_policy_path, _strip, load_policy_metadata

        init_from = _resolve_policy_path(init_from)
        init_meta = load_policy_metadata(init_from)
    if log_std is not None:
        if init_from is None:
            raise ValueError("log_std sets a fine-tune's log-std: it needs init_from (a new run uses the "
                             "preset's log_std_init, e.g. preset_overrides={'log_std_init': -1.6})")
        log_std = float(log_std)
        if not -5.0 <= log_std <= 1.0:
            raise ValueError(f"log_std must lie in [-5, 1], got {log_std}")
    overrides = dict(preset_overrides or {})
    if overrides and resume:
        raise ValueError("preset_overrides: a resumed run keeps its stored preset; start a fine-tune "
                         "(init_from) to change it")
    resuming = bool(resume) and last.is_file()
    if resume and not resuming and verbose:
        print(f"[resume] no {last}: starting a new run", flush=True)
    if not resuming and last.is_file() and not overwrite:
        raise FileExistsError(f"{str(out)!r} already holds a run (last.zip): pass resume=True (--resume) "
                              f"to continue it or overwrite=True (--overwrite) to start again")

    config_path = out / "config.json"
    if resuming:
        config = json.loads(config_path.read_text())
        p = preset_from_dict(config["preset"])
        if isinstance(preset, Preset) and preset != p:
            raise ValueError("resume: the given Preset differs from the run's stored preset")
        if isinstance(preset, str) and preset != p.name:
            raise ValueError(f"resume: the run was trained with preset {p.name!r}, not {preset!r}")
        env_kw = dict(config["env_kwargs"])
        stored_env = config.get("env_id", "ViViDex-Relocate-v0")
        if env_id is not None and env_id != stored_env:
            raise ValueError(f"resume: the run trained {stored_env!r}, not {env_id!r}")
        env_id = stored_env
        for key, given in (("trajectory", _normalise_trajectory(trajectory)), ("object", object)):
            if given is not None and given != env_kw.get(key):
                raise ValueError(f"resume: the run used {key} {env_kw.get(key)!r}, not {given!r}")
        for key, v in extra.items():
            if env_kw.get(key) != v:
                raise ValueError(f"resume: the run used {key} {env_kw.get(key)!r}, not {v!r}")
        seed = int(config["seed"])
        data = resolve_data_dir(data_dir) if data_dir is not None else (
            resolve_data_dir(config["data_dir"]) if config.get("data_dir") else resolve_data_dir(None))
        side = json.loads(sidecar_path(last).read_text()) if sidecar_path(last).is_file() else {}
        stage = int(side.get("stage", 0))
        eval_seed = int(config.get("eval_seed", eval_seed))
        done = int(side.get("num_timesteps", 0))
        if done >= total_steps:
            if verbose:
                print(f"[train] {out} is already at step {done} >= {total_steps}: nothing to train", flush=True)
            summary_path = out / "summary.json"
            return json.loads(summary_path.read_text()) if summary_path.is_file() else {
                "out_dir": str(out), "num_timesteps": done, "stage": stage, "steps_this_session": 0}
    elif init_meta is not None:
        p = get_preset(preset, **overrides)
        env_kw = {**_strip(init_meta.get("env_kwargs", {})), **extra}
        for key, given in (("trajectory", _normalise_trajectory(trajectory)), ("object", object)):
            if given is not None:
                env_kw[key] = given
        data = resolve_data_dir(data_dir)
        stage = int(init_meta.get("stage", 0))
        config = {}
        stored_env = str(init_meta.get("env_id") or "ViViDex-Relocate-v0")
        if env_id is not None and env_id != stored_env:
            raise ValueError(f"init_from: the policy was trained on {stored_env!r}, not {env_id!r}")
        env_id = stored_env
    else:
        p = get_preset(preset, **overrides)
        env_kw = {**p.env_kwargs(), "object": object, "trajectory": _normalise_trajectory(trajectory), **extra}
        if "trajectory" in extra:
            env_kw["trajectory"] = _normalise_trajectory(extra["trajectory"])
        if env_kw.get("hand") == "allegro" and "action_mode" not in extra:
            # The presets' Adroit modes on the arm robot: absolute -> the upstream [SP] twist,
            # residual -> relative (the same thing: reference + bounded offset).
            env_kw["action_mode"] = {"absolute": "twist", "residual": "relative"}.get(env_kw["action_mode"],
                                                                                     env_kw["action_mode"])
        data = resolve_data_dir(data_dir)
        stage = 0
        config = {}
        env_id = env_id or "ViViDex-Relocate-v0"
    # Periods: the argument, else (on resume) the run's stored value, else the preset's.
    cur = config.get("curriculum", {})
    eval_every = int(_first(eval_every, config.get("eval_every"), p.eval_every))
    eval_episodes = int(_first(eval_episodes, config.get("eval_episodes"), p.eval_episodes))
    checkpoint_every = int(_first(checkpoint_every, config.get("checkpoint_every"), p.checkpoint_every))
    curriculum = {
        "every": int(_first(curriculum_every, cur.get("every"), p.curriculum_every)),
        "episodes": int(_first(curriculum_episodes, cur.get("episodes"), p.curriculum_episodes)),
        "threshold": p.curriculum_threshold,
    }
    for name, v in (("eval_every", eval_every), ("checkpoint_every", checkpoint_every),
                    ("curriculum_every", curriculum["every"]), ("curriculum_episodes", curriculum["episodes"])):
        if v <= 0:
            raise ValueError(f"{name} must be positive, got {v}")
    if eval_episodes < 0:
        raise ValueError(f"eval_episodes must be >= 0, got {eval_episodes}")

    import torch

    torch_threads_before = torch.get_num_threads()
    torch.set_num_threads(max(1, int(p.torch_threads)))  # see Preset.torch_threads
    try:
        return _train(p, resuming, config, config_path, env_kw, data, stage, seed, total_steps, out, last,
                      eval_every, eval_episodes, eval_seed, checkpoint_every, curriculum, progress, device, verbose,
                      env_id, init_from=init_from, init_meta=init_meta, log_std=log_std)
    finally:
        torch.set_num_threads(torch_threads_before)


def _train(p, resuming, config, config_path, env_kw, data, stage, seed, total_steps, out, last,
           eval_every, eval_episodes, eval_seed, checkpoint_every, curriculum, progress, device, verbose,
           env_id="ViViDex-Relocate-v0", init_from=None, init_meta=None, log_std=None):
    from vividex_envs.vector import make_sb3_vec_env

    data_s = None if data is None else str(data)
    # Build the env first: a bad trajectory / object / data dir fails here, before anything is written.
    venv = make_sb3_vec_env(p.n_envs, seed=seed, num_threads=p.num_threads, data_dir=data, mode="train",
                            stage=stage, task=ENV_TASKS[env_id], **env_kw)
    out.mkdir(parents=True, exist_ok=True)
    tb = str(out / "tb")
    if resuming:
        from stable_baselines3 import PPO

        model = PPO.load(str(last), env=venv, device=device, tensorboard_log=tb)
        start = int(model.num_timesteps)
        # New seeds for the continuation (torch, numpy, envs): a resume does not replay the start.
        model.set_random_seed(seed + start)
        _truncate_csv(out / "eval.csv", start)
        _truncate_csv(out / "curriculum.csv", start)
        config.setdefault("resumes", []).append(
            {"from_step": start, "total_steps": total_steps, "stage": stage, "time": time.strftime("%Y-%m-%d %H:%M:%S"),
             "data_dir": data_s, "versions": _versions()})
        config.update(total_steps=total_steps, eval_every=eval_every, eval_episodes=eval_episodes,
                      checkpoint_every=checkpoint_every, curriculum=curriculum)
    else:
        for stale in ("eval.csv", "curriculum.csv", "best.zip", "best.json", "summary.json", "learning_curve.png"):
            (out / stale).unlink(missing_ok=True)
        model = make_model(p, venv, seed, tb, data_s, device, hand=env_kw.get("hand", "adroit"))
        if init_from is not None:
            try:
                model.set_parameters(str(init_from), exact_match=False, device=device)
            except (RuntimeError, ValueError, KeyError) as e:
                raise ValueError(f"init_from {str(init_from)!r} does not fit this env / preset: {e}") from e
            if log_std is not None:
                import torch

                with torch.no_grad():
                    model.policy.log_std.fill_(log_std)
        start = 0
        config = {
            "preset": p.to_dict(),
            "env_id": env_id,
            "env_kwargs": env_kw,
            "data_dir": data_s,
            "seed": seed,
            "total_steps": total_steps,
            "eval_every": eval_every,
            "eval_episodes": eval_episodes,
            "eval_seed": eval_seed,
            "checkpoint_every": checkpoint_every,
            "curriculum": curriculum,
            "device": device,
            "command": sys.argv,
            **({} if init_from is None else {"init_from": {"policy": str(init_from),
                                                          "num_timesteps": (init_meta or {}).get("num_timesteps"),
                                                          "stage": (init_meta or {}).get("stage"),
                                                          **({} if log_std is None else {"log_std": log_std})}}),
            "time": time.strftime("%Y-%m-%d %H:%M:%S"),
            "versions": _versions(),
        }
    config_path.write_text(json.dumps(config, indent=2, default=str) + "\n")

    meta = {"format": "vividex-policy/1", "env_id": env_id, "env_kwargs": env_kw, "preset": p.name, "seed": seed, "data_dir": data_s}
    if config.get("init_from"):
        meta["init_from"] = config["init_from"]  # a fine-tune: its steps come on top of these
    state = _RunState(out, stage, meta)
    best_json = out / "best.json"
    if resuming and best_json.is_file():
        state.best = json.loads(best_json.read_text()).get("eval")
    callbacks = _callbacks(state, env_id=env_id, env_kwargs=env_kw, data_dir=data_s, eval_every=eval_every,
                           eval_episodes=eval_episodes, eval_seed=eval_seed, curriculum=curriculum,
                           checkpoint_every=checkpoint_every, verbose=verbose,
                           policy_warmup_steps=p.policy_warmup_steps)
    remaining = total_steps - start
    if verbose:
        print(
            f"[train] preset {p.name}, {p.n_envs} envs x {p.n_steps} steps, object "
            f"{env_kw.get('object') or 'from trajectory'}, trajectory {env_kw.get('trajectory') or 'default'}, "
            f"data {data_s or 'built-in'}, stage {stage}, steps {start} -> {total_steps} -> {out}",
            flush=True,
        )
    interrupted = False
    t0 = time.perf_counter()
    if remaining > 0:
        try:
            with stop_signals_interrupt():
                model.learn(total_timesteps=remaining, callback=callbacks, reset_num_timesteps=not resuming,
                            tb_log_name="PPO", progress_bar=bool(progress) and _progress_available())
        except KeyboardInterrupt:
            interrupted = True
            if verbose:
                print(f"\n[train] interrupted at step {model.num_timesteps}: saving last.zip", flush=True)
    elif verbose:
        print(f"[train] already at step {start} >= {total_steps}: nothing to train", flush=True)
    wall = time.perf_counter() - t0
    state.save_policy(model, last)
    png = plot_learning_curve(out / "eval.csv", out / "learning_curve.png") if (out / "eval.csv").exists() else None
    steps_done = int(model.num_timesteps) - start
    summary = {
        "out_dir": str(out),
        "preset": p.name,
        "num_timesteps": int(model.num_timesteps),
        "steps_this_session": steps_done,
        "stage": state.stage,
        "interrupted": interrupted,
        "best_eval": state.best,
        "wall_s": wall,
        "steps_per_s": steps_done / wall if wall > 0 else None,
        "sampling_steps_per_s": state.sample_steps / state.sample_s if state.sample_s > 0 else None,
        "sampling_s": state.sample_s,
        "update_s": state.train_s,
        "eval_curriculum_checkpoint_s": state.overhead_s,
        "learning_curve": None if png is None else str(png),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    if verbose:
        sps = summary["sampling_steps_per_s"]
        print(
            f"[train] {steps_done} steps in {wall:.1f} s ({summary['steps_per_s'] or 0:.0f} steps/s overall; "
            f"sampling {sps or 0:.0f} env steps/s, updates {state.train_s:.1f} s, eval/ckpt "
            f"{state.overhead_s:.1f} s); stage {state.stage}; last.zip"
            + (f", best.zip (SR10 {100 * state.best['SR10']:.1f}%)" if state.best else ""),
            flush=True,
        )
    venv.close()
    return summary
