"""Shared fixtures: the reference vectors in ``<repo root>/../shared/vectors`` (or
``$ARM_SHARED_DIR/vectors``), read at run time."""

import json
import os
import pathlib

import numpy as np
import pytest

REPO_ROOT = pathlib.Path(__file__).resolve().parents[3]


def shared_dir() -> pathlib.Path:
    env = os.environ.get("ARM_SHARED_DIR")
    return pathlib.Path(env) if env else REPO_ROOT.parent / "shared"


def load_vectors(name: str) -> dict:
    path = shared_dir() / "vectors" / name
    if not path.exists():
        pytest.fail(f"reference vectors not found at {path}; set ARM_SHARED_DIR to the shared/ folder")
    with open(path) as f:
        return json.load(f)


@pytest.fixture(scope="session")
def seed():
    return load_vectors("seed-problems.json")


@pytest.fixture(scope="session")
def dyn_vectors():
    return load_vectors("dynamics.json")


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


def random_q(rng, n):
    """Random configurations inside the DTU arm's joint limits, rad."""
    lo = np.array([-2.6, 0.0, -2.2, -2.2])
    hi = np.array([2.6, np.pi, 2.2, 2.2])
    return rng.uniform(lo, hi, size=(n, 4))
