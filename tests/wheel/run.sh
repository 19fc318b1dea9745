#!/usr/bin/env bash
# The wheel as a student or a grader gets it: a fresh venv, only the wheel (numpy and
# otter-grader from the package index), no Rust toolchain on PATH and no OpenCV within reach
# (no pkg-config path, no include paths, binary packages only). Runs the README's Python
# example and an Otter grading example, checks the vision stand-ins, and prints the figures.
#   usage: tests/wheel/run.sh DIST_DIR [AUDITWHEEL]
set -euo pipefail
dist=$(cd "${1:?usage: run.sh DIST_DIR [AUDITWHEEL]}" && pwd)
auditwheel=${2:-auditwheel}
repo=$(cd "$(dirname "$0")/../.." && pwd)

shopt -s nullglob
wheels=("$dist"/armcore-*-abi3-manylinux*_x86_64.whl)
sdists=("$dist"/armcore-*.tar.gz)
[ ${#wheels[@]} -eq 1 ] || { echo "expected one abi3 manylinux wheel in $dist, found ${#wheels[@]}"; exit 1; }
[ ${#sdists[@]} -eq 1 ] || { echo "expected one sdist in $dist, found ${#sdists[@]}"; exit 1; }
wheel=${wheels[0]}
echo "wheel: $(basename "$wheel"), $(du -k "$wheel" | cut -f1) KiB; sdist: $(basename "${sdists[0]}")"
"$auditwheel" show "$wheel"

# Nothing beyond the manylinux baseline: no grafted libraries, no OpenCV.
python3 - "$wheel" <<'PY'
import sys, zipfile
names = zipfile.ZipFile(sys.argv[1]).namelist()
extra = [n for n in names if ".libs/" in n or "opencv" in n.lower()]
assert not extra, f"the wheel carries libraries: {extra}"
PY

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# manylinux2014: the tag, and no versioned glibc symbol newer than 2.17 in the extension
# (what a CentOS 7-era loader would refuse), read from its dynamic symbol table.
case "$(basename "$wheel")" in
  *manylinux2014_x86_64*|*manylinux_2_17_x86_64*) ;;
  *) echo "the wheel is not tagged manylinux2014: $(basename "$wheel")"; exit 1 ;;
esac
python3 - "$wheel" "$work" <<'PY'
import re, subprocess, sys, zipfile
z = zipfile.ZipFile(sys.argv[1])
sos = [n for n in z.namelist() if n.endswith(".so")]
assert sos, "no extension module in the wheel"
newest = (0, 0)
for n in sos:
    path = z.extract(n, sys.argv[2])
    syms = subprocess.run(["objdump", "-T", path], check=True, capture_output=True, text=True).stdout
    for major, minor in re.findall(r"GLIBC_(\d+)\.(\d+)", syms):
        newest = max(newest, (int(major), int(minor)))
assert newest <= (2, 17), f"the extension needs glibc {newest[0]}.{newest[1]}, manylinux2014 allows 2.17"
print(f"newest glibc symbol version in the extension: {newest[0]}.{newest[1]} (manylinux2014: at most 2.17)")
PY
# PATH without the Rust toolchain; pkg-config, compilers' include paths and OpenCV's probe
# pointed at nothing.
clean_path=""
IFS=: read -ra dirs <<<"$PATH"
for d in "${dirs[@]}"; do
  [ -x "$d/cargo" ] || [ -x "$d/rustc" ] || [ -x "$d/maturin" ] || clean_path="$clean_path${clean_path:+:}$d"
done
run_clean() {
  env -u CARGO_HOME -u RUSTUP_HOME -u VIRTUAL_ENV PATH="$clean_path" PKG_CONFIG_LIBDIR=/nonexistent \
    PKG_CONFIG_PATH= CPATH= C_INCLUDE_PATH= CPLUS_INCLUDE_PATH= OPENCV_INCLUDE_PATHS=/nonexistent \
    OPENCV_LINK_PATHS=/nonexistent PIP_ONLY_BINARY=:all: "$@"
}
if run_clean bash -c 'command -v cargo || command -v rustc' >/dev/null; then
  echo "cargo or rustc is still on the cleaned PATH"; exit 1
fi

python3 -m venv "$work/venv"
py="$work/venv/bin/python"
run_clean "$py" -m pip install -q --upgrade pip
t0=$(date +%s.%N)
run_clean "$py" -m pip install -q "$wheel"
t1=$(date +%s.%N)
run_clean "$py" -m pip install -q otter-grader
cd "$work"

run_clean "$py" - "$work/venv" <<'PY'
import sys, time
t = time.perf_counter()
import numpy
t_numpy = time.perf_counter() - t
t = time.perf_counter()
import armcore
t_armcore = time.perf_counter() - t
assert armcore.__file__.startswith(sys.argv[1]), f"armcore came from {armcore.__file__}, not the wheel"
assert not armcore.HAS_VISION
try:
    armcore.detect(numpy.zeros((4, 4, 3), numpy.uint8))
except ImportError as e:
    assert "pip install" in str(e) and "libopencv-dev" in str(e), str(e)
else:
    raise AssertionError("detect ran in a build without vision")
m = armcore.ArmModel.dtu()
assert "<table" in m._repr_html_()
p = armcore.plan()
assert "deviation" in p._repr_html_()
print(f"import numpy {t_numpy * 1e3:.0f} ms, then import armcore {t_armcore * 1e3:.0f} ms")
PY

# The README's Python example, as written there.
python3 - "$repo/README.md" "$work/readme_example.py" <<'PY'
import re, sys
text = open(sys.argv[1]).read()
blocks = re.findall(r"```python\n(.*?)```", text, re.S)
assert blocks, "no Python example in the README"
open(sys.argv[2], "w").write(blocks[0])
PY
t2=$(date +%s.%N)
run_clean "$py" "$work/readme_example.py"
t3=$(date +%s.%N)
run_clean "$py" "$repo/tests/wheel/grade_otter.py"
python3 -c "print(f'install of the wheel (with numpy) {$t1 - $t0:.1f} s; README example {$t3 - $t2:.2f} s')"
