"""The grasp search (``vividex grasp-search``): on the real mug it finds a palm offset under
which the zero-residual replay lifts the mug, where the replay without one does not; bad
arguments are refused by name."""

from __future__ import annotations

import json

import pytest

from vividex_envs.cli import main
from vividex_envs.rl.grasp_search import SEARCH_SEED, grasp_search, slide_bounds
from vividex_envs.rl.presets import get_preset

MUG = "ycb-025_mug-20200709-subject-01-20200709_150949"
#: The recipe of examples/servo_from_scratch.sh (slowed, open-handed approach, object servo).
RECIPE = {"fit_root_in_range": True, "approach_slowdown": 3.0, "approach_open": 0.35, "object_servo": [4.0, 0.36],
          "reward": {"gate_hand_term": False, "pregrasp_contact_terminates": False, "imitation_success_err": 0.2}}


def test_grasp_search_finds_a_palm_offset_that_lifts_the_replayed_mug(data_dir, tmp_path):
    out = tmp_path / "grasp.json"
    code = main(["grasp-search", "--trajectory", MUG, "--env-kwargs", json.dumps(RECIPE), "--data-dir", str(data_dir),
                 "--grid", "3", "--seeds", "2", "--refine", "2", "--refine-seeds", "4", "--squeeze", "1.5",
                 "--out", str(out)])
    assert code == 0
    res = json.loads(out.read_text())
    assert out.with_suffix(".md").read_text().startswith("| palm offset")
    assert len(res["grid"]) == 27 and len(res["refine"]) == 3 and res["search_seed"] == SEARCH_SEED
    plain = next(r for r in res["refine"] if r["grasp_palm_offset"] is None)
    best = res["best"]
    # The mug's replayed grasp slides off its side; pressing the palm along +y holds it.
    assert plain["max_lift"] < 0.04 and plain["SR10"] == 0.0
    assert best["grasp_palm_offset"] is not None and best["max_lift"] > 0.08 and best["SR10"] >= 0.5
    assert res["env_kwargs"] == {"grasp_squeeze": 1.5, "grasp_palm_offset": best["grasp_palm_offset"]}
    # Every grid offset is a multiple of the residual reach (fast preset: 7.5, 12, 6 cm).
    assert res["bounds"] == pytest.approx([0.075, 0.12, 0.06])
    assert all(abs(v) <= b + 1e-9 for r in res["grid"] for v, b in zip(r["grasp_palm_offset"], res["bounds"]))


def test_grasp_search_rejects_bad_arguments(data_dir):
    kw = {**get_preset("fast").env_kwargs(), "trajectory": MUG}
    for bad, match in (({"grid": 4}, "grid must be an odd int >= 3"), ({"seeds": 0}, "seeds must be an int >= 1"),
                       ({"squeezes": [3.0]}, "squeezes must be"), ({"refine_seeds": 1.5}, "refine_seeds")):
        with pytest.raises(ValueError, match=match):
            grasp_search(kw, data_dir, **bad)
    with pytest.raises(ValueError, match="needs hand 'adroit' with action_mode 'residual'.*action_mode='absolute'"):
        slide_bounds({**kw, "action_mode": "absolute"}, data_dir)


def test_slide_axes_match_the_palms_motion_in_the_forward_kinematics(data_dir):
    """The search's grid is laid out along SLIDE_AXES; the Rust task moves the slides along the
    palm's motion in the forward kinematics. A unit step of each slide moves the palm 1 m along
    its listed world axis (within 1 %)."""
    import numpy as np

    from vividex_envs import _vividex
    from vividex_envs.rl.grasp_search import SLIDE_AXES

    names = list(_vividex.robot_info("adroit", str(data_dir))["joint_names"])
    q = np.zeros((1 + len(SLIDE_AXES), len(names)))
    for k, (name, _, _) in enumerate(SLIDE_AXES):
        q[k + 1, names.index(name)] = 1.0
    palm = _vividex.robot_forward("adroit", q, ["palm"], str(data_dir))["palm"]
    for k, (name, axis, sign) in enumerate(SLIDE_AXES):
        expected = np.zeros(3)
        expected[axis] = sign
        np.testing.assert_allclose(palm[k + 1] - palm[0], expected, atol=0.01, err_msg=name)


HANDLE_MUG = "ycb-025_mug-20200820-subject-03-20200820_143304"
#: The Allegro recipe of the mug -143304 (docs/allegro.md, "Session 34"): the Protocol #1 mug
#: teacher's kwargs with the slowed approach of session 14 and the pre-grasp window of session 12.
ALLEGRO_RECIPE = {"hand": "allegro", "action_mode": "relative", "residual_scale": 0.3, "residual_finger_scale": 0.75,
                  "grasp_squeeze": 0.0, "hand_init": "reference", "sim": {"timestep": 0.005, "substeps": 10},
                  "reward": {"variant": "sapien", "use_pregrasp_hand_reward": False}, "tail_ease_steps": 8,
                  "approach_open": 0.35, "approach_slowdown": 4.0, "pregrasp_window": 10, "arm_ik_max_step": 0.157}


def test_grasp_search_moves_the_allegro_palm_off_the_mugs_handle(data_dir, tmp_path):
    """The human holds the mug -143304 by its handle; the Allegro's replayed pinch on the handle
    throws or drops the mug. With the UR5 + Allegro the search moves the arm IK's palm targets
    (grid of +-ALLEGRO_PALM_REACH per axis) and finds an offset towards the mug's body under
    which the replay lifts and carries it; without one it does not."""
    from vividex_envs.rl.grasp_search import ALLEGRO_PALM_REACH

    out = tmp_path / "grasp.json"
    code = main(["grasp-search", "--trajectory", HANDLE_MUG, "--env-kwargs", json.dumps(ALLEGRO_RECIPE),
                 "--data-dir", str(data_dir), "--grid", "3", "--seeds", "4", "--refine", "2", "--refine-seeds", "6",
                 "--out", str(out)])
    assert code == 0
    res = json.loads(out.read_text())
    assert res["bounds"] == pytest.approx([ALLEGRO_PALM_REACH] * 3)
    plain = next(r for r in res["refine"] if r["grasp_palm_offset"] is None)
    best = res["best"]
    assert plain["SR10"] <= 0.2, plain
    assert best["grasp_palm_offset"] is not None and best["SR10"] >= 0.5 and best["max_lift"] > 0.08, best
    # Towards the body: the palm sits on the handle's side (+x, -y of the mug's centre).
    assert best["grasp_palm_offset"][0] < 0 and best["grasp_palm_offset"][1] > 0
