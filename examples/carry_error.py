"""Where the zero-residual replay of a UR5 + Allegro teacher's env leaves the object: per seed the
object's displacement from the reference a few steps after the grasp, and its final error to the
goal, both in the episode's frame (turned back by the episode's yaw); then the mean final error of
the episodes that end with the object held up, and the ``grasp_carry_offset`` that would take it
back (the current carry offset, else ``grasp_palm_offset``, minus that error). Fingertips that push
the object before it rises leave such a constant error, which the reference's carry keeps
(docs/allegro.md, "Session 35").

    python examples/carry_error.py policies/allegro/relocate/protocol2/<teacher>.json \\
        --seeds 12 --data ../shared/vividex-data [--override '{"grasp_carry_offset": [0, 0.06, 0.02]}']
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np

import vividex_envs  # noqa: F401  (registers the envs)

#: Height (m) above its start at the episode's end that counts an object as held (not dropped).
LIFTED = 0.05


def _yaw(quat_wxyz: np.ndarray) -> float:
    w, _, _, z = quat_wxyz
    return 2.0 * float(np.arctan2(z, w))  # the augmentation turns about world z only


def _unturn(v: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(-yaw), np.sin(-yaw)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy_json", help="a teacher's json (its env kwargs are replayed)")
    ap.add_argument("--override", default="{}", help="env kwargs as JSON merged over the teacher's")
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--seed", type=int, default=500_000, help="first seed")
    ap.add_argument("--after-grasp", type=int, default=2, help="steps after the pre-grasp at which the push is read")
    ap.add_argument("--data", required=True, help="data directory (../shared/vividex-data)")
    args = ap.parse_args()
    with open(args.policy_json) as f:
        kwargs = json.load(f)["env_kwargs"]
    kwargs.update(json.loads(args.override))
    if kwargs.get("hand") != "allegro":
        raise SystemExit(f"{args.policy_json}: grasp_carry_offset takes the UR5 + Allegro only, got hand {kwargs.get('hand')!r}")
    make = lambda stage: gym.make("ViViDex-Relocate-v0", **kwargs, data_dir=args.data, mode="test",  # noqa: E731
                                  stage=stage).unwrapped
    env, env0 = make(2), make(0)
    print("| seed | yaw (deg) | push after the grasp (cm) | final error (cm) | held at the end | SR10 | SR3 |")
    print("|---|---|---|---|---|---|---|")
    errors = []
    for seed in range(args.seed, args.seed + args.seeds):
        env.reset(seed=seed)
        env0.reset(seed=seed)
        ref = env.episode_reference()
        yaw = _yaw(ref["object_quat"][0]) - _yaw(env0.episode_reference()["object_quat"][0])
        p = int(ref["pregrasp_steps"])
        push = np.full(3, np.nan)
        z0 = None
        for t in range(env.horizon):
            _, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape))
            pos = np.asarray(info["object_pos"], dtype=float)
            z0 = pos[2] if z0 is None else z0
            if t == p + args.after_grasp:
                push = _unturn(pos - ref["object_pos"][0], yaw)
            if terminated or truncated:
                break
        final = _unturn(pos - np.asarray(ref["goal"]), yaw)
        m = env.metrics()
        lifted = pos[2] - z0 >= LIFTED
        if lifted:
            errors.append(final)
        cm = lambda v: ", ".join(f"{100 * x:.1f}" for x in v)  # noqa: E731
        print(f"| {seed} | {np.degrees(yaw):.1f} | {cm(push)} | {cm(final)} | {'yes' if lifted else 'no'} "
              f"| {m['SR10']:.0f} | {m['SR3']:.0f} |")
    if not errors:
        print("no episode ends with the object held: no carry offset to suggest")
        return
    mean = np.mean(errors, axis=0)
    grasp = np.asarray(kwargs.get("grasp_palm_offset") or [0.0, 0.0, 0.0], dtype=float)
    carry = np.asarray(kwargs.get("grasp_carry_offset") or grasp, dtype=float) - mean
    print(f"\nmean final error of the {len(errors)} episodes that end holding the object (episode frame, cm): "
          + ", ".join(f"{100 * x:.1f}" for x in mean))
    print("suggested grasp_carry_offset (m): " + json.dumps([round(float(x), 3) for x in carry]))


if __name__ == "__main__":
    main()
