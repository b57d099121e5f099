#!/usr/bin/env bash
# The main job on a fresh Debian machine (as root): install what is missing, build the runtime and
# the trainer, record the toy task's expert demonstrations (examples/toy_task/), train a small
# Being-H0.7 policy on them with bh07-train, and drive the simulated robot with it in closed loop
# through libbh07's Python binding, writing a filmstrip of one rollout; then again with a simulated
# inference latency, naive chunking against the asynchronous chunker. The trained policy is
# cached in build-demo/toy/: a second run only evaluates it.
#   bash examples/run_demo.sh                the toy policy (STEPS=N to train longer or shorter)
#   bash examples/run_demo.sh PRESET         instead: a random PRESET model (tiny | wide | full,
#                                            the last ~10 GB of f32) through the C control loop
set -euo pipefail
cd "$(dirname "$0")/.."
preset=${1:-toy}

pkgs=(cmake g++ make libeigen3-dev libsuitesparse-dev libutf8proc-dev nlohmann-json3-dev)
[ "$preset" = toy ] && pkgs+=(libhdf5-dev python3 python3-numpy python3-h5py python3-matplotlib)
missing=()
for p in "${pkgs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  apt-get update -q
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q "${missing[@]}"
fi

cmake -S . -B build-demo -DCMAKE_BUILD_TYPE=Release -DBH07_BUILD_TESTS=OFF
cmake --build build-demo -j"$(nproc)"

if [ "$preset" != toy ]; then
  model=build-demo/demo-$preset.gguf
  [ -f "$model" ] || ./build-demo/bh07-convert --random "$preset" "$model" --seed 1
  ./build-demo/examples/c/bh07_control_loop "$model" --threads "$(nproc)" --steps 3
  exit 0
fi

toy=examples/toy_task
out=build-demo/toy
steps=${STEPS:-4000}
mkdir -p "$out"
policy=$out/policy_$steps.gguf
if [ ! -f "$policy" ]; then
  [ -f "$out/demos.hdf5" ] || /usr/bin/python3 $toy/record.py "$out/demos.hdf5" --episodes 1000
  ./build-demo/bh07-convert --random toy "$out/init.gguf" --seed 1 --quiet \
    --tokenizer tests/fixtures/qwen3_296.tokenizer.json
  rm -f "$out/steps.jsonl"
  # One compute thread: this model is too small to gain from a second one (on a 2-core Xeon,
  # 15.2 steps/s with 1 against 10.3 with 2), and the data loader's thread takes the other core.
  ./build-demo/bh07-train --model "$out/init.gguf" --data "hdf5:$out/demos.hdf5" \
    --map $toy/mapping.txt --steps "$steps" --batch 16 --lr 1e-3 --threads 1 \
    --log "$out/steps.jsonl" --save "$out/state.gguf" 2>&1 | awk 'NR <= 4 || /step [0-9]*000\// || /saved/'
  ./build-demo/bh07-train export "$out/state.gguf" "$policy"
fi
BH07_LIBRARY=build-demo/libbh07.so.1 /usr/bin/python3 $toy/evaluate.py "$policy" --episodes 100 \
  --filmstrip "$out/rollout.png"
/usr/bin/python3 $toy/evaluate.py --baselines --episodes 1000  # cheap: a tighter floor and ceiling
# The same policy with 60 ms of inference latency at 50 Hz: naive chunking against the asynchronous
# chunker (examples/toy_task/seams.py; the README's "Asynchronous chunking" has the numbers).
BH07_LIBRARY=build-demo/libbh07.so.1 /usr/bin/python3 $toy/seams.py "$policy" --episodes 100
echo "filmstrip of the first episode: $out/rollout.png"
