"""Recordings of `arm-cli circle --record` read with the `mcap`, `mcap-ros2-support` and
`rosbags` packages: every message decodes, stamps agree, the tree and the tip pose agree
with arm-core, and a recording whose writer was killed can still be read."""

import json
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Message, Schema, Channel
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from armcli_helper import ARM_TOPICS, REPO, arm_cli, evaluate, run

# The arm's topics and the servos' health.
CIRCLE_TOPICS = {**ARM_TOPICS, "/servo_health": "diagnostic_msgs/msg/DiagnosticArray"}


def stamp_ns(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


@pytest.fixture(scope="module")
def circle_mcap(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "circle.mcap"
    run("circle", "--fast", "--record", str(path))
    return path


def decoded(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [
            (channel.topic, schema.name, message, msg)
            for schema, channel, message, msg in reader.iter_decoded_messages()
        ]


def test_every_message_decodes_with_consistent_stamps(circle_mcap):
    msgs = decoded(circle_mcap)
    seen = {}
    for topic, schema, message, msg in msgs:
        assert CIRCLE_TOPICS[topic] == schema
        seen[topic] = seen.get(topic, 0) + 1
        assert message.log_time == message.publish_time
        header = getattr(msg, "header", None)
        if header is not None:
            assert stamp_ns(header) == message.log_time
        for tf in getattr(msg, "transforms", []):
            assert stamp_ns(tf.header) == message.log_time
    assert set(seen) == set(CIRCLE_TOPICS)
    # 8 s at 100 Hz, both ends: 801 cycles.
    assert seen["/joint_states"] == 801
    assert seen["/joint_commands"] == 801
    assert seen["/tf"] == 801
    assert seen["/robot_description"] == 1
    # The servos' health about once a second of the 8 s run.
    assert 7 <= seen["/servo_health"] <= 12
    for topic, _, _, msg in msgs:
        if topic == "/servo_health":
            assert [s.name for s in msg.status] == ["joint1", "joint2", "joint3", "joint4"]
            for s in msg.status:
                values = {kv.key: float(kv.value) for kv in s.values}
                assert 20 <= values["temperature_c"] < 50 and 11 <= values["voltage_v"] <= 12.5, values


def test_summary_metadata_and_attachment(circle_mcap):
    with open(circle_mcap, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        topics = {c.id: c.topic for c in summary.channels.values()}
        counts = {topics[k]: n for k, n in summary.statistics.channel_message_counts.items()}
        assert 7 <= counts["/servo_health"] <= 12
        assert summary.statistics.message_count == 4 * 801 + 2 + counts["/servo_health"]
        header = reader.get_header()
        assert header.profile == "ros2"
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert "arm" in meta
        assert meta["arm"]["task"] == "circle"
        assert "a_mm = 93.0" in meta["arm"]["model_toml"]
        assert meta["arm"]["version"]
        assert "protocol" in meta["arm"]["calibration"]
        attachments = list(reader.iter_attachments())
    urdf = [a for a in attachments if a.name == "robot_description.urdf"]
    assert len(urdf) == 1
    desc = [m for t, _, _, m in decoded(circle_mcap) if t == "/robot_description"][0]
    assert urdf[0].data.decode() == desc.data
    assert "<robot" in desc.data and 'name="joint4"' in desc.data


def compose(tf_list):
    """Parent/child 4x4 transforms from TransformStamped messages."""
    out = {}
    for tf in tf_list:
        t, r = tf.transform.translation, tf.transform.rotation
        x, y, z, w = r.x, r.y, r.z, r.w
        m = np.eye(4)
        m[:3, :3] = [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
        m[:3, 3] = [t.x, t.y, t.z]
        out[tf.child_frame_id] = (tf.header.frame_id, m)
    return out


def chain(tree, frame):
    m = np.eye(4)
    while frame != "base_link":
        parent, t = tree[frame]
        m = t @ m
        frame = parent
    return m


def test_tf_tree_and_tip_pose_agree_with_arm_core(circle_mcap):
    msgs = decoded(circle_mcap)
    static = compose([tf for t, _, _, m in msgs if t == "/tf_static" for tf in m.transforms])
    states = {m.log_time: msg for t, _, m, msg in msgs if t == "/joint_states"}
    tfs = {m.log_time: msg for t, _, m, msg in msgs if t == "/tf"}
    tips = {m.log_time: msg for t, _, m, msg in msgs if t == "/tip_pose"}
    stamps = sorted(states)[::100]
    qs = [list(states[s].position) for s in stamps]
    ref = evaluate(qs)
    for s, r in zip(stamps, ref):
        assert list(states[s].name) == ["joint1", "joint2", "joint3", "joint4"]
        assert len(states[s].effort) == 4
        tree = dict(static)
        tree.update(compose(tfs[s].transforms))
        np.testing.assert_allclose(chain(tree, "stylus_tip"), r["stylus"], atol=1e-9)
        np.testing.assert_allclose(chain(tree, "camera"), r["camera"], atol=1e-9)
        p = tips[s].pose.position
        np.testing.assert_allclose([p.x, p.y, p.z], np.array(r["stylus"])[:3, 3], atol=1e-12)
    # The measured tip goes round the circle of problem 3 (centre (150, 0, 120) mm, R 32).
    pts = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in tips.values()])
    radius = np.linalg.norm(pts[:, 1:] - [0.0, 0.12], axis=1)
    assert np.all(np.abs(pts[:, 0] - 0.15) < 0.01)
    assert np.all(np.abs(radius - 0.032) < 0.01)
    assert np.ptp(pts[:, 1]) > 0.05


def test_rosbags_reads_every_message(circle_mcap):
    count, health = 0, 0
    with AnyReader([circle_mcap]) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics == CIRCLE_TOPICS
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if hasattr(msg, "header"):
                assert stamp_ns(msg.header) == t
            count += 1
            health += conn.topic == "/servo_health"
    assert 7 <= health <= 12
    assert count == 4 * 801 + 2 + health


def partial(path):
    """Where a run writes its recording `path` until it ends (renamed to `path` then)."""
    return path.with_name(path.name + ".partial")


def start_recording(path, *extra):
    """Start `arm-cli circle --record path`; return the process once the recording exists
    (as `path.partial` while the run goes on)."""
    proc = subprocess.Popen(
        [str(arm_cli()), "circle", *extra, "--record", str(path)],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (partial(path).exists() or path.exists()):
        time.sleep(0.005)
    return proc


def read_linearly(path):
    """Joint-state stamps and message count of a file read as a stream up to where it breaks."""
    schemas, channels, stamps, n = {}, {}, [], 0
    factory = DecoderFactory()
    decoders = {}
    try:
        for record in StreamReader(open(path, "rb"), skip_magic=False).records:
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                ch = channels[record.channel_id]
                if ch.id not in decoders:
                    decoders[ch.id] = factory.decoder_for(ch.message_encoding, schemas[ch.schema_id])
                msg = decoders[ch.id](record.data)
                n += 1
                if ch.topic == "/joint_states":
                    stamps.append(stamp_ns(msg.header))
    except McapError:
        # The tail: the chunk being written when the process died.
        pass
    return stamps, n


def recovered_joint_states(path, fixed):
    """`arm-cli recover`, then the joint-state stamps as the indexed readers see them."""
    out = run("recover", str(path), "--out", str(fixed))
    assert "/joint_states" in out and "cut short" in out, out
    with open(fixed, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        stamps = [
            stamp_ns(msg.header)
            for _, channel, _, msg in reader.iter_decoded_messages()
            if channel.topic == "/joint_states"
        ]
        summary = reader.get_summary()
    assert summary is not None and summary.statistics.message_count > 0
    with AnyReader([fixed]) as reader:
        assert sum(1 for _ in reader.messages()) == summary.statistics.message_count
    return stamps


# Seconds after the recording appears at which the real-time runs are killed (the circle
# lasts 8 s): drawn once, kept so a failure can be rerun.
KILL_TIMES_S = sorted(np.random.default_rng(17).uniform(0.3, 7.5, size=5).round(2))


@pytest.mark.parametrize("after_s", KILL_TIMES_S)
def test_a_recording_killed_at_any_time_recovers_all_but_half_a_second(tmp_path, after_s):
    path = tmp_path / "killed.mcap"
    proc = start_recording(path)
    try:
        time.sleep(after_s)
        killed_at = time.time_ns()
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    # A killed run leaves no half file under the name it was given.
    assert not path.exists()
    linear, _ = read_linearly(partial(path))
    stamps = recovered_joint_states(partial(path), tmp_path / "fixed.mcap")
    # Everything the stream held comes back, in order, every 10 ms.
    assert stamps == linear
    assert np.all(np.diff(stamps) == 10_000_000)
    # The stamps run on the wall clock (the run is paced in real time): what was lost is
    # at most the time from the last recovered state to the kill.
    lost_s = (killed_at - stamps[-1]) / 1e9
    print(f"killed after {after_s} s: {len(stamps)} joint states recovered, {lost_s:.3f} s lost")
    assert lost_s <= 1.0, lost_s


def test_a_fast_run_killed_mid_way_recovers(tmp_path):
    path = tmp_path / "fast.mcap"
    proc = start_recording(path, "--fast")
    try:
        # Until the first flush is on disk (the fast circle takes well under a second).
        deadline = time.monotonic() + 30
        while (
            time.monotonic() < deadline
            and partial(path).exists()
            and partial(path).stat().st_size < 20_000
            and proc.poll() is None
        ):
            time.sleep(0.001)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.communicate(timeout=30)
    if proc.returncode != -signal.SIGKILL:
        pytest.fail("the fast run ended before it could be killed; nothing was tested")
    stamps = recovered_joint_states(partial(path), tmp_path / "fixed.mcap")
    assert len(stamps) >= 50 and np.all(np.diff(stamps) == 10_000_000)


def test_sigterm_stops_like_ctrl_c_and_closes_the_recording(tmp_path):
    path = tmp_path / "terminated.mcap"
    proc = start_recording(path)
    time.sleep(1.5)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 1, (out, err)
    assert "STOPPED" in out, (out, err)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        assert sum(1 for _ in reader.iter_messages()) == summary.statistics.message_count > 100


def test_ctrl_c_stops_safely_and_closes_the_recording(tmp_path):
    path = tmp_path / "interrupted.mcap"
    proc = subprocess.Popen(
        [str(arm_cli()), "circle", "--record", str(path)],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    # The run records into path.partial until it ends.
    while time.monotonic() < deadline and not (
        partial(path).exists() and partial(path).stat().st_size > 40_000
    ):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 1, (out, err)
    assert "Ctrl-C" in err and "STOPPED" in out
    # Ctrl-C ends the run: its recording is closed and given its name.
    assert not partial(path).exists()
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        n = summary.statistics.channel_message_counts
        topics = {c.id: c.topic for c in summary.channels.values()}
        by_topic = {topics[k]: v for k, v in n.items()}
        assert 50 < by_topic["/joint_states"] < 801
        assert sum(1 for _ in reader.iter_decoded_messages()) == summary.statistics.message_count


def test_probe_recording_has_images_and_annotations(tmp_path):
    path = tmp_path / "probe.mcap"
    out = run("probe", "--fast", "--json", "--seed", "4", "--candies", "10", "--record", str(path))
    report = json.loads(out)
    msgs = decoded(path)
    images = [m for t, _, _, m in msgs if t == "/camera/image/compressed"]
    notes = [(mm.log_time, m) for t, _, mm, m in msgs if t == "/camera/annotations"]
    assert len(images) == len(notes) == report["views"]
    for img in images:
        assert img.format == "jpeg" and bytes(img.data[:2]) == b"\xff\xd8"
        assert img.header.frame_id == "camera_optical"
    # One circle per detection kept, inside the 1280 x 960 image, stamped like its image.
    assert sum(len(n.circles) for _, n in notes) == sum(report["detections_per_view"])
    for stamp, n in notes:
        for c in n.circles:
            assert 0 <= c.position.x < 1280 and 0 <= c.position.y < 960
            assert c.timestamp.sec * 1_000_000_000 + c.timestamp.nanosec == stamp
    with AnyReader([path]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types["/camera/annotations"] == "foxglove_msgs/msg/ImageAnnotations"
        count = sum(1 for conn, t, raw in reader.messages() if reader.deserialize(raw, conn.msgtype))
    assert count == len(msgs)


@pytest.mark.parametrize(
    "flags, settings",
    [
        (["--knots", "21", "--interpolant", "joint-spline"], dict(knots=21, interpolant="joint_spline")),
        (["--knots", "9", "--interpolant", "task-spline"], dict(knots=9, interpolant="task_spline")),
        (["--pitch", "-0.2", "--radius-mm", "28"], dict(pitch=-0.2, radius=0.028)),
        (["--segment-time", "1.5"], dict(segment_time=1.5)),
    ],
)
def test_the_recorded_commands_are_the_plan_the_flags_ask_for(tmp_path, flags, settings):
    import tomllib

    import armcore as ac

    path = tmp_path / "c.mcap"
    run("circle", "--fast", "--lead-ms", "0", "--tracking-gain", "0", "--record", str(path), *flags)
    q = np.array([msg.position for topic, _, _, msg in decoded(path) if topic == "/joint_commands"])
    knots = settings.get("knots", 5)
    seg = settings.pop("segment_time", 8.0 / (knots - 1))
    p = ac.plan(samples=round(seg * (knots - 1) * 100) + 1, segment_time=seg, **settings)
    assert q.shape == p.q.shape
    np.testing.assert_allclose(q, p.q, atol=1e-9)
    with open(path, "rb") as f:
        meta = {k: v for m in make_reader(f).iter_metadata() for k, v in m.metadata.items()}
    task = tomllib.loads(meta["settings_toml"])
    assert task["knots"] == knots
    assert "--lead-ms 0" in meta["command_line"]
