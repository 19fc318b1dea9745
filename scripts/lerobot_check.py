"""Load an `arm-cli export lerobot` dataset with LeRobot's own loader and check it.

Usage: python scripts/lerobot_check.py OUT_DIR RECORDING.mcap...  (run by `make lerobot-check`
in its own venv, .venv-lerobot: LeRobot needs torch). Checks the counts against info.json
and each episode's first frame against the recording's first /joint_states (read here with
the `mcap` package, on its own).
"""

import json
import struct
import sys
from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset


def first_state(path: Path) -> np.ndarray:
    """The position of the first /joint_states message (CDR sensor_msgs/JointState)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages(topics=["/joint_states"], log_time_order=True):
            return np.asarray(msg.position[:4], dtype=np.float32)
    raise SystemExit(f"{path}: no /joint_states")


def main() -> int:
    out = Path(sys.argv[1])
    recordings = [Path(p) for p in sys.argv[2:]]
    info = json.loads((out / "meta/info.json").read_text())
    ds = LeRobotDataset("armkit/export-check", root=out)
    assert ds.meta.info["codebase_version"] == "v3.0", ds.meta.info["codebase_version"]
    assert ds.num_episodes == info["total_episodes"] == len(recordings), (ds.num_episodes, info)
    assert ds.num_frames == len(ds) == info["total_frames"], (ds.num_frames, len(ds), info)
    assert ds.fps == info["fps"], ds.fps
    start = 0
    for e, rec in enumerate(recordings):
        item = ds[start]
        assert int(item["episode_index"]) == e and int(item["frame_index"]) == 0, item
        state = item["observation.state"].numpy()
        want = first_state(rec)
        assert np.allclose(state, want, atol=1e-6), (e, state, want)
        assert item["action"].shape == (4,), item["action"].shape
        assert isinstance(item["task"], str) and item["task"], item["task"]
        if "observation.images.wrist" in info["features"]:
            img = item["observation.images.wrist"]
            h, w, _ = info["features"]["observation.images.wrist"]["shape"]
            assert tuple(img.shape) == (3, h, w), img.shape
        start += int(ds.meta.episodes[e]["length"])
    last = ds[len(ds) - 1]
    assert int(last["index"]) == len(ds) - 1
    print(f"lerobot-check: {out}: {ds.num_episodes} episodes, {ds.num_frames} frames at {ds.fps} fps: loaded by LeRobot {__import__('lerobot').__version__}, values match")
    return 0


if __name__ == "__main__":
    sys.exit(main())
