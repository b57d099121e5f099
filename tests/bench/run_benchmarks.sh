#!/usr/bin/env bash
# The benchmarks on a fresh Debian machine (as root): installs what is missing, builds (Release,
# into build-bench), then prints the GEMM table against OpenBLAS (bh07_gemm_bench: the machine's
# ceilings, every weight type on the `wide` shapes) and the end-to-end table against PyTorch eager
# (e2e_bench.py: `wide` with --layers per stack, baselines (a) and (b)), each ending with a line of
# ratios, then the training step against PyTorch autograd (train_bench.py). With --full it also converts the `full` model (--random, ~16 GB of files for f32, q8_0
# and q4_0 under build-bench/full) and prints its phases, weights, arena and peak RSS per type.
#   bash tests/bench/run_benchmarks.sh [--full] [--threads N] [--layers L] [--reps R]
set -euo pipefail
cd "$(dirname "$0")/../.."
full=0 threads=2 layers=4 reps=5
while [ $# -gt 0 ]; do
  case "$1" in
    --full) full=1 ;;
    --threads) threads=$2; shift ;;
    --layers) layers=$2; shift ;;
    --reps) reps=$2; shift ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
  shift
done

pkgs=(cmake g++ make libeigen3-dev libsuitesparse-dev libutf8proc-dev nlohmann-json3-dev libgtest-dev googletest python3
      python3-torch python3-numpy libopenblas0-pthread libbenchmark-dev libopenblas-dev time)
missing=()
for p in "${pkgs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  apt-get update -q
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q "${missing[@]}"
fi

cmake -S . -B build-bench -DCMAKE_BUILD_TYPE=Release -DPython3_EXECUTABLE=/usr/bin/python3 \
  -DBH07_BUILD_EXAMPLES=OFF
cmake --build build-bench -j"$(nproc)" --target bh07_gemm_bench bh07_e2e_bench bh07-convert bh07-train

build-bench/tests/bench/bh07_gemm_bench --threads "$threads"
/usr/bin/python3 tests/bench/e2e_bench.py --build build-bench --layers "$layers" --reps "$reps" \
  --threads "$threads"
# Training: bh07-train against PyTorch autograd eager on `wide` with 2 layers per stack.
/usr/bin/python3 tests/bench/train_bench.py --build build-bench --layers 2 --threads "$threads"

if [ "$full" = 1 ]; then
  mkdir -p build-bench/full
  for t in f32 q8_0 q4_0; do
    m=build-bench/full/full_$t.gguf
    [ -f "$m" ] || build-bench/bh07-convert --random full "$m" --seed 1 --type "$t"
    echo "full $t: file $(stat -c %s "$m") bytes"
    build-bench/tests/bench/bh07_e2e_bench "$m" --threads "$threads" --reps "$reps"
  done
fi
