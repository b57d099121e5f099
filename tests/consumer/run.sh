#!/usr/bin/env bash
# Consumers link as they are: install the build into a fresh prefix, then build and run
# tests/consumer/consumer.c (a C-only program) four ways:
#   CMake project, bh07::bh07 and bh07::bh07_static;
#   the Python package, importing from the prefix with no BH07_LIBRARY;
#   plain cc with `pkg-config --cflags --libs bh07` (shared) and, against a prefix holding only
#   the static library (as an SDK for firmware would), `pkg-config --static`.
#   run.sh BUILD_DIR MODEL.gguf WORK_DIR
set -euo pipefail
build=$1 model=$2 work=$3
src=$(cd "$(dirname "$0")" && pwd)
rm -rf "$work"
mkdir -p "$work"
cmake --install "$build" --prefix "$work/prefix" >/dev/null
cmake -S "$src" -B "$work/cmake" -DCMAKE_PREFIX_PATH="$work/prefix" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$work/cmake" >/dev/null
LD_LIBRARY_PATH="$work/prefix/lib" "$work/cmake/consumer_shared" "$model"
"$work/cmake/consumer_static" "$model"
if readelf -d "$work/cmake/consumer_static" | grep 'libbh07' > /dev/null; then
  echo "consumer_static needs libbh07.so"; exit 1
fi

pc="$work/prefix/lib/pkgconfig"
cc -std=c99 "$src/consumer.c" -o "$work/pc_shared" $(PKG_CONFIG_PATH="$pc" pkg-config --cflags --libs bh07)
LD_LIBRARY_PATH="$work/prefix/lib" "$work/pc_shared" "$model"
cp -r "$work/prefix" "$work/static_prefix"
rm -f "$work/static_prefix"/lib/libbh07.so*
cc -std=c99 "$src/consumer.c" -o "$work/pc_static" \
  $(PKG_CONFIG_PATH="$work/static_prefix/lib/pkgconfig" pkg-config --static --cflags --libs bh07)
"$work/pc_static" "$model"
if readelf -d "$work/pc_static" | grep 'libbh07' > /dev/null; then
  echo "pc_static needs libbh07.so"; exit 1
fi
# The Python package cmake --install put beside the library finds it by itself (no BH07_LIBRARY).
env -u BH07_LIBRARY PYTHONPATH="$work/prefix/lib/python3/dist-packages" /usr/bin/python3 -c "
import sys, bh07
assert bh07.__file__.startswith('$work/prefix/'), bh07.__file__
m = bh07.Model(sys.argv[1]); s = m.session(n_threads=1); s.close(); m.close()
print('python package from the prefix:', bh07._lib._name)" "$model"
echo "consumers: 5 passed, 0 failed"
