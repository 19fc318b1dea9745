"""The `arm-cli` binary for the Python tests (the release one `make test` builds), and helpers."""

import json
import os
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

# The arm's topics, with their message types, in a run's recording and on its live page.
ARM_TOPICS = {
    "/robot_description": "std_msgs/msg/String",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/joint_commands": "sensor_msgs/msg/JointState",
    "/tip_pose": "geometry_msgs/msg/PoseStamped",
}


def arm_cli() -> Path:
    """The `arm-cli` binary these tests run: the release one that `make test` builds (or
    $ARM_CLI). Building a debug one here cost a clean clone minutes of compiling."""
    return Path(release_arm_cli())


def release_arm_cli() -> str:
    """The release `arm-cli` (as `make test` builds it before these tests), or $ARM_CLI;
    fails the test, naming the build command, when it is missing."""
    import pytest

    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    path = os.environ.get("ARM_CLI") or str(target / "release" / "arm-cli")
    if not Path(path).exists():
        pytest.fail(f"{path} not found: build it with `cargo build --release --bin arm-cli` or set ARM_CLI")
    return path


def run(*args: str, stdin: str | None = None, timeout: float = 120) -> str:
    """Run arm-cli with `args`, return its standard output; fail with its stderr."""
    proc = subprocess.run(
        [str(arm_cli()), *args],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPO,
    )
    assert proc.returncode == 0, f"arm-cli {' '.join(args)} failed: {proc.stderr}"
    return proc.stdout


def evaluate(qs) -> list:
    """arm-core's frames, mass matrix and gravity at configurations `qs` (via arm-cli)."""
    return json.loads(run("model", "eval", stdin=json.dumps([list(map(float, q)) for q in qs])))
