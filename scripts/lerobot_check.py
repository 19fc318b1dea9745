"""Load an `arm-cli export lerobot` dataset with LeRobot's own loader and check it.

Usage: python scripts/lerobot_check.py OUT_DIR RECORDING.mcap...  (run by `make lerobot-check`
in its own venv, .venv-lerobot: LeRobot needs torch). The recordings are read here on their
own (the `mcap` package): their episodes (the `/episode` marks, or the whole file) and their
/joint_states. Checks the counts against the recordings, and, when the dataset's fps is the
recordings' sampling rate, the state and action of the first, middle and last frame of every
episode against the samples themselves; otherwise each episode's first frame.
"""

import json
import sys
from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def episodes(path: Path) -> list[tuple[str, list[tuple[int, np.ndarray]], dict[int, np.ndarray]]]:
    """[(task, [(stamp, state)], {stamp: command})] per episode of the recording."""
    states, commands, marks = [], {}, []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, ch, m, msg in reader.iter_decoded_messages(log_time_order=True):
            if ch.topic == "/joint_states":
                states.append((m.log_time, np.asarray(msg.position[:4], dtype=np.float32)))
            elif ch.topic == "/joint_commands":
                commands[m.log_time] = np.asarray(msg.position[:4], dtype=np.float32)
            elif ch.topic == "/episode":
                marks.append((m.log_time, json.loads(msg.data)))
    if not marks:
        return [("", states, commands)]
    out = []
    starts = [(t, e) for t, e in marks if e["event"] == "start"]
    ends = [t for t, e in marks if e["event"] == "end"]
    for (t0, e), t1 in zip(starts, ends):
        out.append((e["task"], [s for s in states if t0 <= s[0] <= t1], commands))
    return out


def main() -> int:
    out = Path(sys.argv[1])
    recordings = [Path(p) for p in sys.argv[2:]]
    eps = [e for r in recordings for e in episodes(r)]
    info = json.loads((out / "meta/info.json").read_text())
    ds = LeRobotDataset("armkit/export-check", root=out)
    assert ds.meta.info["codebase_version"] == "v3.0", ds.meta.info["codebase_version"]
    assert ds.num_episodes == info["total_episodes"] == len(eps), (ds.num_episodes, info, len(eps))
    assert ds.num_frames == len(ds) == info["total_frames"], (ds.num_frames, len(ds), info)
    assert ds.fps == info["fps"], ds.fps
    start, checked = 0, 0
    for k, (task, states, commands) in enumerate(eps):
        n = int(ds.meta.episodes[k]["length"])
        rate = (len(states) - 1) / ((states[-1][0] - states[0][0]) / 1e9)
        exact = abs(rate - ds.fps) < 1e-6 * ds.fps
        if exact:
            assert n == len(states), (k, n, len(states))
        for f in ([0, n // 2, n - 1] if exact else [0]):
            item = ds[start + f]
            assert int(item["episode_index"]) == k and int(item["frame_index"]) == f, item
            stamp, want = states[f]
            assert np.allclose(item["observation.state"].numpy(), want, atol=1e-6), (k, f, item, want)
            act = commands.get(stamp, want)
            assert np.allclose(item["action"].numpy(), act, atol=1e-6), (k, f, item["action"], act)
            if task:
                assert item["task"] == task, (item["task"], task)
            if "observation.images.wrist" in info["features"]:
                h, w, _ = info["features"]["observation.images.wrist"]["shape"]
                assert tuple(item["observation.images.wrist"].shape) == (3, h, w)
            checked += 1
        start += n
    assert int(ds[len(ds) - 1]["index"]) == len(ds) - 1
    print(f"lerobot-check: {out}: {ds.num_episodes} episodes, {ds.num_frames} frames at {ds.fps} fps, "
          f"{checked} frames checked against the recordings: loaded by LeRobot "
          f"{__import__('lerobot').__version__}, values match")
    return 0


if __name__ == "__main__":
    sys.exit(main())
