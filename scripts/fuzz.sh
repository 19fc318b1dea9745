#!/usr/bin/env bash
# Run each cargo-fuzz target of fuzz/ for a fixed time (default 60 s each).
#   scripts/fuzz.sh [SECONDS] [TARGET...]
# Works on the stable toolchain (RUSTC_BOOTSTRAP=1 unlocks the sanitizer flags cargo-fuzz
# needs). Needs cargo-fuzz: `cargo install cargo-fuzz`. Not part of `make test`.
set -euo pipefail
cd "$(dirname "$0")/.."
secs="${1:-60}"
shift || true
command -v cargo-fuzz >/dev/null || { echo "cargo-fuzz is missing: cargo install cargo-fuzz" >&2; exit 1; }
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  mapfile -t targets < <(cd fuzz && RUSTC_BOOTSTRAP=1 cargo fuzz list)
fi
for t in "${targets[@]}"; do
  echo "== fuzz target $t for ${secs}s"
  mkdir -p "fuzz/corpus/$t"
  RUSTC_BOOTSTRAP=1 cargo fuzz run --fuzz-dir fuzz "$t" "fuzz/corpus/$t" -- -max_total_time="$secs" -max_len=1024
done
echo "all fuzz targets ran ${secs}s without a crash"
