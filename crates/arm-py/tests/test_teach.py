"""Teach and replay from Python: the same tasks as `arm-cli teach` and `arm-cli replay`."""

from pathlib import Path

import pytest

import armcore


def test_a_taught_episode_replays_within_3_mm(tmp_path: Path) -> None:
    demo = str(tmp_path / "demo.mcap")
    t = armcore.run_task(
        "teach", task={"seconds": 4, "episodes": 2, "rate_hz": 50, "task_text": "wave"}, record=demo
    )
    episodes = t["episodes"]
    assert isinstance(episodes, list) and len(episodes) == 2
    # 4 s at 50 Hz, both ends read.
    assert [e["samples"] for e in episodes] == [201, 201]
    assert all(e["task"] == "wave" and e["tip_travel_mm"] > 50 for e in episodes)
    r = armcore.run_task("replay", task={"recording": demo, "episode": 1})
    assert r["task"] == "wave" and r["taught_samples"] == 201
    assert r["max_deviation_mm"] < 3.0
    assert abs(r["replay_seconds"] - 4.0) < 0.05


def test_a_follower_keeps_within_2_degrees_of_a_simulated_leader() -> None:
    r = armcore.run_task("follow", task={"seconds": 3, "task_text": "mirror"})
    assert r["cycles"] == 301 and r["task_text"] == "mirror", r
    assert r["tracking_worst_deg"] < 2.0 and len(r["tracking_max_deg"]) == 4, r
    assert r["latency"]["median_ms"] > 0, r
    with pytest.raises(ValueError, match="rate_hz"):
        armcore.run_task("follow", task={"rate_hz": 0})


def test_bad_teach_and_replay_settings_are_named(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        armcore.run_task("teach", task={"rate_hz": -1})
    with pytest.raises(ValueError, match="recording"):
        armcore.run_task("replay")
    missing = str(tmp_path / "none.mcap")
    with pytest.raises(ValueError, match="none.mcap"):
        armcore.run_task("replay", task={"recording": missing})
