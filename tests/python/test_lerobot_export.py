"""`arm-cli export lerobot` and `armcore.export_lerobot`: the LeRobotDataset v3.0 read back
with pyarrow, checked against the recordings read on their own with the `mcap` and
`mcap-ros2-support` packages (LeRobot's own loader: `make lerobot-check`)."""

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from armcli_helper import run

# Frames fall between the recordings' 100 Hz samples, so the interpolation is checked.
FPS = 30
JOINTS = ["joint1", "joint2", "joint3", "joint4"]


def joints_on(path, topic):
    """(stamps ns (N,), positions (N, 4)) of every message on `topic`, in stamp order."""
    rows = []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, message, msg in reader.iter_decoded_messages(topics=[topic]):
            rows.append((message.log_time, list(msg.position[:4])))
    rows.sort(key=lambda r: r[0])
    return np.array([r[0] for r in rows], dtype=np.int64), np.array([r[1] for r in rows])


def interp(stamps, q, t):
    """Each joint linearly interpolated at times `t` (held at the ends), as float32."""
    return np.stack([np.interp(t, stamps, q[:, j]) for j in range(4)], axis=1).astype(np.float32)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    d = tmp_path_factory.mktemp("lerobot")
    runs = [
        ("circle.mcap", ["circle"]),
        ("move1.mcap", ["move", "150", "0", "120", "--pitch", "0"]),
        ("move2.mcap", ["move", "120", "60", "90", "--pitch", "0.3"]),
    ]
    paths = []
    for name, args in runs:
        p = d / name
        run(*args, "--fast", "--record", str(p))
        paths.append(p)
    return d, paths


def check_dataset(out, paths):
    for f in [
        "meta/info.json",
        "meta/stats.json",
        "meta/tasks.parquet",
        "meta/episodes/chunk-000/file-000.parquet",
        "data/chunk-000/file-000.parquet",
    ]:
        assert (out / f).is_file(), f
    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    assert info["fps"] == FPS
    assert info["total_episodes"] == len(paths)
    assert info["data_path"].format(chunk_index=0, file_index=0) == "data/chunk-000/file-000.parquet"
    assert info["features"]["observation.state"]["names"] == JOINTS
    assert info["features"]["action"]["shape"] == [4]

    data = pq.read_table(out / "data/chunk-000/file-000.parquet")
    assert data.schema.field("observation.state").type == pa.list_(pa.float32(), 4)
    assert data.schema.field("timestamp").type == pa.float32()
    for k in ["frame_index", "episode_index", "index", "task_index"]:
        assert data.schema.field(k).type == pa.int64(), k
    state = np.array(data.column("observation.state").to_pylist(), dtype=np.float32)
    action = np.array(data.column("action").to_pylist(), dtype=np.float32)
    ep = data.column("episode_index").to_numpy()
    fi = data.column("frame_index").to_numpy()
    ts = data.column("timestamp").to_numpy()
    assert info["total_frames"] == data.num_rows
    assert (data.column("index").to_numpy() == np.arange(data.num_rows)).all()

    episodes = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["episode_index"] for e in episodes] == list(range(len(paths)))
    total = 0
    for e, path in enumerate(paths):
        stamps, q = joints_on(path, "/joint_states")
        cstamps, cq = joints_on(path, "/joint_commands")
        # A frame every 1/FPS s from the first measured state to the last.
        n = (stamps[-1] - stamps[0]) * FPS // 1_000_000_000 + 1
        rows = np.flatnonzero(ep == e)
        assert len(rows) == n == episodes[e]["length"], (e, len(rows), n)
        assert (episodes[e]["dataset_from_index"], episodes[e]["dataset_to_index"]) == (total, total + n)
        assert episodes[e]["data/chunk_index"] == 0 and episodes[e]["data/file_index"] == 0
        total += n
        assert (fi[rows] == np.arange(n)).all()
        assert np.allclose(ts[rows], np.arange(n) / FPS, atol=1e-5)
        t = stamps[0] + np.arange(n) * 1_000_000_000 // FPS
        chosen = np.unique(np.r_[0, n // 3, n // 2, n - 1, np.arange(0, n, 11)])
        np.testing.assert_allclose(state[rows][chosen], interp(stamps, q, t[chosen]), atol=1e-6)
        np.testing.assert_allclose(action[rows][chosen], interp(cstamps, cq, t[chosen]), atol=1e-6)
        assert episodes[e]["tasks"] == ["circle" if e == 0 else "move"]

    tasks = pq.read_table(out / "meta/tasks.parquet")
    assert sorted(zip(tasks.column("task").to_pylist(), tasks.column("task_index").to_pylist())) == [
        ("circle", 0),
        ("move", 1),
    ]
    # pandas reads the task text as the frame's index, as LeRobot's load_tasks expects.
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]

    stats = json.loads((out / "meta/stats.json").read_text())
    np.testing.assert_allclose(stats["observation.state"]["mean"], state.astype(np.float64).mean(axis=0), rtol=1e-9)
    np.testing.assert_allclose(stats["action"]["std"], action.astype(np.float64).std(axis=0), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(stats["action"]["max"], action.max(axis=0))
    assert stats["index"]["count"] == [data.num_rows]


def test_arm_cli_export_matches_the_recordings(recordings):
    d, paths = recordings
    out = d / "ds-cli"
    summary = json.loads(run("export", "lerobot", str(out), *map(str, paths), "--fps", str(FPS), "--json"))
    assert summary["episodes"] == 3 and summary["video"] is None
    assert summary["action_source"] == ["commands"] * 3
    assert not (d / "ds-cli.partial").exists()
    check_dataset(out, paths)


def test_armcore_export_lerobot_matches_and_refuses_a_used_folder(recordings):
    armcore = pytest.importorskip("armcore")
    d, paths = recordings
    out = d / "ds-py"
    s = armcore.export_lerobot(out, paths, fps=FPS)
    assert s["episodes"] == 3 and s["frames"] == json.loads((out / "meta/info.json").read_text())["total_frames"]
    assert s["bytes"] == sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    check_dataset(out, paths)
    with pytest.raises(armcore.ExportError, match="not empty"):
        armcore.export_lerobot(out, paths, fps=FPS)
    with pytest.raises(armcore.ExportError, match="does not exist"):
        armcore.export_lerobot(d / "other", [d / "missing.mcap"])
    with pytest.raises(ValueError, match="fps"):
        armcore.export_lerobot(d / "other", paths, fps=0)
    s = armcore.export_lerobot(out, paths[1:], fps=FPS, force=True)
    assert s["episodes"] == 2
