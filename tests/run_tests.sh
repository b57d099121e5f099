#!/usr/bin/env bash
# The whole test suite on a fresh Debian machine (as root): installs what is missing, builds with
# -Werror, runs every ctest label (unit, c99, parity, slow, python), then the unit and C API tests
# again under AddressSanitizer+UndefinedBehaviorSanitizer and under ThreadSanitizer, and the
# fuzzers for a short budget each and the kernel tests cross-built for aarch64 under qemu-user.
set -euo pipefail
cd "$(dirname "$0")/.."

pkgs=(cmake g++ make binutils libeigen3-dev libsuitesparse-dev libutf8proc-dev nlohmann-json3-dev libgtest-dev googletest
      python3 python3-torch python3-numpy python3-pytest python3-pil libopenblas0-pthread
      libbenchmark-dev libopenblas-dev g++-aarch64-linux-gnu qemu-user clang pkg-config
      libhdf5-dev python3-h5py python3-matplotlib python3-venv python3-pip python3-setuptools
      python3-wheel cargo)
missing=()
for p in "${pkgs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
# Node.js and npm only fetch the tokenizer test's reference (Hugging Face's tokenizers binding):
# any node/npm on the PATH will do (nodesource's nodejs carries npm; Debian splits them).
command -v node >/dev/null 2>&1 || missing+=(nodejs)
command -v npm >/dev/null 2>&1 || missing+=(npm)
if [ ${#missing[@]} -gt 0 ]; then
  apt-get update -q
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q "${missing[@]}"
fi

jobs=$(nproc)
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DBH07_WERROR=ON -DPython3_EXECUTABLE=/usr/bin/python3
cmake --build build -j"$jobs"
ctest --test-dir build --output-on-failure -j2 --timeout 1800

# Sanitizers on the tiny model (the wide and parity runs are too slow under them and add nothing
# the tiny ones do not exercise).
cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBH07_WERROR=ON \
  -DBH07_SANITIZE=address,undefined -DBH07_BUILD_EXAMPLES=OFF
cmake --build build-asan -j"$jobs"
# (the chunker's soak: 10^5 of its 10^6 ticks under the sanitizers, which run it ~5x slower)
BH07_CHUNKER_SOAK_TICKS=100000 ASAN_OPTIONS=detect_leaks=1 ctest --test-dir build-asan -L "unit|c99" -LE "slow|parity|python" \
  --output-on-failure -j2

cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBH07_WERROR=ON \
  -DBH07_SANITIZE=thread -DBH07_BUILD_EXAMPLES=OFF
cmake --build build-tsan -j"$jobs" --target bh07_api_c99_test bh07_train_c99_test bh07-train bh07-convert bh07_unit_tests
BH07_CHUNKER_SOAK_TICKS=20000 TSAN_OPTIONS=halt_on_error=1 ctest --test-dir build-tsan -R "make_tiny|api_c99_tiny$|train_c99_tiny|train_cli|Session|ThreadPool|Gemm|ApiLifetime|Chunker" \
  --output-on-failure
# libFuzzer harnesses (clang, ASan+UBSan): GGUF from a file and from memory, safetensors,
# config.json and camera frames, a short fixed budget each (the long runs: see tests/fuzz/).
bash tests/fuzz/run_fuzzers.sh 20

# The kernels on another architecture: aarch64 (NEON, sdot and the portable path), run under
# qemu-user.
cmake -S tests/cross -B build-aarch64 -DCMAKE_TOOLCHAIN_FILE="$PWD/cmake/aarch64-linux-gnu.cmake"
cmake --build build-aarch64 -j"$jobs"
qemu-aarch64 build-aarch64/bh07_kernel_tests
# and the narrower AArch64 paths through matmul: NEON f32 with the portable int8 tiles, and portable.
BH07_KERNEL=neon qemu-aarch64 build-aarch64/bh07_kernel_tests
BH07_KERNEL=generic qemu-aarch64 build-aarch64/bh07_kernel_tests

echo "bh07: all test stages passed"
