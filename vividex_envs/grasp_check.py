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
                   carry: float = 0.10, slowdown: int = 3, squeeze_start: float = 1.0) -> GraspResult:
    """Scripted grasp on a real reference, all through the servos (no teleporting after the start).

    1. The hand is placed at the reference's pre-grasp frame (no contact yet), the object at its pose.
    2. The servos follow the reference, ``slowdown`` times slower than recorded (so the root servos
       keep up), to the frame where the reference object starts to rise (the grasp).
    3. The proximal finger flexions (``*J2``) and the thumb (THJ3 +, THJ0 -) squeeze ``squeeze`` rad
       past the reference grasp (clipped to the control range, as a policy can command), then the hand lifts until the object is ``lift`` above its start
       (the root servo sags under the load, so the command is raised until the object gets there),
       holds ``hold_s`` seconds and carries ``carry`` m sideways along world x in 1 s.

    ``squeeze_start`` in [0, 1] moves the start of the squeeze earlier: the frames from
    ``p + squeeze_start (grasp - p)`` on are squeezed while the hand still follows the reference
    (0: from the pre-grasp frame, the env's default timing; 1: at the grasp only, the default). The
    mustard bottle ``..._143211`` holds from 0.5 on and is knocked over from 0 (docs/results.md,
    "Session 30"; the env's ``grasp_squeeze_at_lift``).

    Slip is the largest displacement of the object COM in the palm frame from the end of the lift on.
    """
    if not (isinstance(squeeze_start, (int, float)) and 0.0 <= float(squeeze_start) <= 1.0):
        raise ValueError(f"squeeze_start must be a number in [0, 1], got {squeeze_start!r}")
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
    names = sim.joint_names
    sq = np.zeros(q.shape[1])
    for joint, sign in SQUEEZE_JOINTS.items():
        sq[names.index(joint)] = sign * squeeze
    first_squeezed = p + int(float(squeeze_start) * (grasp - p)) if squeeze_start < 1.0 else grasp + 1
    for f in range(p + 1, grasp + 1):
        for k in range(slowdown):
            a = (k + 1) / slowdown
            sim.set_ctrl(sim.ctrl_for_qpos((1 - a) * q[f - 1] + a * q[f] + (sq if f >= first_squeezed else 0.0)))
            sim.step(1)
            pen = max(pen, sim.max_penetration())
    base = q[grasp] + sq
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


#: Allegro hand (``hand="allegro"``): object start of the SAPIEN scene, stage 0 (spec section 6).
ALLEGRO_OBJECT_START = (0.35, 0.35)
#: Allegro joints (qpos index, 6 arm joints first) squeezed past the reference grasp, with the
#: closing direction: proximal and middle flexion of index, middle, ring (J1, J2), thumb J14, J15.
ALLEGRO_SQUEEZE_JOINTS = {7: 1.0, 8: 1.0, 11: 1.0, 12: 1.0, 15: 1.0, 16: 1.0, 20: 1.0, 21: 1.0}


def _quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def scripted_grasp_allegro(traj_path: str, data_dir: str, sim_options: dict | None = None,
                           squeeze: float = 0.0, lift: float = 0.10, hold_s: float = 2.0,
                           carry: float = 0.10, slowdown: int = 3, approach_open: float = 1.0,
                           close_steps: int = 10) -> GraspResult:
    """The scripted grasp of :func:`scripted_grasp` with the Allegro hand on the UR5 arm.

    The Allegro references (``trajectories/allegro``) hold floating-hand qpos; the palm pose of
    each frame (shifted so the object starts at :data:`ALLEGRO_OBJECT_START`) becomes UR5 joint
    targets by damped least squares IK (warm-started from the previous frame), the 16 finger
    joints are the reference's. Start at the pre-grasp frame with the fingers blended towards
    open (``approach_open``: 0 = the reference's fingers, 1 = all joints at 0; the retargeted
    fingers interpenetrate the object, and the stiff UR5 would press them in), follow the palm
    to the frame where the reference object rises, close the fingers to the reference grasp plus
    ``squeeze`` rad (:data:`ALLEGRO_SQUEEZE_JOINTS`) over ``close_steps`` steps, raise the palm
    target 2.5 mm per step until the object is ``lift`` up, hold ``hold_s``, carry ``carry`` m
    along world -x in 1 s. Slip and penetration as in :func:`scripted_grasp`.
    """
    d = np.load(traj_path, allow_pickle=False)
    q_ref = np.asarray(d["robot_qpos"], dtype=np.float64)
    obj_t = np.asarray(d["object_translation"], dtype=np.float64)
    obj_q = np.asarray(d["object_orientation"], dtype=np.float64)
    p = int(d["pregrasp_step"])
    name = str(d["object_name"])
    sim = _vividex.Simulator(object=name, data_dir=data_dir, sim=sim_options, hand="allegro")
    palm = sim.palm_body
    off = np.array([ALLEGRO_OBJECT_START[0], ALLEGRO_OBJECT_START[1], 0.0])
    poses = _vividex.allegro_reference_poses(data_dir, q_ref)[:, 0]  # palm (T, 7)
    n = min(len(obj_t), len(q_ref))
    z_ref = obj_t[:n, 2]
    grasp = int(np.argmax(z_ref > z_ref[p] + 0.01)) or n - 1

    def arm_for(frame_pose, q_prev):
        q, _, _ = sim.arm_ik(palm, frame_pose[:3] + off, frame_pose[3:], q_prev)
        return q

    lim = np.asarray(sim.joint_ranges)
    open_hand = np.clip(np.zeros(16), lim[6:, 0], lim[6:, 1])
    q = np.concatenate([np.deg2rad([89, -116, 147, -31, 89, 90]),
                        (1 - approach_open) * q_ref[p, 6:] + approach_open * open_hand])
    q = arm_for(poses[p], q)
    sim.set_object_pose(obj_t[p] + off, obj_q[p])
    sim.set_qpos(q)
    sim.set_ctrl(sim.ctrl_for_qpos(q))
    sim.step(2)
    z0 = sim.object_com()[2]
    pen = 0.0
    cmd = q.copy()
    for f in range(p + 1, grasp + 1):
        target = np.concatenate([cmd[:6], (1 - approach_open) * q_ref[f, 6:] + approach_open * open_hand])
        target = arm_for(poses[f], target)
        for k in range(slowdown):
            a = (k + 1) / slowdown
            sim.set_ctrl(sim.ctrl_for_qpos((1 - a) * cmd + a * target))
            sim.step(1)
            pen = max(pen, sim.max_penetration())
        cmd = target
    base = cmd.copy()
    base[6:] = q_ref[grasp, 6:]
    for j, sign in ALLEGRO_SQUEEZE_JOINTS.items():
        base[j] += sign * squeeze
    for k in range(close_steps):
        a = (k + 1) / close_steps
        sim.set_ctrl(sim.ctrl_for_qpos((1 - a) * cmd + a * base))
        sim.step(1)
        pen = max(pen, sim.max_penetration())
    pose = poses[grasp].copy()
    pose[:3] += off
    top = base.copy()
    for _ in range(80):
        if sim.object_com()[2] - z0 >= lift:
            break
        pose[2] += 0.0025
        top[:6], _, _ = sim.arm_ik(palm, pose[:3], pose[3:], top)[0][:6], 0, 0
        sim.set_ctrl(sim.ctrl_for_qpos(top))
        sim.step(1)
        pen = max(pen, sim.max_penetration())
    lifted = sim.object_com()[2] - z0
    ref_local = _palm_frame_of(sim, palm, sim.object_com())
    slip = 0.0
    for _ in range(int(round(hold_s / 0.05))):
        sim.step(1)
        slip = max(slip, float(np.linalg.norm(_palm_frame_of(sim, palm, sim.object_com()) - ref_local)))
        pen = max(pen, sim.max_penetration())
    steps = 20
    start = pose.copy()
    for k in range(1, steps + 1):
        pose = start.copy()
        pose[0] -= carry * k / steps
        c = top.copy()
        c[:6] = sim.arm_ik(palm, pose[:3], pose[3:], top)[0][:6]
        top = c
        sim.set_ctrl(sim.ctrl_for_qpos(c))
        sim.step(1)
        slip = max(slip, float(np.linalg.norm(_palm_frame_of(sim, palm, sim.object_com()) - ref_local)))
        pen = max(pen, sim.max_penetration())
    for _ in range(4):
        sim.step(1)
        slip = max(slip, float(np.linalg.norm(_palm_frame_of(sim, palm, sim.object_com()) - ref_local)))
    return GraspResult(
        object_id=name, lift=float(lifted), held_lift=float(sim.object_com()[2] - z0),
        slip=slip, penetration=float(pen), contacts=int(sum(sim.fingertip_contacts())),
        finite=bool(sim.is_finite()),
    )


def _palm_frame_of(sim, body, p):
    pos, q = sim.body_pose(body)
    w, x, y, z = q
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])
    return r.T @ (p - pos)


@dataclass
class ReferenceFollowResult:
    """Per control step of :func:`follow_reference_allegro` (T steps)."""

    object_pos: np.ndarray  # (T, 3) object body origin
    object_quat: np.ndarray  # (T, 4) wxyz
    success: np.ndarray  # (T,) the task's info["success"] (pour: particle fraction, place: volume fraction)
    tips: np.ndarray  # (T,) thumb, index, middle, ring groups touching the object
    start_z: float  # object height after the first step (before the hand reaches it)
    grasp_frame: int  # reference frame where the fingers closed

    @property
    def max_lift(self) -> float:
        return float(np.max(self.object_pos[:, 2]) - self.start_z)

    def axis_angle_to_vertical(self, body_axis) -> np.ndarray:
        """(T,) angle (deg) between the world z axis and the object's ``body_axis``."""
        w, x, y, z = self.object_quat.T
        r = np.stack([
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ], -2)
        a = np.asarray(body_axis, float)
        return np.degrees(np.arccos(np.clip((r @ (a / np.linalg.norm(a)))[:, 2], -1, 1)))


def follow_reference_allegro(env, lookahead: int = 0, slow: float = 2.0, rise: float = 0.001,
                             close_steps: int = 10, thumb=(0.0, 0.0, 0.0, 0.0), squeeze: float = 0.0,
                             extra_steps: int = 10) -> ReferenceFollowResult:
    """Scripted controller that follows an Allegro episode's augmented reference (docs/allegro.md).

    ``env``: a ``hand="allegro"`` env (unwrapped) made with ``action_mode="joint"``,
    ``hand_init="reference"``, ``mode="test"``, just reset. The palm follows the reference's arm
    joints (the task's per-reset IK) with the fingers open up to the *grasp frame*, the first
    frame where the reference object rose ``rise`` m; there the fingers close to the reference
    grasp (+ ``thumb`` rad on the thumb joints 12..15, + ``squeeze`` rad on
    :data:`ALLEGRO_SQUEEZE_JOINTS`) in ``close_steps`` steps, then the rest of
    the reference plays ``slow`` times slower (linear interpolation between frames; the
    reference's own rate asks the arm for up to 3.5 rad/s in the pour's tilt, beyond the joint
    mode's pi rad/s). The arm targets the schedule ``lookahead`` steps ahead (0 is right for
    the SAPIEN simulator settings, whose arm drives get velocity targets; with
    ``sim={"drive_velocity_targets": False}`` they lag by damping / stiffness = 0.2 s = 4
    control steps). It runs past the env's horizon (test mode
    does not stop there) until the schedule ends, plus ``extra_steps``.
    """
    ref = env.episode_reference()
    pre, man = np.asarray(ref["pre_qpos"]), np.asarray(ref["qpos"])
    p = len(pre)
    frames = np.concatenate([pre, man[1:]])  # the task's reference_qpos(t): man[0] is the pre-grasp frame
    obj_z = np.concatenate([[ref["object_pos"][0][2]] * p, np.asarray(ref["object_pos"])[1:, 2]])
    sim = _vividex.Simulator(data_dir=str(env._kwargs["data_dir"]), hand="allegro")
    lo, hi = np.asarray(sim.joint_ranges).T
    grasp = int(np.argmax(obj_z > obj_z[0] + rise)) or len(frames) - 1
    th = np.zeros(16)
    th[12:] = thumb
    for j, sign in ALLEGRO_SQUEEZE_JOINTS.items():
        th[j - 6] += sign * squeeze
    open_hand = np.clip(0.0, lo[6:], hi[6:])
    sched = [(float(t), open_hand) for t in range(grasp + 1)]
    for k in range(close_steps):
        a = (k + 1) / close_steps
        sched.append((float(grasp), (1 - a) * open_hand + a * (frames[grasp][6:] + th)))
    s = float(grasp)
    while s < len(frames) - 1:
        s = min(s + 1.0 / slow, len(frames) - 1)
        sched.append((s, frames[int(np.floor(s))][6:] + th))
    sched += [sched[-1]] * extra_steps

    def arm_at(s):
        i = int(np.floor(s))
        j = min(i + 1, len(frames) - 1)
        return (1 - (s - i)) * frames[i][:6] + (s - i) * frames[j][:6]

    dt = env._task.control_dt
    cur = frames[0][:6].copy()
    rows = []
    for t, (_, fingers) in enumerate(sched):
        target = arm_at(sched[min(t + lookahead, len(sched) - 1)][0])
        a = np.zeros(22)
        a[:6] = np.clip((target - cur) / (np.pi * dt), -1, 1)  # joint mode: a * pi rad/s over dt
        cur = cur + a[:6] * np.pi * dt
        a[6:] = np.clip(2 * (np.clip(fingers, lo[6:], hi[6:]) - lo[6:]) / (hi[6:] - lo[6:]) - 1, -1, 1)
        _, _, terminated, _, info = env.step(a)
        tips = int(np.sum(info["fingertip_contact"][:4]))
        rows.append((info["object_pos"], info["object_quat"], info["success"], tips))
        if terminated:
            break
    return ReferenceFollowResult(
        object_pos=np.array([r[0] for r in rows]), object_quat=np.array([r[1] for r in rows]),
        success=np.array([r[2] for r in rows]), tips=np.array([r[3] for r in rows]), start_z=float(rows[0][0][2]),
        grasp_frame=grasp,
    )

