#!/usr/bin/env bash
# The main job on a fresh Debian machine (as root): install what is missing, build, synthesise a
# demo model (the `wide` preset: real widths, 2 layers per stack) and run the example control loop.
#   bash examples/run_demo.sh [PRESET]      PRESET: tiny | wide (default) | full (10 GB of f32)
set -euo pipefail
cd "$(dirname "$0")/.."
preset=${1:-wide}

pkgs=(cmake g++ make libeigen3-dev libsuitesparse-dev libutf8proc-dev nlohmann-json3-dev)
missing=()
for p in "${pkgs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  apt-get update -q
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q "${missing[@]}"
fi

cmake -S . -B build-demo -DCMAKE_BUILD_TYPE=Release -DBH07_BUILD_TESTS=OFF
cmake --build build-demo -j"$(nproc)"
model=build-demo/demo-$preset.gguf
[ -f "$model" ] || ./build-demo/bh07-convert --random "$preset" "$model" --seed 1
./build-demo/examples/c/bh07_control_loop "$model" --threads "$(nproc)" --steps 3
