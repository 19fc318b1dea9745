"""The task examples (examples/trace.py, examples/rings.py) run on armcore's kit and give
their figure within the bound measured over ten seeded scenes (BENCHMARKS.md), with margin."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

armcore = pytest.importorskip("armcore")
if not armcore.HAS_VISION:
    pytest.skip("armcore without its vision part", allow_module_level=True)

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run_example(name: str, seed: int) -> str:
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), str(seed)], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


@pytest.mark.parametrize("seed", [1, 7])
def test_trace_follows_the_drawn_line(seed: int) -> None:
    out = run_example("trace.py", seed)
    m = re.search(r"(\d+) points found, (\d+) tips: max ([\d.]+) mm, rms ([\d.]+) mm", out)
    assert m, out
    points, tips, worst, rms = int(m[1]), int(m[2]), float(m[3]), float(m[4])
    # A 50 mm chord's line, seeds a pen width (1.5 mm) apart; 20 mm/s at 100 Hz.
    assert points >= 30 and tips >= 250, out
    # Ten seeds measured max 0.72..0.98 mm, rms 0.32..0.37 mm.
    assert worst < 1.5 and rms < 0.6, out


@pytest.mark.parametrize("seed", [1, 7])
def test_rings_touches_every_centre(seed: int) -> None:
    out = run_example("rings.py", seed)
    m = re.search(r"(\d+) found, (\d+) of (\d+) touched: max ([\d.]+) mm, mean ([\d.]+) mm", out)
    assert m, out
    found, hit, drawn, worst = int(m[1]), int(m[2]), int(m[3]), float(m[4])
    assert found == drawn == hit == 3, out
    # Ten seeds measured max 0.31..1.08 mm.
    assert worst < 1.5, out
