#!/usr/bin/env bash
# The Python package as a user installs it: `pip install` (offline, Debian's setuptools, into a
# venv that sees Debian's numpy and pytest), then its test suite against that installed copy.
#   run.sh WORK_DIR [pytest args...]   (BH07_LIBRARY and BH07_TEST_MODELS set by ctest)
set -euo pipefail
work=$1
shift
src=$(cd "$(dirname "$0")/.." && pwd)
rm -rf "$work"
mkdir -p "$work/src"
cp -r "$src/bh07" "$src/setup.py" "$work/src/"  # pip's build files stay out of the source tree
rm -rf "$work/src/bh07/__pycache__"
/usr/bin/python3 -m venv --system-site-packages "$work/venv"
"$work/venv/bin/pip" install -q --no-index --no-build-isolation --disable-pip-version-check "$work/src"
cd "$work"  # the installed package, not the source folder, is what imports
"$work/venv/bin/python" -c "import bh07, sys; assert bh07.__file__.startswith(sys.prefix), bh07.__file__"
exec "$work/venv/bin/python" -m pytest -q -p no:cacheprovider "$src/tests" "$@"
