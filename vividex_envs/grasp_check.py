"""Scripted grasp credibility check: pre-grasp pose from a real reference, close, lift, hold, carry.

Used by the test suite and by ``benchmarks/sim_throughput.py`` (contact-rich part).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vividex_envs import _vividex

#: Root joints: ARTx = world -x, ARTy = world +z, ARTz = world +y (forearm frame).
ARTX, ARTY, ARTZ = 0, 1, 2
#: Joints driven past the reference grasp to squeeze, with the closing direction.
SQUEEZE_JOINTS = {"FFJ2": 1.0, "MFJ2": 1.0, "RFJ2": 1.0, "LFJ2": 1.0, "THJ3": 1.0, "THJ0": -1.0}


@dataclass
class GraspResult:
    object_id: str
    lift: float  # object rise after the lift (m)
    held_lift: float  # object rise at the end of the carry (m)
    slip: float  # max change of the object position in the palm frame after the lift (m)
    penetration: float  # deepest hand-object penetration seen (m)
    contacts: int  # fingertip contacts at the end
    finite: bool


def _palm_frame(sim, p):
    pos, q = sim.body_pose("palm")
    w, x, y, z = q
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])
    return r.T @ (p - pos)


def scripted_grasp(traj_path: str, data_dir: str, sim_options: dict | None = None,
                   squeeze: float = 1.0, lift: float = 0.10, hold_s: float = 2.0,
                   carry: float = 0.10, slowdown: int = 3) -> GraspResult:
    """Scripted grasp on a real reference, all through the servos (no teleporting after the start).

    1. The hand is placed at the reference's pre-grasp frame (no contact yet), the object at its pose.
    2. The servos follow the reference, ``slowdown`` times slower than recorded (so the root servos
       keep up), to the frame where the reference object starts to rise (the grasp).
    3. The proximal finger flexions (``*J2``) and the thumb (THJ3 +, THJ0 -) squeeze ``squeeze`` rad
       past the reference grasp (clipped to the control range, as a policy can command), then the hand lifts until the object is ``lift`` above its start
       (the root servo sags under the load, so the command is raised until the object gets there),
       holds ``hold_s`` seconds and carries ``carry`` m sideways along world x in 1 s.

    Slip is the largest displacement of the object COM in the palm frame from the end of the lift on.
    """
    t = _vividex.load_trajectory(traj_path)
    sim = _vividex.Simulator(object=t["object_name"], data_dir=data_dir, sim=sim_options)
    q = np.asarray(t["robot_qpos"], dtype=np.float64)
    p = int(t["pregrasp_step"])
    z_ref = np.asarray(t["object_translation"])[:, 2]
    grasp = int(np.argmax(z_ref > z_ref[p] + 0.01)) or len(q) - 1
    sim.set_object_pose(np.asarray(t["object_translation"][p]), np.asarray(t["object_orientation"][p]))
    sim.set_qpos(q[p])
    sim.set_ctrl(sim.ctrl_for_qpos(q[p]))
    sim.step(2)
    z0 = sim.object_com()[2]
    pen = 0.0
    for f in range(p + 1, grasp + 1):
        for k in range(slowdown):
            a = (k + 1) / slowdown
            sim.set_ctrl(sim.ctrl_for_qpos((1 - a) * q[f - 1] + a * q[f]))
            sim.step(1)
            pen = max(pen, sim.max_penetration())
    names = sim.joint_names
    base = q[grasp].copy()
    for joint, sign in SQUEEZE_JOINTS.items():
        base[names.index(joint)] += sign * squeeze
    for _ in range(10):
        sim.set_ctrl(sim.ctrl_for_qpos(base))
        sim.step(1)
        pen = max(pen, sim.max_penetration())
    # Lift: raise the world-z servo target 2.5 mm per step until the object is `lift` up (max 2 s).
    top = base.copy()
    for _ in range(80):
        if sim.object_com()[2] - z0 >= lift:
            break
        top[ARTY] += 0.0025
        sim.set_ctrl(sim.ctrl_for_qpos(top))
        sim.step(1)
        pen = max(pen, sim.max_penetration())
    lifted = sim.object_com()[2] - z0
    ref_local = _palm_frame(sim, sim.object_com())
    slip = 0.0
    for _ in range(int(round(hold_s / 0.025))):
        sim.step(1)
        slip = max(slip, float(np.linalg.norm(_palm_frame(sim, sim.object_com()) - ref_local)))
        pen = max(pen, sim.max_penetration())
    n = 40
    for k in range(1, n + 1):
        c = top.copy()
        c[ARTX] -= carry * k / n
        sim.set_ctrl(sim.ctrl_for_qpos(c))
        sim.step(1)
        slip = max(slip, float(np.linalg.norm(_palm_frame(sim, sim.object_com()) - ref_local)))
        pen = max(pen, sim.max_penetration())
    for _ in range(8):
        sim.step(1)
        slip = max(slip, float(np.linalg.norm(_palm_frame(sim, sim.object_com()) - ref_local)))
    return GraspResult(
        object_id=t["object_name"], lift=float(lifted), held_lift=float(sim.object_com()[2] - z0),
        slip=slip, penetration=float(pen), contacts=int(sum(sim.fingertip_contacts())),
        finite=bool(sim.is_finite()),
    )
