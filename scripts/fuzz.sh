#!/usr/bin/env bash
# Run each cargo-fuzz target of fuzz/ for a fixed time, then print every target's runs
# and executions per second.
#   scripts/fuzz.sh [SECONDS] [TARGET...]      (default: $FUZZ_SECONDS or 20 s, every target)
# `make fuzz-short` runs this at 20 s a target (part of `make test`); a longer run, e.g.
# `scripts/fuzz.sh 3600 mcap_recover`, goes deeper. New inputs go to fuzz/corpus/TARGET
# (not committed); the committed seeds in fuzz/seeds/TARGET are read, never written.
# A crash stops the script with the input saved under fuzz/artifacts/TARGET.
# Works on the stable toolchain (RUSTC_BOOTSTRAP=1 unlocks the sanitizer flags cargo-fuzz
# needs). Needs cargo-fuzz (`cargo install cargo-fuzz`; the Makefile installs it).
# FUZZ_RUNS=N instead runs N inputs a target from libFuzzer's seed 1 over the committed seeds
# alone, the same every time (what `make fuzz-short` does, so that a test run is repeatable).
# FUZZ_SKIP="A B" leaves targets out of the default list.
# FUZZ_MAX_LEN caps the input length (default: libFuzzer's, from the seeds, at least 4096).
# FUZZ_FEATURES="vision" builds the targets that need OpenCV too (`make fuzz`); without it
# only the targets whose `required-features` are met are built and run (`make fuzz-short`).
set -euo pipefail
cd "$(dirname "$0")/.."
secs="${1:-${FUZZ_SECONDS:-20}}"
shift || true
command -v cargo-fuzz >/dev/null || { echo "cargo-fuzz is missing: cargo install cargo-fuzz" >&2; exit 1; }
export RUSTC_BOOTSTRAP=1
targets=("$@")
features="${FUZZ_FEATURES:-}"
if [ ${#targets[@]} -eq 0 ]; then
  # Every target whose required features are among $features, less FUZZ_SKIP.
  mapfile -t targets < <(cd fuzz && cargo metadata --no-deps --format-version 1 --offline 2>/dev/null |
    python3 -c '
import json, sys
have = set(sys.argv[1].split()); skip = set(sys.argv[2].split())
for t in json.load(sys.stdin)["packages"][0]["targets"]:
    if "bin" in t["kind"] and set(t.get("required-features", [])) <= have and t["name"] not in skip:
        print(t["name"])' "$features" "${FUZZ_SKIP:-}")
fi
[ ${#targets[@]} -gt 0 ] || { echo "no fuzz target to run" >&2; exit 1; }
feat=()
[ -n "$features" ] && feat=(--features "$features")
extra=()
[ -n "${FUZZ_MAX_LEN:-}" ] && extra+=("-max_len=$FUZZ_MAX_LEN")
# One build for every target, before any clock starts.
cargo fuzz build --fuzz-dir fuzz "${feat[@]}"
log=$(mktemp)
trap 'rm -f "$log"' EXIT
summary=()
total=0
for t in "${targets[@]}"; do
  if [ -n "${FUZZ_RUNS:-}" ]; then echo "== fuzz target $t: $FUZZ_RUNS runs"; else echo "== fuzz target $t for ${secs}s"; fi
  if [ -n "${FUZZ_RUNS:-}" ]; then
    # Reproducible: the same runs from the same seed over the committed seeds only.
    corpus=$(mktemp -d)
    dirs=("$corpus")
    limits=(-seed=1 -runs="$FUZZ_RUNS")
  else
    mkdir -p "fuzz/corpus/$t"
    dirs=("fuzz/corpus/$t")
    limits=(-max_total_time="$secs")
  fi
  [ -d "fuzz/seeds/$t" ] && dirs+=("fuzz/seeds/$t")
  # A damaged MCAP record can declare a string of up to 4 GiB (a u32 length prefix); the
  # mcap crate reserves that much address space, untouched, before it finds the record too
  # short and returns an error. libFuzzer's 2 GB malloc limit would call that an out-of-
  # memory; the 2 GB limit on memory actually used (-rss_limit_mb) still holds.
  [ "$t" = mcap_recover ] && limits+=("-malloc_limit_mb=4608")
  if ! cargo fuzz run --fuzz-dir fuzz "${feat[@]}" "$t" "${dirs[@]}" -- \
      -print_final_stats=1 "${limits[@]}" "${extra[@]}" 2>"$log"; then
    tail -n 40 "$log" >&2
    echo "fuzz target $t failed; the input is in fuzz/artifacts/$t" >&2
    exit 1
  fi
  [ -n "${FUZZ_RUNS:-}" ] && rm -rf "$corpus"
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo 0)
  rate=$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo 0)
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -n 1 | grep -o '[0-9]*' || echo 0)
  summary+=("$(printf '%-20s %12s runs %9s exec/s  cov %s' "$t" "$runs" "$rate" "$cov")")
  total=$((total + runs))
done
printf '%s\n' "${summary[@]}"
each=${FUZZ_RUNS:+$FUZZ_RUNS runs}
echo "all ${#targets[@]} fuzz targets ran ${each:-${secs}s} each without a crash: $total runs in all"
