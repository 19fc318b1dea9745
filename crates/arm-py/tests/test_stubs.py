"""The hand-written stubs match the native module (mypy.stubtest) and ship with py.typed."""

import pathlib
import subprocess
import sys

import armcore


def test_stubtest_passes(tmp_path):
    # Run outside the source tree so that the installed package is the one checked.
    r = subprocess.run([sys.executable, "-m", "mypy.stubtest", "armcore"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr


def test_py_typed_and_stub_files_are_installed():
    pkg = pathlib.Path(armcore.__file__).parent
    assert (pkg / "py.typed").exists()
    assert (pkg / "_armcore.pyi").exists()
