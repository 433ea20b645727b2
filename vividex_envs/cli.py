"""``vividex``: command line of vividex-envs.

Subcommands::

    vividex train-state --preset fast --trajectory NAME --steps N --out DIR --seed S
                        [--data-dir D] [--object O] [--resume | --overwrite]
                        [--init-from ZIP [--log-std S]] [--preset-overrides JSON]
                        [--eval-every N] [--eval-episodes N] [--checkpoint-every N]
                        [--curriculum-every N] [--curriculum-episodes N] [--env-kwargs JSON]
                        [--no-progress] [--quiet]
    vividex evaluate POLICY|reference [--episodes 100] [--seed 0] [--data-dir D]
                        [--trajectory NAME] [--object O] [--preset P] [--env-kwargs JSON]
                        [--mode test|train] [--stage 0|1|2] [--stochastic] [--out FILE.md]
    vividex grasp-search --trajectory NAME --out FILE.json [--preset fast] [--env-kwargs JSON]
                        [--data-dir D] [--grid 5] [--seeds 6] [--refine 8] [--refine-seeds 30]
                        [--squeeze S ...]
    vividex retarget LABELS --object O --out OUT.npz [--robot adroit] [--grasp-index K]
                        [--camera-to-world FILE] [--hand-scale S] [--alpha A] [--data-dir D]
    vividex render POLICY|reference --out FILE.mp4|FILE.gif [--seed 0] [--data-dir D]
                        [--trajectory NAME] [--object O] [--camera front|left|right] [--size W H]
                        [--mode test|train] [--stage 0|1|2] [--env-kwargs JSON]
    vividex collect --policy PATH|reference [--policy ...] --episodes N --root DIR --repo-id ID
                        [--keep success|all] [--push-to-hub] ...          (LeRobot extra)
    vividex merge-datasets --root DIR --root DIR [--root ...] --out NEW        (LeRobot extra)
    vividex drop-sources --root DIR --out NEW --policy PATH [--policy ...]     (LeRobot extra)
    vividex train-visual --dataset DIR --policy vividex_dp3_cpu --steps N --out DIR  (LeRobot extra)

``vividex evaluate`` also takes a LeRobot checkpoint (a train-visual or lerobot-train output).

``python -m vividex_envs.cli ...`` is the same. ``--data-dir`` defaults to ``$VIVIDEX_DATA``, else
the built-in default env (no data needed).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Sequence

__all__ = ["main", "build_parser"]


def _positive_int(s: str) -> int:
    """A positive integer; ``1e6`` / ``2.5e5`` style accepted when the value is whole."""
    try:
        v = int(s)
    except ValueError:
        try:
            f = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a positive integer, got {s!r}") from None
        if not f.is_integer():
            raise argparse.ArgumentTypeError(f"expected a positive integer, got {s!r}") from None
        v = int(f)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {s!r}")
    return v


def _nonneg_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {s!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {s!r}")
    return v


def _json_dict(s: str) -> dict[str, Any]:
    try:
        v = json.loads(s)
    except json.JSONDecodeError as e:
        raise argparse.ArgumentTypeError(f"not valid JSON ({e.msg} at column {e.colno}): {s!r}") from None
    if not isinstance(v, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object like '{{\"sim\": {{\"substeps\": 5}}}}', got {s!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    from vividex_envs.rl.presets import PRESETS

    parser = argparse.ArgumentParser(prog="vividex", description="ViViDex environments: train and evaluate policies.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    t = sub.add_parser(
        "train-state", help="train a state policy with PPO",
        description="Train a ViViDex state policy with PPO (stable-baselines3). Writes config.json, eval.csv, "
                    "TensorBoard logs (DIR/tb), checkpoints, last.zip and best.zip into --out.",
    )
    t.add_argument("--preset", choices=sorted(PRESETS), default=None,
                   help="training recipe (default: fast; on --resume: the run's own)")
    t.add_argument("--trajectory", default=None,
                   help="sequence name in DATA/trajectories/ycb, or an npz path (default: the object's first sequence)")
    t.add_argument("--object", default=None, help="YCB object id or short name (default: from the trajectory)")
    t.add_argument("--env", default=None, choices=("ViViDex-Relocate-v0", "ViViDex-Pour-v0", "ViViDex-PlaceInside-v0"),
                   help="environment id (default: ViViDex-Relocate-v0; on --resume the run's)")
    t.add_argument("--steps", type=_positive_int, required=True, help="total env steps (over resumes)")
    t.add_argument("--out", required=True, help="run directory")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--data-dir", default=None, help="data directory (default: $VIVIDEX_DATA, else built-in)")
    g = t.add_mutually_exclusive_group()
    g.add_argument("--resume", action="store_true", help="continue OUT/last.zip up to --steps")
    g.add_argument("--overwrite", action="store_true", help="start again in an OUT that holds a run")
    t.add_argument("--init-from", default=None, metavar="ZIP",
                   help="fine-tune: start a new run from this policy (its env kwargs, stage and weights; "
                        "--env-kwargs merged over them)")
    t.add_argument("--preset-overrides", type=_json_dict, default=None, metavar="JSON",
                   help="preset fields to change for a new run or fine-tune, e.g. '{\"learning_rate\": 5e-5}'")
    t.add_argument("--log-std", type=float, default=None,
                   help="with --init-from: set the policy's log-std to this value (less exploration noise)")
    t.add_argument("--eval-every", type=_positive_int, default=None, help="env steps between evaluations")
    t.add_argument("--eval-episodes", type=_nonneg_int, default=None, help="episodes per evaluation (0: none)")
    t.add_argument("--checkpoint-every", type=_positive_int, default=None, help="env steps between checkpoints")
    t.add_argument("--curriculum-every", type=_positive_int, default=None, help="env steps between curriculum checks")
    t.add_argument("--curriculum-episodes", type=_positive_int, default=None, help="episodes per curriculum check")
    t.add_argument("--env-kwargs", type=_json_dict, default=None,
                   help="extra env kwargs as JSON, e.g. '{\"reward\": {\"gate_on_contact\": false}}'")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--quiet", action="store_true", help="no per-evaluation lines")

    e = sub.add_parser(
        "evaluate", help="evaluate a policy zip or the reference replay",
        description="Evaluate a PPO zip (or a run directory: its best.zip, else last.zip), or 'reference' "
                    "(replay of the episode's reference). Prints a markdown table (SR in %, errors in cm).",
    )
    e.add_argument("policy", help="policy .zip, run directory, or 'reference'")
    e.add_argument("--episodes", type=_positive_int, default=100)
    e.add_argument("--seed", type=int, default=0, help="episode k is reset with seed SEED + k")
    e.add_argument("--data-dir", default=None, help="data directory (default: $VIVIDEX_DATA, else the training one)")
    e.add_argument("--trajectory", default=None, help="evaluate on this sequence (name or npz path)")
    e.add_argument("--object", default=None, help="evaluate on this object")
    e.add_argument("--preset", choices=sorted(PRESETS), default=None,
                   help="take the env kwargs (action mode, sim) of a preset instead of the policy's json")
    e.add_argument("--env-kwargs", type=_json_dict, default=None,
                   help="env kwargs as JSON, instead of the policy's stored ones (merged over --preset)")
    e.add_argument("--override", type=_json_dict, default=None, metavar="JSON",
                   help="env kwargs as JSON merged over the policy's stored ones (e.g. '{\"tail_ease_steps\": 8}')")
    e.add_argument("--mode", choices=("test", "train"), default="test")
    e.add_argument("--stage", type=int, choices=(0, 1, 2), default=2)
    e.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    e.add_argument("--out", default=None, help="write FILE.md, FILE.csv (episodes) and FILE.json")
    e.add_argument("--sources", action="store_true",
                   help="LeRobot policy: evaluate on every sequence of its dataset, in the env kwargs each was "
                        "collected with (--episodes each; --out DIR gets one file per sequence and summary.md)")
    e.add_argument("--trajectories", nargs="+", default=None, metavar="SEQ",
                   help="LeRobot policy: evaluate on each of these sequences too (e.g. unseen objects), in the "
                        "first source's env kwargs or --env-kwargs")
    r = sub.add_parser(
        "render", help="record one episode (reference replay or a PPO checkpoint) as a video",
        description="Run one episode and write its RGB frames (rendered in Rust) to an .mp4 or .gif.",
    )
    r.add_argument("policy", help="policy .zip, run directory, or 'reference'")
    r.add_argument("--out", required=True, help="output .mp4 (needs imageio-ffmpeg) or .gif")
    r.add_argument("--seed", type=int, default=0, help="episode reset seed")
    r.add_argument("--data-dir", default=None, help="data directory (default: $VIVIDEX_DATA, else built-in)")
    r.add_argument("--trajectory", default=None, help="sequence name or npz path")
    r.add_argument("--object", default=None, help="object id or short name")
    r.add_argument("--camera", default=None, help="front, left, right (upstream cameras); default: a side view")
    r.add_argument("--size", type=_positive_int, nargs=2, default=(480, 480), metavar=("W", "H"))
    r.add_argument("--mode", choices=("test", "train"), default="test")
    r.add_argument("--stage", type=int, choices=(0, 1, 2), default=2)
    r.add_argument("--env-kwargs", type=_json_dict, default=None, help="extra env kwargs as JSON")
    _add_retarget_parser(sub)
    q = sub.add_parser(
        "grasp-search", help="find a palm offset under which the zero-residual replay lifts the object",
        description="Replay the reference (zero residual actions) under a grid of grasp_palm_offset values (the "
                    "palm moved along world x, y, z over the manipulation phase, within the policy's residual reach; "
                    "with hand 'allegro' the arm IK's palm targets, ramped in over the approach, within 8 cm) "
                    "and grasp_squeeze values; refine the best on more seeds. Writes FILE.json (its env_kwargs: "
                    "the keyword arguments to add to train-state's --env-kwargs) and FILE.md.",
    )
    q.add_argument("--trajectory", default=None, help="sequence name or npz path (default: the object's first)")
    q.add_argument("--object", default=None, help="YCB object id or short name")
    q.add_argument("--preset", choices=sorted(PRESETS), default="fast", help="env kwargs of this preset (default fast)")
    q.add_argument("--env-kwargs", type=_json_dict, default=None,
                   help="env kwargs merged over the preset's (the training recipe's: approach, servo, reward)")
    q.add_argument("--data-dir", default=None, help="data directory (default: $VIVIDEX_DATA, else built-in)")
    q.add_argument("--grid", type=_positive_int, default=5, help="offsets per axis (odd; default 5)")
    q.add_argument("--seeds", type=_positive_int, default=6, help="episodes per grid candidate")
    q.add_argument("--refine", type=_positive_int, default=8, help="grid candidates re-run on more seeds")
    q.add_argument("--refine-seeds", type=_positive_int, default=30, help="episodes per refined candidate")
    q.add_argument("--squeeze", type=float, nargs="+", default=None, metavar="RAD",
                   help="grasp_squeeze values to cross with the grid (default: the env kwargs' own)")
    q.add_argument("--out", required=True, help="output FILE.json (and FILE.md)")

    from vividex_envs.lerobot.cli import add_commands

    add_commands(sub, _positive_int, _nonneg_int, _json_dict)
    x = sub.add_parser(
        "export-policy", help="copy a trained state policy (zip + gym.make kwargs json) for policies/",
        description="Write DEST.zip (SB3 PPO, optimizer moments dropped) and DEST.json (gym.make keyword "
                    "arguments minus data_dir/mode, env id, preset, seed, steps, stage).",
    )
    x.add_argument("policy", help="policy .zip (with its .json sidecar) or run directory (its best.zip)")
    x.add_argument("--out", required=True, help="destination .zip, e.g. policies/relocate/<sequence>.zip")
    return parser


def _add_retarget_parser(sub: Any) -> None:
    r = sub.add_parser(
        "retarget", help="retarget DexYCB hand labels to a robot reference trajectory (Eq. 1)",
        description="Retarget a DexYCB demonstration (hand joint_3d + object pose_y) to a robot reference "
                    "trajectory npz (format of trajectories/ycb), loadable with gym.make(..., trajectory=OUT).",
    )
    r.add_argument("labels", help="DexYCB labels: a directory of labels_*.npz, or one npz with stacked "
                                  "joint_3d (T,21,3) and pose_y (T,3,4)|(T,N,3,4) [+ camera_to_world (4,4)]")
    r.add_argument("--object", required=True, help="YCB id or short name of the grasped object")
    r.add_argument("--out", required=True, help="output trajectory .npz")
    r.add_argument("--robot", default="adroit", help="robot name (adroit, ur5_allegro)")
    r.add_argument("--grasp-index", type=_nonneg_int, default=None, help="grasped object in pose_y (DexYCB ycb_grasp_ind)")
    r.add_argument("--camera-to-world", default=None,
                   help="(4,4) labels-to-world transform: .npy or whitespace text file (default: labels are world)")
    r.add_argument("--hand-scale", type=float, default=1.0, help="scale human keypoints about the wrist")
    r.add_argument("--alpha", type=float, default=4e-3, help="temporal weight of Eq. 1")
    r.add_argument("--data-dir", default=None, help="data directory (default: $VIVIDEX_DATA, else built-in)")


def _cmd_retarget(a: argparse.Namespace) -> int:
    from pathlib import Path

    import numpy as np

    from vividex_envs.retarget import load_dexycb_labels, retarget_dexycb

    lab = load_dexycb_labels(a.labels, grasp_index=a.grasp_index)
    cam = lab.get("camera_to_world")
    if a.camera_to_world is not None:
        f = Path(a.camera_to_world)
        if not f.is_file():
            raise FileNotFoundError(f"--camera-to-world: {str(f)!r} does not exist")
        cam = np.load(f) if f.suffix == ".npy" else np.loadtxt(f)
    res = retarget_dexycb(lab["joint_3d"], lab["pose_y"], a.object, robot=a.robot, out=a.out, camera_to_world=cam,
                          hand_scale=a.hand_scale, alpha=a.alpha, data_dir=a.data_dir)
    err = res["keypoint_error"] * 1e3
    print(f"{res['length']} frames of {res['object_name']} -> {a.robot}: keypoint error mean {err.mean():.2f} mm, "
          f"max {err.max():.2f} mm; pregrasp_step {res['pregrasp_step']} (first contact {res['first_contact']})")
    print(f"wrote {res['path']}")
    return 0


def _cmd_render(a: argparse.Namespace) -> int:
    from vividex_envs.render_video import record_episode

    res = record_episode(
        a.policy, a.out, seed=a.seed, data_dir=a.data_dir, env_kwargs=a.env_kwargs, trajectory=a.trajectory,
        object=a.object, mode=a.mode, stage=a.stage, camera=a.camera, size=tuple(a.size),
    )
    m = res["episode_metrics"]
    extra = f", final goal distance {m['final_goal_distance'] * 100:.1f} cm" if "final_goal_distance" in m else ""
    print(f"wrote {res['path']}: {res['frames']} frames at {res['fps']} fps{extra}")
    return 0


def _cmd_train(a: argparse.Namespace) -> int:
    from vividex_envs.rl.train_state import train

    summary = train(
        preset=a.preset or ("fast" if not a.resume else _stored_or_default(a.out)),
        total_steps=a.steps, out_dir=a.out, seed=a.seed, data_dir=a.data_dir, trajectory=a.trajectory,
        object=a.object, resume=a.resume, eval_every=a.eval_every, eval_episodes=a.eval_episodes,
        progress=not a.no_progress, extra_env_kwargs=a.env_kwargs, checkpoint_every=a.checkpoint_every,
        curriculum_every=a.curriculum_every, curriculum_episodes=a.curriculum_episodes,
        overwrite=a.overwrite, verbose=not a.quiet, env_id=a.env, init_from=a.init_from,
        preset_overrides=a.preset_overrides, log_std=a.log_std,
    )
    return 130 if summary.get("interrupted") else 0


def _cmd_grasp_search(a: argparse.Namespace) -> int:
    from vividex_envs.paths import resolve_data_dir
    from vividex_envs.rl.grasp_search import grasp_search, markdown_table, write_result
    from vividex_envs.rl.presets import get_preset

    kwargs = {**get_preset(a.preset).env_kwargs(), **(a.env_kwargs or {})}
    for key, value in (("trajectory", a.trajectory), ("object", a.object)):
        if value is not None:
            kwargs[key] = value
    res = grasp_search(kwargs, resolve_data_dir(a.data_dir), grid=a.grid, seeds=a.seeds, refine=a.refine,
                       refine_seeds=a.refine_seeds, squeezes=a.squeeze)
    path = write_result(res, a.out)
    print(markdown_table(res["refine"]))
    print(f"env kwargs to add: {json.dumps(res['env_kwargs'])} ({res['wall_s']:.0f} s; wrote {path})")
    return 0


def _stored_or_default(out: str) -> str:
    """The preset name of the run in ``out`` (for --resume without --preset), else "fast"."""
    from pathlib import Path

    cfg = Path(out).expanduser() / "config.json"
    if cfg.is_file():
        try:
            return json.loads(cfg.read_text())["preset"]["name"]
        except (KeyError, ValueError, TypeError):
            pass
    return "fast"


def _cmd_evaluate(a: argparse.Namespace) -> int:
    from vividex_envs.rl.evaluate import evaluate, markdown_table

    env_kwargs = None
    if a.preset is not None or a.env_kwargs is not None:
        env_kwargs = {}
        if a.preset is not None:
            from vividex_envs.rl.presets import get_preset

            env_kwargs.update(get_preset(a.preset).env_kwargs())
        env_kwargs.update(a.env_kwargs or {})
    from vividex_envs.lerobot.evaluate import is_lerobot_checkpoint

    if is_lerobot_checkpoint(a.policy):
        from vividex_envs.lerobot.cli import evaluate_command

        a.env_kwargs = env_kwargs
        if a.sources or a.trajectories:
            return _evaluate_suite(a)
        res = evaluate_command(a)
    elif a.sources or a.trajectories:
        raise ValueError(f"--sources / --trajectories evaluate a LeRobot checkpoint; {a.policy!r} is not one "
                         "(evaluate a PPO policy on another sequence with --trajectory)")
    else:
        res = evaluate(
            a.policy, episodes=a.episodes, seed=a.seed, data_dir=a.data_dir, env_kwargs=env_kwargs, mode=a.mode,
            stage=a.stage, deterministic=not a.stochastic, trajectory=a.trajectory, object=a.object, out=a.out,
            env_overrides=a.override,
        )
    print(markdown_table(res))
    t = res["timing"]
    print(
        f"\n{res['mean']['episodes']} episodes (seeds {a.seed}..{a.seed + a.episodes - 1}), mode {res['mode']}, "
        f"stage {res['stage']}, {'stochastic' if a.stochastic else 'deterministic'}; object {res['object']}, "
        f"reference {res['reference']}; {t['env_steps_per_s']:.0f} env steps/s"
    )
    if res.get("written"):
        print("wrote " + ", ".join(res["written"]))
    return 0


def _evaluate_suite(a: argparse.Namespace) -> int:
    from vividex_envs.lerobot.evaluate import evaluate_lerobot_suite, suite_cases, suite_markdown

    if a.trajectory is not None or a.object is not None:
        raise ValueError("--sources / --trajectories choose the sequences: drop --trajectory / --object")
    cases = suite_cases(a.policy, sources=a.sources, trajectories=a.trajectories, env_kwargs=a.env_kwargs)
    res = evaluate_lerobot_suite(a.policy, cases, episodes=a.episodes, seed=a.seed, data_dir=a.data_dir,
                                 mode=a.mode, stage=a.stage, out=a.out, env_overrides=a.override)
    print(suite_markdown(res))
    if res.get("written"):
        print("wrote " + ", ".join(res["written"]))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``vividex`` console script; returns the exit status."""
    parser = build_parser()
    a = parser.parse_args(argv)
    from vividex_envs import UnknownNameError, VividexDataError

    try:
        if a.command == "train-state":
            code = _cmd_train(a)
        elif a.command == "export-policy":
            from vividex_envs.rl.export import export_policy

            dest = export_policy(a.policy, a.out)
            print(f"wrote {dest} and {dest.with_suffix('.json')}")
            code = 0
        elif a.command == "retarget":
            code = _cmd_retarget(a)
        elif a.command == "grasp-search":
            code = _cmd_grasp_search(a)
        elif a.command == "render":
            code = _cmd_render(a)
        elif hasattr(a, "lerobot_func"):
            try:
                import lerobot  # noqa: F401
            except ImportError as err:
                from vividex_envs.lerobot.cli import lerobot_missing_message

                print(f"vividex {a.command}: error: {lerobot_missing_message(err)}", file=sys.stderr)
                return 2
            code = a.lerobot_func(a)
        else:
            code = _cmd_evaluate(a)
    except (FileNotFoundError, FileExistsError, ValueError, UnknownNameError, VividexDataError) as err:
        print(f"vividex {a.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"vividex {a.command}: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())
