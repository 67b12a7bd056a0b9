#!/usr/bin/env bash
# Run the test suite (default: everything under test/) with the project environment. rostest files run through
# test/integration/test_rostest.py, so pytest's summary line counts them too. Exit code: pytest's.
set -uo pipefail
cd "$(dirname "$0")/.."
source tools/env.sh
# a port of our own for anything that needs a master, so a user's roscore on 11311 is left alone
export ROS_PORT=${ROS_PORT:-$((20000 + RANDOM % 20000))}
export ROS_MASTER_URI="http://127.0.0.1:$ROS_PORT"
mkdir -p "$ROS_HOME"
# the linter first (ruff.toml): a lint error fails the run before any test
ruff check --quiet . || { echo "[test] ruff check failed (run: source tools/env.sh && ruff check --fix .)"; exit 1; }
exec python3 -m pytest -p no:cacheprovider -q "${@:-test}"
