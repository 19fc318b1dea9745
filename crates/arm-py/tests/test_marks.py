"""Pen marks on the simulated table from Python: drawing them, finding them, named errors."""

import numpy as np
import pytest

import armcore

pytestmark = pytest.mark.skipif(not armcore.HAS_VISION, reason="armcore without its vision part")

PEN = 0.0015


def test_a_drawn_ring_is_found_at_its_centre() -> None:
    q, cam = armcore.camera_view([0.145, 0.0], 0.15)
    k = armcore.c270_intrinsics()
    centre = armcore.back_project([k["cx"], k["cy"]], cam)[:2]
    with armcore.Session.simulated(candies=0) as s:
        s.draw([{"ring": {"centre_m": centre, "radius_m": 0.008, "width_m": PEN}}])
        s.move_to(q)
        rings = armcore.find_rings(s.look(), s.camera_pose(), PEN)
    assert len(rings) == 1
    assert np.linalg.norm(np.array(rings[0]["centre_m"]) - centre) < 2e-4
    assert abs(rings[0]["radius_m"] - 0.008) < 2e-4


def test_an_empty_table_has_no_line_and_no_rings() -> None:
    q, _ = armcore.camera_view([0.145, 0.0], 0.15)
    with armcore.Session.simulated(candies=0) as s:
        s.move_to(q)
        image, cam = s.look(), s.camera_pose()
    assert armcore.find_rings(image, cam, PEN) == []
    with pytest.raises(ValueError, match="no drawn line"):
        armcore.find_line(image, cam, PEN)


def test_bad_marks_and_arguments_are_named() -> None:
    with armcore.Session.simulated(candies=0) as s:
        with pytest.raises(ValueError, match="radius_m"):
            s.draw([{"ring": {"centre_m": [0.1, 0.0], "radius_m": -1.0, "width_m": PEN}}])
        with pytest.raises(ValueError, match="marks"):
            s.draw([{"blob": {}}])
        with pytest.raises(ValueError, match="speed"):
            s.trace(np.zeros((3, 2)), speed=float("nan"))
    with pytest.raises(ValueError, match="pen_m"):
        armcore.find_line(np.zeros((4, 4, 3), np.uint8), np.eye(4), float("nan"))
    with pytest.raises(ValueError, match="candies"):
        armcore.Session.simulated(candies=1000)


def test_run_task_runs_the_camera_tasks_as_the_command_line_does() -> None:
    t = armcore.run_task("trace", task={"seed": 4})
    assert t["seed"] == 4 and t["max_mm"] < 1.5 and t["found_max_mm"] < 0.15
    r = armcore.run_task("rings", task={"seed": 4, "rings": 4})
    assert r["rings"] == 4 and len(r["touches"]) == 4 and r["missed"] == 0
    assert r["max_error_mm"] < 1.5
    with pytest.raises(ValueError, match="pen_mm"):
        armcore.run_task("trace", task={"pen_mm": 0.0})
    with pytest.raises(ValueError, match="name"):
        armcore.run_task("juggle")
