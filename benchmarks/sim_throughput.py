#!/usr/bin/env python3
"""Simulator throughput: our rapier3d Simulator vs the MuJoCo peer on the same work, one core.

What is measured
----------------
1. **Open-loop replay** of the five Protocol #1 references, exactly the work the MuJoCo peer
   (``shared/tools/mujoco_peer.py``) does: start from ``qpos = robot_qpos[0]`` with zero velocity and
   the object at ``object_translation[0]`` / ``object_orientation[0]``; then for
   ``t = 1 .. T + 19`` (the reference plus 20 hold steps) set ``ctrl = robot_qpos[min(t, T-1)]``
   (through ``ctrl_for_qpos``) and advance one 25 ms control step. The timer wraps only the
   ``set_ctrl`` + ``step`` calls (the peer's timer wraps ctrl, gravity compensation and its 10
   ``mj_step``); diagnostics (lift, contacts) are read outside it, as in the peer. The figure is the
   mean wall time of one control step in a replay, median over ``--repeats`` replays. Our
   Simulator, our Simulator with the alternative setting and the peer are run interleaved, repeat
   by repeat, in this one process, pinned to one CPU (``--cpu``).
   The peer is imported in-process and its own ``scene_for`` / ``replay`` functions are used.
2. **Scripted contact-rich grasp-lift-hold-carry** (``vividex_envs.grasp_check.scripted_grasp``) on
   the mustard bottle and the tomato soup can: ~240-280 control steps (reach, squeeze, lift 10 cm,
   hold 2 s, carry 10 cm), holding the object in the closed hand from the squeeze on. Reported per control step two ways: the whole call (building the simulator and
   the Python script included) and the time inside ``Simulator.step`` only. The MuJoCo peer has no
   counterpart of this scenario.
3. **The same scripted grasp with the Allegro hand on the UR5** (``hand="allegro"``,
   ``grasp_check.scripted_grasp_allegro``, SAPIEN setting 5 ms x 10 per 50 ms control step) on the
   mustard bottle, tomato soup can and sugar box Allegro references, when the data has them. For
   information (no peer); not part of the ratio.

Settings: the headline numbers use the upstream physics (2.5 ms timestep x 10 substeps per 25 ms
control step). ``ALT 5ms x5`` rows use ``sim={"timestep": 0.005, "substeps": 5}`` (same 25 ms
control step, half the physics steps); they are not part of the ratio.

The last line is ``ratio_vs_mujoco: X``: MuJoCo mean ms per control step / ours (upstream setting);
above 1 means ours is faster. ``other load`` columns give the CPU (in cores) that other processes
used meanwhile: rows taken with it well above 0 are disturbed (the interleaving keeps the ratio
fairer than the absolute times).

Usage::

    python benchmarks/sim_throughput.py [--data DIR] [--repeats 7] [--cpu 0]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import _common as C

C.quiet_import_gymnasium_robotics()
import vividex_envs.grasp_check as grasp_check  # noqa: E402
from vividex_envs import _vividex  # noqa: E402

GRASP_SEQUENCES = C.SEQUENCES[:2]  # mustard bottle, tomato soup can
HOLD_STEPS = 20  # the peer's `hold`: control steps after the reference ends


def replay_ours(traj: dict, data_dir: str, sim_options: dict | None) -> tuple[float, dict]:
    """One open-loop replay in our Simulator: (mean ms per control step, physics summary)."""
    q = np.asarray(traj["robot_qpos"], dtype=np.float64)
    n_frames = len(q)
    sim = _vividex.Simulator(object=traj["object_name"], data_dir=data_dir, sim=sim_options)
    sim.set_object_pose(np.asarray(traj["object_translation"][0], dtype=np.float64),
                        np.asarray(traj["object_orientation"][0], dtype=np.float64))
    sim.set_qpos(q[0])
    z0 = sim.object_com()[2]
    elapsed, steps, max_lift, max_contacts = 0.0, 0, 0.0, 0
    for t in range(1, n_frames + HOLD_STEPS):
        t0 = time.perf_counter()
        sim.set_ctrl(sim.ctrl_for_qpos(q[min(t, n_frames - 1)]))
        sim.step(1)
        elapsed += time.perf_counter() - t0
        steps += 1
        max_lift = max(max_lift, sim.object_com()[2] - z0)
        max_contacts = max(max_contacts, sim.robot_object_contact_count())
    final_err = float(np.linalg.norm(sim.object_pose()[0] - np.asarray(traj["object_translation"][-1])))
    return elapsed / steps * 1e3, dict(lift=max_lift, contacts=max_contacts, final_err=final_err,
                                       finite=sim.is_finite(), steps=steps)


class _CountingSimulator:
    """Wraps ``_vividex.Simulator``: counts control steps and the time spent inside ``step``."""

    instances: list["_CountingSimulator"] = []

    def __init__(self, *args, **kwargs) -> None:
        self._sim = _vividex.Simulator(*args, **kwargs)
        self.steps = 0
        self.step_s = 0.0
        _CountingSimulator.instances.append(self)

    def step(self, n: int = 1) -> None:
        t0 = time.perf_counter()
        self._sim.step(n)
        self.step_s += time.perf_counter() - t0
        self.steps += n

    def __getattr__(self, name):
        return getattr(self._sim, name)


class _CountingModule:
    """Stands in for ``_vividex`` inside ``grasp_check`` so its Simulator can be counted."""

    Simulator = _CountingSimulator

    def __getattr__(self, name):
        return getattr(_vividex, name)


def grasp_ours(traj_path: str, data_dir: str, sim_options: dict | None,
               script=None) -> tuple[float, float, int, object]:
    """One scripted grasp: (ms per control step for the whole call, ms per step inside step(), steps, result)."""
    script = script or grasp_check.scripted_grasp
    original = grasp_check._vividex
    grasp_check._vividex = _CountingModule()
    _CountingSimulator.instances.clear()
    try:
        t0 = time.perf_counter()
        result = script(traj_path, data_dir, sim_options)
        wall = time.perf_counter() - t0
    finally:
        grasp_check._vividex = original
    (sim,) = _CountingSimulator.instances
    _CountingSimulator.instances.clear()
    return wall / sim.steps * 1e3, sim.step_s / sim.steps * 1e3, sim.steps, result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=C.default_data_dir(),
                    help="vividex-data directory (default: $VIVIDEX_DATA or ../shared/vividex-data)")
    ap.add_argument("--repeats", type=int, default=7, help="replays per sequence and setting (median taken)")
    ap.add_argument("--peer", default=C.default_peer_path(), help="path of mujoco_peer.py")
    ap.add_argument("--cpu", type=int, default=0, help="CPU to pin this process to (-1: no pinning)")
    a = ap.parse_args()
    if a.repeats < 1:
        ap.error("--repeats must be >= 1")

    pinned = C.pin_current_thread(a.cpu)
    print(f"# sim_throughput: {C.machine_info()}")
    print(f"# data {a.data}; repeats {a.repeats}; single thread, {pinned}")
    peer = C.MujocoPeer(a.peer, a.data)
    trajs = {s: _vividex.load_trajectory(C.trajectory_path(a.data, s)) for s in C.SEQUENCES}

    # Warm-up (page in meshes, build caches) - not timed.
    replay_ours(trajs[C.SEQUENCES[0]], a.data, None)
    peer.replay_ms(C.SEQUENCES[0])

    load = C.BackgroundLoad()
    rows = []
    for seq in C.SEQUENCES:
        ours, alt, mj, diag_ours = [], [], [], None
        load.start()
        for _ in range(a.repeats):  # interleaved so that drift of the shared VM hits all three alike
            ms, diag_ours = replay_ours(trajs[seq], a.data, None)
            ours.append(ms)
            alt.append(replay_ours(trajs[seq], a.data, C.ALT_SIM)[0])
            mj.append(peer.replay_ms(seq))
        rows.append(dict(seq=seq, steps=diag_ours["steps"], ours=statistics.median(ours),
                         alt=statistics.median(alt), mj=statistics.median(mj), diag=diag_ours,
                         peer_summary=peer.last_summary, other=load.stop()))
    peer.close()

    print()
    print("Open-loop replay, ms per 25 ms control step (median of repeats; lower is better)")
    hdr = (f"{'sequence':<24}{'steps':>6}{'ours 2.5ms x10':>16}{'MuJoCo 2.5ms x10':>18}{'MuJoCo/ours':>13}"
           f"{'ours ALT 5ms x5':>17}{'other load':>12}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{C.short_name(r['seq']):<24}{r['steps']:>6}{r['ours']:>16.3f}{r['mj']:>18.3f}"
              f"{r['mj'] / r['ours']:>13.2f}{r['alt']:>17.3f}{r['other']:>12.2f}")
    mean_ours = statistics.fmean(r["ours"] for r in rows)
    mean_mj = statistics.fmean(r["mj"] for r in rows)
    mean_alt = statistics.fmean(r["alt"] for r in rows)
    print("-" * len(hdr))
    print(f"{'mean':<24}{'':>6}{mean_ours:>16.3f}{mean_mj:>18.3f}{mean_mj / mean_ours:>13.2f}{mean_alt:>17.3f}")

    print()
    print("Open-loop replay physics, a sanity check (ours at the upstream setting; the peer's own summary line).")
    print("Contact counts differ in kind: ours = rapier solver contact points over all convex pieces,")
    print("the peer's = MuJoCo contacts (d.ncon entries) between hand and object geoms.")
    for r in rows:
        d = r["diag"]
        print(f"  {C.short_name(r['seq']):<22} ours: max lift {100 * d['lift']:.1f} cm, max hand-object contacts "
              f"{d['contacts']}, final object error {100 * d['final_err']:.1f} cm, finite {d['finite']}")
        print(f"  {'':<22} peer: {r['peer_summary'].split(': ', 1)[-1]}")

    print()
    print("Scripted grasp-lift-hold-carry (ours only), ms per 25 ms control step (median of repeats)")
    hdr = (f"{'object':<22}{'setting':<15}{'steps':>6}{'whole call':>12}{'in step()':>11}"
           f"{'lift cm':>9}{'held cm':>9}{'slip mm':>9}{'tips':>6}{'other load':>12}")
    print(hdr)
    print("-" * len(hdr))
    for seq in GRASP_SEQUENCES:
        for label, opts in (("2.5ms x10", None), ("ALT 5ms x5", C.ALT_SIM)):
            load.start()
            runs = [grasp_ours(C.trajectory_path(a.data, seq), a.data, opts) for _ in range(a.repeats)]
            whole = statistics.median(r[0] for r in runs)
            inside = statistics.median(r[1] for r in runs)
            steps, res = runs[-1][2], runs[-1][3]
            print(f"{C.short_name(seq):<22}{label:<15}{steps:>6}{whole:>12.3f}{inside:>11.3f}"
                  f"{100 * res.lift:>9.1f}{100 * res.held_lift:>9.1f}{1000 * res.slip:>9.1f}{res.contacts:>6}"
                  f"{load.stop():>12.2f}")

    allegro_dir = Path(a.data) / "trajectories" / "allegro"
    if allegro_dir.is_dir():
        print()
        print("Scripted grasp with the Allegro hand on the UR5 (hand='allegro', SAPIEN setting 5 ms x 10 = 50 ms")
        print("control step; grasp_check.scripted_grasp_allegro), ms per 50 ms control step and per 5 ms physics step")
        hdr = (f"{'object':<22}{'steps':>6}{'whole call':>12}{'in step()':>11}{'per 5ms':>9}"
               f"{'lift cm':>9}{'held cm':>9}{'slip mm':>9}{'tips':>6}{'other load':>12}")
        print(hdr)
        print("-" * len(hdr))
        for seq in C.SEQUENCES[:3]:
            load.start()
            path = str(allegro_dir / f"{seq}.npz")
            runs = [grasp_ours(path, a.data, None, grasp_check.scripted_grasp_allegro) for _ in range(a.repeats)]
            whole = statistics.median(r[0] for r in runs)
            inside = statistics.median(r[1] for r in runs)
            steps, res = runs[-1][2], runs[-1][3]
            print(f"{C.short_name(seq):<22}{steps:>6}{whole:>12.3f}{inside:>11.3f}{inside / 10:>9.3f}"
                  f"{100 * res.lift:>9.1f}{100 * res.held_lift:>9.1f}{1000 * res.slip:>9.1f}{res.contacts:>6}"
                  f"{load.stop():>12.2f}")

    print()
    print(f"ratio_vs_mujoco: {mean_mj / mean_ours:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
