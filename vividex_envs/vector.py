"""Vectorised environments stepped in Rust: a Gymnasium ``VectorEnv`` and an SB3 ``VecEnv``.

Both wrap ``_vividex.BatchEnv``: all envs step in one call into Rust, in parallel on a rayon pool,
with the GIL released. Env ``i`` seeded with ``seed + i`` reproduces a single env reset with that
seed, step for step.
"""

from __future__ import annotations

import os
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from vividex_envs import _vividex
from vividex_envs.envs.relocate import env_kwargs, observation_space_for, with_common_task_options

_METRIC_KEYS = ("SR10", "SR5", "SR3", "E_o", "E_h", "SR_o", "SR_h", "max_lift")


def make_batch(num_envs: int, seed: int = 0, num_threads: int = 0, **kwargs) -> "_vividex.BatchEnv":
    """A Rust ``BatchEnv`` from ``gym.make``-style keyword arguments."""
    kw = env_kwargs(
        kwargs.pop("object", None), kwargs.pop("trajectory", None), kwargs.pop("data_dir", None),
        kwargs.pop("mode", "train"), kwargs.pop("stage", None), kwargs.pop("action_mode", None),
        kwargs.pop("residual_scale", None), kwargs.pop("reward", None), kwargs.pop("sim", None),
        kwargs.pop("residual_finger_scale", None), kwargs.pop("grasp_squeeze", 0.0),
        kwargs.pop("hand_init", "zero"),
        task=kwargs.pop("task", "relocate"), task_options=_task_options(kwargs),
        hand=kwargs.pop("hand", "adroit"),
    )
    kwargs.pop("render_mode", None)
    kwargs.pop("render_camera", None)
    kwargs.pop("render_size", None)
    vision = {"obs_mode": kwargs.pop("obs_mode", "state"), "point_cloud": kwargs.pop("point_cloud", None)}
    if kwargs:
        raise TypeError(f"unexpected arguments: {sorted(kwargs)}")
    return _vividex.BatchEnv(num_envs, **kw, seed=seed, num_threads=num_threads, **vision)


def _rows_where(done: np.ndarray, obs: Any) -> Any:
    """Rows of `obs` (array or dict of arrays) for finished envs, NaN elsewhere."""
    if isinstance(obs, dict):
        return {k: _rows_where(done, v) for k, v in obs.items()}
    mask = done.reshape((-1,) + (1,) * (obs.ndim - 1))
    return np.where(mask, obs, np.nan).astype(np.float32)


def _row(obs: Any, i: int) -> Any:
    return {k: v[i] for k, v in obs.items()} if isinstance(obs, dict) else obs[i]


def _task_options(kwargs: dict[str, Any]) -> dict[str, Any] | None:
    """Pops the task options (pour: ``particle_count``, ``particle_radius``; all: ``tail_ease_steps``,
    ``approach_open``, ``pregrasp_window``, ``arm_ik_max_step``, ``approach_slowdown``,
    ``fit_root_in_range``, ``object_servo``, ``grasp_palm_offset``, ``grasp_squeeze_at_lift``, ``grasp_carry_offset``) from ``kwargs``."""
    opts = {k: kwargs.pop(k) for k in ("particle_count", "particle_radius") if k in kwargs}
    return with_common_task_options(opts or None, kwargs.pop("tail_ease_steps", 0), kwargs.pop("approach_open", 0.0),
                                    kwargs.pop("pregrasp_window", 0), kwargs.pop("arm_ik_max_step", 0.0),
                                    kwargs.pop("approach_slowdown", 1.0), kwargs.pop("fit_root_in_range", False),
                                    kwargs.pop("object_servo", None), kwargs.pop("grasp_palm_offset", None),
                                    kwargs.pop("grasp_squeeze_at_lift", False), kwargs.pop("grasp_carry_offset", None))


class RelocateVectorEnv(VectorEnv):
    """``gym.make_vec("ViViDex-Relocate-v0", num_envs=N)``: N relocate envs batched in Rust.

    Autoreset is same-step (``AutoresetMode.SAME_STEP``): a finished env is reset inside ``step``;
    its last observation is in ``infos["final_obs"]`` and its episode metrics in
    ``infos["episode_metrics"]`` (arrays, NaN for envs that did not finish).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}
    #: The Rust task (subclasses: ``"pour"``, ``"place_inside"``).
    TASK = "relocate"

    def __init__(self, num_envs: int = 1, num_threads: int = 0, **kwargs) -> None:
        self._kwargs = dict(kwargs)
        self._batch = make_batch(num_envs, seed=0, num_threads=num_threads, task=self.TASK, **kwargs)
        self.num_envs = num_envs
        self.single_action_space = spaces.Box(-1.0, 1.0, (self._batch.action_size,), np.float32)
        self.single_observation_space = observation_space_for(self._batch)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.render_mode = None

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None):
        if options and "stage" in options:
            self._batch.set_stage(int(options["stage"]))
        if seed is None:
            seeds = None
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = [int(s) for s in seed]
        return self._batch.reset(seeds), {}

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64)
        obs, rew, term, trunc, final_obs, infos = self._batch.step(a)
        done = term | trunc
        infos = dict(infos)
        if done.any():
            infos["final_obs"] = _rows_where(done, final_obs)
            infos["episode_metrics"] = {k: infos[k] for k in _METRIC_KEYS}
            infos["episode_metrics"]["success"] = np.where(done, infos["success"], np.nan)
        for k in _METRIC_KEYS:
            infos.pop(k, None)
        return obs, rew, term, trunc, infos

    def set_stage(self, stage: int) -> None:
        self._batch.set_stage(stage)

    def close_extras(self, **kwargs) -> None:
        pass


def make_sb3_vec_env(num_envs: int, seed: int = 0, num_threads: int = 0, **kwargs):
    """An SB3 ``VecEnv`` over the Rust batch (import of SB3 deferred to here)."""
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    class RustVecEnv(VecEnv):
        """SB3 VecEnv whose envs step together in Rust. Infos carry ``terminal_observation``,
        ``TimeLimit.truncated`` and, at episode ends, ``episode_metrics`` and ``is_success`` (SR10)."""

        def __init__(self) -> None:
            self._batch = make_batch(num_envs, seed=seed, num_threads=num_threads, **kwargs)
            obs_space = observation_space_for(self._batch)
            act_space = spaces.Box(-1.0, 1.0, (self._batch.action_size,), np.float32)
            super().__init__(num_envs, obs_space, act_space)
            # After the base class, which resets its own seed list.
            self._seed = seed
            self._seeds: list[int] | None = [seed + i for i in range(num_envs)]
            self._actions = None
            self._ep_return = np.zeros(num_envs)
            self._ep_len = np.zeros(num_envs, dtype=np.int64)

        def reset(self):
            obs = self._batch.reset(self._seeds)
            self._seeds = None
            self._ep_return[:] = 0
            self._ep_len[:] = 0
            return obs

        def seed(self, seed: int | None = None):
            if seed is not None:
                self._seeds = [seed + i for i in range(self.num_envs)]
            return [None] * self.num_envs

        def step_async(self, actions):
            self._actions = np.asarray(actions, dtype=np.float64)

        def step_wait(self):
            obs, rew, term, trunc, final_obs, infos = self._batch.step(self._actions)
            self._ep_return += rew
            self._ep_len += 1
            done = term | trunc
            out = [{} for _ in range(self.num_envs)]
            for i in np.flatnonzero(done):
                info = out[i]
                info["terminal_observation"] = _row(final_obs, i)
                info["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                metrics = {k: float(infos[k][i]) for k in _METRIC_KEYS}
                metrics["success"] = float(infos["success"][i])
                info["episode_metrics"] = metrics
                # Relocate: SR10; pour / place inside: half the particles / the volume inside.
                info["is_success"] = bool(metrics["success"] >= 0.5)
                info["episode"] = {"r": float(self._ep_return[i]), "l": int(self._ep_len[i])}
                self._ep_return[i] = 0
                self._ep_len[i] = 0
            return obs, rew.astype(np.float32), done, out

        def set_stage(self, stage: int) -> None:
            self._batch.set_stage(stage)

        def close(self):
            pass

        def get_attr(self, attr_name, indices=None):
            return [getattr(self, attr_name, None) for _ in self._idx(indices)]

        def set_attr(self, attr_name, value, indices=None):
            setattr(self, attr_name, value)

        def env_method(self, method_name, *args, indices=None, **kw):
            return [getattr(self, method_name)(*args, **kw) for _ in self._idx(indices)]

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False for _ in self._idx(indices)]

        def _idx(self, indices):
            if indices is None:
                return range(self.num_envs)
            if isinstance(indices, int):
                return [indices]
            return indices

    return RustVecEnv()


__all__ = ["RelocateVectorEnv", "make_batch", "make_sb3_vec_env", "os"]
