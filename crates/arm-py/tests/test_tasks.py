"""The app's tasks through armcore: circle (recorded) and probe on the simulated arm."""

import numpy as np
import pytest

import armcore as ac


def test_run_circle_records_and_tracks_the_circle(tmp_path):
    out = tmp_path / "circle.mcap"
    r = ac.run_circle(record=str(out))
    assert r["cycles"] == r["planned_cycles"] > 100 and not r["interrupted"]
    assert r["trajectory_time_s"] == pytest.approx(8.0, abs=0.1)
    # Problem 7: the 5-knot quintic path misses the circle by a few mm at most.
    assert 0.5 < r["max_circle_error_mm"] < 6.0
    assert r["max_joint_error_rad"].shape == (4,)
    # The goals lead the plan and carry a sag correction: the tip stays within about one
    # encoder tick of the plan.
    assert r["lead_ms"] == 25.0 and r["tracking_gain"] == 5.0
    assert r["max_tip_error_mm"] < 1.5 and r["final_correction_rad"] > 1e-3
    assert out.exists() and out.stat().st_size > 10_000
    assert out.read_bytes()[:8] == b"\x89MCAP0\r\n"  # the MCAP magic


def test_run_probe_touches_the_red_candies(tmp_path):
    out = tmp_path / "probe.mcap"
    r = ac.run_probe(seed=11, record=str(out))
    from mcap.reader import make_reader

    with out.open("rb") as f:
        reader = make_reader(f)
        topics = {c.topic for c in reader.get_summary().channels.values()}
        n_images = sum(1 for _ in reader.iter_messages(topics=["/camera/image/compressed"]))
    assert {"/camera/image/compressed", "/camera/annotations", "/joint_states", "/tf"} <= topics
    assert n_images == r["views"]
    assert r["reds"] >= 1 and len(r["hits"]) == r["touches"].shape[0]
    assert r["located"].shape[1] == 3
    assert all(r["hits"]) and r["wrong"] == 0 and r["missed"].shape == (0, 3)
    assert r["max_error_mm"] < 5.5  # inside a Smartie's radius
    np.testing.assert_allclose(r["touch_tips"][:, :2], r["touches"][:, :2], atol=5.5e-3)


def test_model_file_roundtrip(tmp_path):
    p = tmp_path / "arm.toml"
    p.write_text(ac.model_file_text(ac.ArmModel.dtu(2e-5), name="light"))
    assert ac.load_model_file(str(p)) == ac.ArmModel.dtu(2e-5)
    assert ac.load_model_file(None) == ac.ArmModel.dtu()
    p.write_text("[[joint]]\nd_mm = 'x'\n")
    with pytest.raises(ac.ModelFileError):
        ac.load_model_file(str(p))


def test_run_circle_runs_the_task_it_is_given(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = tmp_path / "c.mcap"
    task = {"knots": 21, "interpolant": "joint-spline", "tracking": {"lead_ms": 0.0, "gain_per_s": 0.0}}
    r = ac.run_circle(task=task, record=str(out))
    assert r["task"]["knots"] == 21 and r["task"]["interpolant"] == "joint-spline"
    assert r["task"]["samples"] == 100  # the defaults filled in
    with out.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        q = np.array(
            [m.position for _, c, _, m in reader.iter_decoded_messages() if c.topic == "/joint_commands"]
        )
    p = ac.plan(knots=21, interpolant="joint_spline", segment_time=0.4, samples=801)
    np.testing.assert_allclose(q, p.q, atol=1e-9)
    # The same task from a file.
    f = tmp_path / "circle.toml"
    f.write_text('knots = 21\ninterpolant = "joint-spline"\n')
    assert ac.run_circle(task=f)["task"]["knots"] == 21


def test_a_bad_task_names_its_field():
    with pytest.raises(ValueError, match="knotz"):
        ac.run_circle(task={"knotz": 3})
    with pytest.raises(ValueError, match=r"knots \(--knots\)"):
        ac.run_circle(task={"knots": 1})
    with pytest.raises(ValueError, match="candies"):
        ac.run_probe(candies=0)


def test_task_dicts_take_numpy_values_and_name_a_value_that_is_no_number():
    # numpy scalars and arrays are the values a student has at hand.
    task = {"knots": np.int64(9), "centre_mm": np.array([150.0, 0.0, 120.0])}
    r = ac.run_circle(task=task, record=None)
    assert r["task"]["knots"] == 9
    with pytest.raises(ValueError, match=r"^task: centre_mm\[2\] is NaN; give a finite number"):
        ac.run_circle(task={"centre_mm": [150.0, 0.0, float("nan")]})
    with pytest.raises(ValueError, match=r"^task: knots is of type object"):
        ac.run_circle(task={"knots": object()})
