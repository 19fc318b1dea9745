"""armcore.Session: the task kit (move the tip, touch, look) on the simulated arm, recorded."""

import math

import numpy as np
import pytest

import armcore as ac


def test_a_session_moves_the_tip_touches_and_records(tmp_path):
    rec = tmp_path / "run.mcap"
    with ac.Session.simulated(record=rec) as s:
        target = np.array([0.16, 0.03, 0.06])
        q = s.move_tip(target, -math.pi / 2)
        assert q.shape == (4,)
        # The measured tip is where it was sent (the sag is taken out), and pointing down.
        np.testing.assert_allclose(ac.tip_position(q), target, atol=2e-3)
        assert ac.pitch(q) == pytest.approx(-math.pi / 2, abs=0.02)
        t = s.touch([0.15, -0.04])
        assert set(t) == {"pitch_rad", "tip_m", "error_mm"}
        tip = np.array(t["tip_m"])
        np.testing.assert_allclose(tip[:2], [0.15, -0.04], atol=2e-3)
        assert abs(tip[2]) < 3e-3 and t["error_mm"] < 3.0
        # After the touch the stylus is lifted off the table again.
        assert ac.tip_position(s.positions())[2] > 0.02
    from mcap.reader import make_reader

    with rec.open("rb") as f:
        summary = make_reader(f).get_summary()
        topics = {c.id: c.topic for c in summary.channels.values()}
        counts = {topics[k]: n for k, n in summary.statistics.channel_message_counts.items()}
    # Four moves (one to the point, three for the touch), each at least half a second at
    # 100 Hz, with their settling holds.
    assert counts["/joint_states"] > 4 * 50
    assert counts["/joint_states"] == counts["/joint_commands"] == counts["/tf"]


def test_moves_that_cannot_be_made_are_refused_with_the_reason():
    with ac.Session.simulated() as s:
        before = s.positions()
        with pytest.raises(ac.ArmError, match="out of reach"):
            s.move_tip([0.6, 0.0, 0.1], 0.0)
        with pytest.raises(ac.ArmError, match="below the table"):
            s.move_tip([0.16, 0.0, -0.02], -math.pi / 2)
        with pytest.raises(ac.ArmError, match="joint limits"):
            s.move_to([3.0, 1.2, -0.8, -0.4])
        with pytest.raises(ValueError, match="point"):
            s.move_tip([0.1, 0.0], 0.0)
        with pytest.raises(ac.ArmError, match="out of reach"):
            s.touch([0.5, 0.0])
        # Nothing moved.
        np.testing.assert_allclose(s.positions(), before, atol=1e-9)
    with pytest.raises(ac.ArmError, match="closed"):
        s.positions()


@pytest.mark.skipif(not ac.HAS_VISION, reason="the build has no vision part")
def test_look_renders_the_camera_at_the_measured_pose():
    with ac.Session.simulated(seed=4) as s:
        s.move_tip([0.15, 0.0, 0.08], -math.pi / 2)
        pose = s.camera_pose()
        np.testing.assert_allclose(pose, ac.camera_optical_pose(s.positions()), atol=1e-12)
        # Looking down: the optical axis points at the table.
        assert pose[2, 2] < -0.9
        img = s.look()
        assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
        s.move_tip([0.15, 0.05, 0.08], -math.pi / 2)
        other = s.look()
        # A different view of the same table.
        assert np.abs(img.astype(int) - other.astype(int)).mean() > 1.0


def test_a_session_never_records_over_a_file_unless_overwrite(tmp_path):
    rec = tmp_path / "precious.mcap"
    rec.write_bytes(b"precious")
    with pytest.raises(ac.ArmError, match="exists.*overwrite=True"):
        ac.Session.simulated(record=rec)
    with pytest.raises(ac.ArmError, match="exists.*overwrite=True"):
        ac.run_circle(record=str(rec))
    assert rec.read_bytes() == b"precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["precious.mcap"]
    with ac.Session.simulated(record=rec, overwrite=True) as s:
        s.move_tip([0.16, 0.03, 0.06], -math.pi / 2)
        # Until the session ends the recording is beside the file, under .partial.
        assert rec.read_bytes() == b"precious"
        assert (tmp_path / "precious.mcap.partial").exists()
    assert rec.read_bytes().startswith(b"\x89MCAP")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["precious.mcap"]
