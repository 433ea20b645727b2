"""Which test episodes ask the Adroit root to slide past its range, and what that costs SR10 / SR3.

Stage 2 rotates each reference by a yaw of up to 15 deg about the object and carries its tail to a
goal with x in [-0.3, 0.1] m (spec section 1). The forearm's root slides (ARTx = world -x, range
+-0.25 m) then have to cover both the rotation (the forearm base sits 0.7 m from the object) and
the carry; for some episodes the reference's ARTx leaves the range and the hand can reach the goal
only by turning the root hinges. This script resets the policy's env for the seeds of an
evaluation (no stepping), flags the episodes whose reference root leaves its range, and splits the
evaluation's per-episode CSV (from ``vividex evaluate ... --out``) by that flag and by how far past
the range the reference goes.

    python examples/reach_probe.py policies/relocate/<seq>.zip docs/eval_<name>.csv [more CSVs] [another .zip and its CSVs ...] --data ../shared/vividex-data [--hinges]

Each policy is followed by its evaluations' CSVs; all their episodes are pooled in the tables.

``--hinges`` asks whether those goals are reachable at all: it resets the env with
``fit_root_in_range`` (the six root joints of every frame past the range re-solved with the slides
in range) and prints how close the palm and fingertips get to where the unclipped reference puts
them, at the worst frame.
"""

from __future__ import annotations

import argparse

import numpy as np


def policy_test_env(policy: str, data: str | None, **override):
    """The env a policy was trained on (its ``.json`` sidecar), in test mode at its stage, with the
    env kwargs ``override``."""
    import gymnasium as gym

    import vividex_envs  # noqa: F401 (registers the envs)
    from vividex_envs.rl.evaluate import load_policy_metadata

    meta = load_policy_metadata(policy)
    kw = {k: v for k, v in {**meta["env_kwargs"], **override}.items() if v is not None}
    env = gym.make(meta.get("env_id", "ViViDex-Relocate-v0"), data_dir=data, mode="test", **kw)
    env.unwrapped.set_stage(int(meta.get("stage", 2)))
    return env


def print_split(dist: np.ndarray, rows: list[tuple[str, np.ndarray]]) -> None:
    """A markdown table of SR10 / SR5 / SR3 and the mean final distance per named episode mask."""
    print("| episodes | count | SR10 | SR5 | SR3 | mean final distance (cm) |")
    print("|---|---|---|---|---|---|")
    for name, m in rows:
        if m.sum() == 0:
            continue
        x = dist[m]
        print(f"| {name} | {m.sum()} | {(x < 0.10).mean():.2f} | {(x < 0.05).mean():.2f} | {(x < 0.03).mean():.2f} "
              f"| {100 * x.mean():.2f} |")


def reference_root_qpos(policy: str, data: str | None, seeds: list[int]) -> list[np.ndarray]:
    """Per seed, the episode reference's joint targets (T, dof) in the policy's test env (resets only),
    as augmented: a policy trained with ``fit_root_in_range`` gets the reference before the refit, so
    that its episodes split by the same overshoot as the others'."""
    env = policy_test_env(policy, data, fit_root_in_range=False)
    out = []
    for s in seeds:
        env.reset(seed=s)
        out.append(np.asarray(env.unwrapped.episode_reference()["qpos"]))
    env.close()
    return out


def reference_root_overshoot(refs: list[np.ndarray], data: str | None) -> np.ndarray:
    """Per reference, how far (m) its root slides go past their range (<= 0: inside), per axis."""
    from vividex_envs._vividex import robot_info

    # The root slides' ranges from the model (ARTx +-0.25, ARTy +-0.2, ARTz [-0.3, 0.5] m).
    info = robot_info("adroit", data_dir=data)
    limits = dict(zip(info["joint_names"], info["joint_limits"]))
    lo, hi = (np.array([limits[j][k] for j in ("ARTx", "ARTy", "ARTz")]) for k in (0, 1))
    return np.asarray([np.maximum(q[:, :3].max(0) - hi, lo - q[:, :3].min(0)) for q in refs])


def root_fit_error(policy: str, data: str | None, seeds: list[int]) -> list[float]:
    """Per seed, how close (m, mean over the palm and five fingertips, worst frame) the env's
    ``fit_root_in_range`` refit puts the hand to the unclipped reference (0 inside the range)."""
    env = policy_test_env(policy, data, fit_root_in_range=True)
    out = []
    for s in seeds:
        env.reset(seed=s)
        out.append(float(env.unwrapped.episode_reference()["root_fit_error"]))
    env.close()
    return out


def policy_and_evaluation(doc: str, hinges: bool = False):
    """Command line of the probes: (args with inputs, data [, hinges]; the evaluations' rows, pooled,
    with a ``policy`` column: the policy .zip each CSV follows on the command line)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("inputs", nargs="+", metavar="POLICY_OR_CSV",
                    help="a policy .zip, then the per-episode CSV(s) of its `vividex evaluate --out`; more policies, "
                         "each followed by its CSVs, may follow (all pooled)")
    ap.add_argument("--data", default=None, help="data directory (default: $VIVIDEX_DATA)")
    if hinges:
        ap.add_argument("--hinges", action="store_true",
                        help="also re-solve the root joints (slides in range, the env's fit_root_in_range) and print "
                             "how close that puts the hand to the unclipped reference, per band")
    a = ap.parse_args()
    import pandas as pd

    frames, policy = [], None
    for x in a.inputs:
        if x.endswith(".zip"):
            policy = x
        elif policy is None:
            ap.error(f"{x!r} comes before any policy .zip")
        else:
            frames.append(pd.read_csv(x).assign(policy=policy))
    if not frames:
        ap.error("give a policy .zip followed by at least one evaluation CSV")
    return a, pd.concat(frames, ignore_index=True)


def per_policy(d, fn) -> list:
    """``fn(policy, seeds)`` (a list, one item per seed) for each policy's rows of ``d``; the items in
    the order of the rows."""
    out: list = [None] * len(d)
    for policy in dict.fromkeys(d["policy"]):
        rows = np.flatnonzero((d["policy"] == policy).to_numpy())
        for i, item in zip(rows, fn(policy, [int(s) for s in d["seed"].iloc[rows]])):
            out[i] = item
    return out


def main() -> None:
    a, d = policy_and_evaluation(__doc__, hinges=True)
    refs = per_policy(d, lambda policy, seeds: reference_root_qpos(policy, a.data, seeds))
    over = reference_root_overshoot(refs, a.data)
    outside = (over > 0).any(axis=1)
    by = over.max(axis=1)  # how far past its range the reference takes the root, largest axis
    bands = [("under 5 cm", outside & (by < 0.05)), ("5-10 cm", (by >= 0.05) & (by < 0.10)), ("10 cm or more", by >= 0.10)]
    dist = d["final_goal_distance"].to_numpy()
    print_split(dist, [("reference root inside its range", ~outside), ("reference root outside its range", outside),
                       *[(f"... by {name}", m) for name, m in bands], ("all", np.ones_like(outside))])
    print(f"\nlargest overshoot per axis (x, y, z), m: {np.round(over.max(0), 3).tolist()}")
    if a.hinges:
        err = np.asarray(per_policy(d, lambda policy, seeds: root_fit_error(policy, a.data, seeds)))
        print("\nroot re-solved with the slides in range (fit_root_in_range): hand error to the unclipped reference "
              "(cm, worst frame), against the policy's final distance (cm)")
        print("| reference past the range by | count | re-solved error, mean / max | policy's final distance, mean |")
        print("|---|---|---|---|")
        for name, m in bands:
            if m.sum():
                print(f"| {name} | {m.sum()} | {100 * err[m].mean():.1f} / {100 * err[m].max():.1f} "
                      f"| {100 * dist[m].mean():.1f} |")


if __name__ == "__main__":
    main()
