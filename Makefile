# Two entry points for a newcomer on Debian/Ubuntu (the Rust toolchain is assumed):
#   make circle   installs what is missing, then runs `arm-cli circle` on the simulated DTU arm
#   make test     installs what is missing, then runs every check and test
SHELL := /bin/bash
.DEFAULT_GOAL := circle

SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python

# Debian packages the build needs (OpenCV for arm-vision, libudev for serialport), the
# browser the live page is tested in (Chromium and its WebDriver) and ffmpeg (the camera
# video of `arm-cli export lerobot`, tested in tests/cli/export.rs).
APT_PKGS := pkg-config libudev-dev libopencv-dev clang libclang-dev chromium chromium-driver ffmpeg

# Crates that `cargo test` cannot link on their own (Python extension modules).
CARGO_TEST_EXCLUDE :=

.PHONY: lerobot-check circle test deps-system venv test-rust test-python test-wheel wheel lint bench-build fuzz-short fuzz cargo-fuzz soak

deps-system:
	@missing=""; for p in $(APT_PKGS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing:$$missing"; \
	  $(SUDO) apt-get update -qq && $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	fi

venv: $(VENV)/.installed
$(VENV)/.installed: requirements-dev.txt
	@$(PYTHON) -c 'import ensurepip, venv' 2>/dev/null || { \
	  echo "installing: python3-venv python3-pip"; \
	  $(SUDO) apt-get update -qq && $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv python3-pip; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements-dev.txt
	touch $@

circle: deps-system
	cargo run --release --bin arm-cli -- circle

# Every Rust stage of `make test` builds with the release profile, so that a clean clone
# compiles the workspace and its dependencies (and OpenCV's bindings) once for all of them,
# not once more unoptimised; overflow checks and debug assertions are exercised by the
# cargo-fuzz builds of `make fuzz-short`. A plain `cargo test` works too (unoptimised).
lint: deps-system
	cargo fmt --all -- --check
	cargo clippy --release --workspace --all-targets -- -D warnings

# The simulated hour (tests/cli/soak.rs) is `make soak`'s; here it is skipped.
test-rust: deps-system
	cargo test --release --workspace $(addprefix --exclude ,$(CARGO_TEST_EXCLUDE)) -- --skip soak

bench-build: deps-system
	cargo bench --workspace --no-run $(addprefix --exclude ,$(CARGO_TEST_EXCLUDE))

# armcore (crates/arm-py): build and install the extension into the venv, then its pytest
# suite (which also runs mypy.stubtest on the stubs). tests/python runs target/release/arm-cli
# as `cargo test --release --workspace` builds it (after test-rust: nothing to compile; a
# plain `cargo build --bin arm-cli` resolves other features and would build it again).
test-python: deps-system venv
	VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin develop --release -q -m crates/arm-py/Cargo.toml
	$(PY) -m pytest -q -p no:cacheprovider crates/arm-py/tests
	cargo test --release --workspace --no-run -q
	$(PY) -m pytest -q -p no:cacheprovider --durations=8 tests/python

# The cargo-fuzz targets of fuzz/ that need no OpenCV, for FUZZ_RUNS inputs each, from a
# fixed libFuzzer seed over the committed seeds (repeatable; the targets list: `cargo fuzz
# list` in fuzz/); `make fuzz` runs every target, the detector-settings one (OpenCV) too;
# a longer, open-ended run is `scripts/fuzz.sh SECONDS [TARGET...]`.
# mcap_recover is left out here: cargo-fuzz builds with overflow checks, and the mcap
# crate's (0.26) linear reader subtracts with overflow on a chunk whose records run past
# its declared size (release builds wrap, and `arm-cli recover` reports the damage); run
# it with `scripts/fuzz.sh SECONDS mcap_recover`.
FUZZ_RUNS ?= 30000
FUZZ_SKIP ?= mcap_recover
fuzz-short: deps-system cargo-fuzz
	FUZZ_RUNS=$(FUZZ_RUNS) FUZZ_SKIP="$(FUZZ_SKIP)" scripts/fuzz.sh

fuzz: deps-system cargo-fuzz
	FUZZ_RUNS=$(FUZZ_RUNS) FUZZ_SKIP="$(FUZZ_SKIP)" FUZZ_FEATURES=vision scripts/fuzz.sh

cargo-fuzz:
	@command -v cargo-fuzz >/dev/null || { echo "installing: cargo-fuzz"; cargo install cargo-fuzz --locked; }

# An hour of simulated circles, moves and probe touches on a faulty bus (tests/cli/soak.rs),
# optimised: about a minute of wall time. `ARM_SOAK_HOURS=10 make soak` goes longer.
soak: deps-system
	cargo test --release --workspace --test cli -- soak --nocapture

# The wheel of armcore (crates/arm-py) and its sdist, into dist/: one abi3 wheel for CPython
# >= 3.9, built without the vision part (no OpenCV), linked by zig against glibc 2.17 so that
# it is manylinux2014 (Debian 9 / Ubuntu 18.04 / CentOS 7 and later, as Pinocchio's and
# Robotics Toolbox's wheels); maturin checks the tag's symbol rules itself.
DIST ?= dist
wheel: deps-system venv
	rm -rf $(DIST)
	PATH="$(abspath $(VENV))/bin:$$PATH" VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin build --release -q \
	  -m crates/arm-py/Cargo.toml --no-default-features --features abi3 \
	  --zig --compatibility manylinux2014 --strip --out $(DIST)
	VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin sdist -m crates/arm-py/Cargo.toml --out $(DIST)

# The wheel alone in a fresh venv, without Rust or OpenCV: the README's Python example and
# an Otter grading example.
test-wheel: wheel
	PATH="$(abspath $(VENV))/bin:$$PATH" tests/wheel/run.sh $(DIST)

test: lint test-rust bench-build test-python test-wheel fuzz-short soak

# LeRobot's own loader (which needs torch, a few GB) on exports of simulated runs: its own
# venv, $(LEROBOT_VENV); not part of `make test`. scripts/lerobot_check.py checks the
# counts, the fps, and the state and action of chosen frames against the recordings: three
# taught episodes, then a circle and a move (commanded), then the camera as MP4 and, with
# ffmpeg hidden, as image frames.
LEROBOT_VENV ?= .venv-lerobot
LEROBOT_OUT ?= out/lerobot-check
$(LEROBOT_VENV)/.installed:
	$(PYTHON) -m venv $(LEROBOT_VENV)
	$(LEROBOT_VENV)/bin/python -m pip install -q --upgrade pip
	$(LEROBOT_VENV)/bin/python -m pip install -q lerobot mcap mcap-ros2-support
	touch $@

lerobot-check: deps-system $(LEROBOT_VENV)/.installed
	cargo build --release -p arm --bin arm-cli
	rm -rf $(LEROBOT_OUT) && mkdir -p $(LEROBOT_OUT)
	target/release/arm-cli teach --out $(LEROBOT_OUT)/taught.mcap --fast --episodes 3 --seconds 4 --task-text wave > /dev/null
	target/release/arm-cli circle --fast --record $(LEROBOT_OUT)/circle.mcap > /dev/null
	target/release/arm-cli move 150 0 120 --pitch 0 --fast --record $(LEROBOT_OUT)/move.mcap > /dev/null
	target/release/arm-cli probe --fast --record $(LEROBOT_OUT)/probe.mcap > /dev/null
	target/release/arm-cli export lerobot $(LEROBOT_OUT)/ds-taught $(LEROBOT_OUT)/taught.mcap
	$(LEROBOT_VENV)/bin/python scripts/lerobot_check.py $(LEROBOT_OUT)/ds-taught $(LEROBOT_OUT)/taught.mcap
	target/release/arm-cli export lerobot $(LEROBOT_OUT)/ds $(LEROBOT_OUT)/circle.mcap $(LEROBOT_OUT)/move.mcap
	$(LEROBOT_VENV)/bin/python scripts/lerobot_check.py $(LEROBOT_OUT)/ds $(LEROBOT_OUT)/circle.mcap $(LEROBOT_OUT)/move.mcap
	target/release/arm-cli export lerobot $(LEROBOT_OUT)/ds-video $(LEROBOT_OUT)/probe.mcap --fps 10
	$(LEROBOT_VENV)/bin/python scripts/lerobot_check.py $(LEROBOT_OUT)/ds-video $(LEROBOT_OUT)/probe.mcap
	env PATH=/nonexistent target/release/arm-cli export lerobot $(LEROBOT_OUT)/ds-frames $(LEROBOT_OUT)/probe.mcap --fps 10
	$(LEROBOT_VENV)/bin/python scripts/lerobot_check.py $(LEROBOT_OUT)/ds-frames $(LEROBOT_OUT)/probe.mcap
