#!/usr/bin/env bash
# Builds the libFuzzer harnesses (clang, ASan+UBSan, in build-fuzz/), makes their seed corpora
# with the converter and the reference checkpoint writer, and runs each harness.
#
#   bash tests/fuzz/run_fuzzers.sh [SECONDS_EACH]        # default 60 s per harness
#   bash tests/fuzz/run_fuzzers.sh --runs N              # N executions per harness instead
#
# Crashes, leaks, sanitizer reports and timeouts (> 10 s for one input) fail the script; crash
# inputs are left in build-fuzz/artifacts/. Each harness's corpus grows in build-fuzz/corpus/.
set -euo pipefail
cd "$(dirname "$0")/../.."

limit=(-max_total_time=60)
if [ "${1:-}" = "--runs" ]; then limit=(-runs="$2"); elif [ -n "${1:-}" ]; then limit=(-max_total_time="$1"); fi

pkgs=(clang cmake make libeigen3-dev libsuitesparse-dev libutf8proc-dev nlohmann-json3-dev python3 python3-torch python3-numpy)
missing=()
for p in "${pkgs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  apt-get update -q
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q "${missing[@]}"
fi

B=build-fuzz
CC=clang CXX=clang++ cmake -S . -B $B -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBH07_FUZZ=ON \
  -DBH07_SANITIZE=address,undefined -DBH07_BUILD_TESTS=OFF -DBH07_BUILD_EXAMPLES=OFF \
  -DBH07_WERROR=ON >/dev/null
cmake --build $B -j"$(nproc)" --target bh07-convert fuzz_gguf_buffer fuzz_gguf_file \
  fuzz_safetensors fuzz_config_json fuzz_image fuzz_tokenizer fuzz_torch_checkpoint
if [ ! -d $B/seeds ]; then
  rm -rf $B/seeds.partial
  /usr/bin/python3 tests/fuzz/make_seeds.py $B/bh07-convert $B/seeds.partial
  mv $B/seeds.partial $B/seeds
fi
mkdir -p $B/artifacts

export ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
# The image harness pushes every frame into both preprocessing modes.
export BH07_FUZZ_MODEL=$PWD/$B/seeds/gguf/micro_f32.gguf:$PWD/$B/seeds/micro_bicubic.gguf
run() {  # harness seed-dir max-len
  local name=$1 seeds=$2 max_len=$3 corpus=$B/corpus/$1
  mkdir -p "$corpus"
  echo "== $name (${limit[*]}, max_len $max_len)"
  # Single process; -rss_limit_mb bounds what one input may make the library take.
  local rc=0
  $B/tests/fuzz/$name "$corpus" "$B/seeds/$seeds" "${limit[@]}" -max_len="$max_len" \
    -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
    -artifact_prefix="$B/artifacts/$name-" >"$B/$name.log" 2>&1 || rc=$?
  grep -E "^(Done|stat::number_of_executed_units|stat::peak_rss)" "$B/$name.log" || true
  if [ $rc -ne 0 ]; then
    tail -60 "$B/$name.log"
    echo "$name FAILED (exit $rc; log $B/$name.log, inputs in $B/artifacts/)"
    exit 1
  fi
}
run fuzz_gguf_buffer gguf 65536
run fuzz_gguf_file gguf 65536
run fuzz_safetensors safetensors 16384
run fuzz_config_json config_json 4096
run fuzz_image image 4096
run fuzz_torch_checkpoint torch 8192
export BH07_FUZZ_TOKENIZER=$PWD/tests/fixtures/qwen3_296.tokenizer.json
run fuzz_tokenizer tokenizer 8192
echo "fuzzers: all passed"
