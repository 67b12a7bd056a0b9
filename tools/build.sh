#!/usr/bin/env bash
# Build the catkin workspace .ws/ whose src/pr2_perception is a link to this checkout (the repository is the package).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
WS=${WS:-.ws}
VENV=${VENV:-.venv}
# The package folder links each top-level entry of the checkout, not the checkout itself: a link to the checkout
# would put .ws inside its own package and send rosrun's `find -L` round a loop (and onto build/ copies).
PKG="$WS/src/pr2_perception"
[ -L "$PKG" ] && rm "$PKG"
mkdir -p "$PKG"
find "$PKG" -maxdepth 1 -type l -delete
for entry in "$ROOT"/* "$ROOT"/.ci; do
  case "$(basename "$entry")" in results|__pycache__) continue ;; esac
  ln -sfn "$entry" "$PKG/$(basename "$entry")"
done
set +u; source /opt/ros/*/setup.bash 2>/dev/null || true; set -u
# cfg/Perception.cfg takes its parameters from perception/config.py, which catkin does not know it reads: when
# config.py is newer than the generated module, the generated files go, so a new pipeline parameter is never missing
# from perception_node's reconfigure server (it was: KeyError at start-up after an incremental build)
GENERATED="$WS/devel/lib/python3/dist-packages/pr2_perception/cfg/PerceptionConfig.py"
if [ -f "$GENERATED" ] && [ src/pr2_perception/perception/config.py -nt "$GENERATED" ]; then
  rm -f "$GENERATED" "$WS/devel/include/pr2_perception/PerceptionConfig.h"
  touch cfg/Perception.cfg
fi
cd "$WS"
# --force-cmake: scripts/ and test/*.test are globbed at configure time, so new files need a fresh configure.
# The venv's python (Debian's 3.x plus PyPI extras) generates the messages and is the interpreter of the node relays.
catkin_make --force-cmake -DPYTHON_EXECUTABLE="$ROOT/$VENV/bin/python3" -DCATKIN_ENABLE_TESTING=ON >"$ROOT/$WS/build.log" 2>&1 \
  || { tail -n 40 "$ROOT/$WS/build.log"; echo "[build] catkin_make failed (log: $WS/build.log)"; exit 1; }
echo "[build] workspace built: $WS/devel"
