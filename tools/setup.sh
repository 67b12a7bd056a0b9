#!/usr/bin/env bash
# Install whatever is missing for pr2_perception on Debian 12 or 13, idempotently:
#   1. Debian packages (ROS 1, numpy stack, python-pcl where the release has it) via apt, through sudo when not root;
#   2. a venv from /usr/bin/python3 with --system-site-packages for the pinned PyPI packages, never replacing
#      Debian's numpy/scipy/scikit-learn (the compiled Debian packages are built against them).
# A second run only checks (a few seconds).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}

log() { echo "[setup] $*"; }
pkgs_in() { sed -e 's/#.*//' -e '/^[[:space:]]*$/d' "$1"; }
is_installed() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q 'install ok installed'; }

SUDO=""
if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi

missing=()
for p in $(pkgs_in deps/apt.txt); do is_installed "$p" || missing+=("$p"); done
optional_missing=()
for p in $(pkgs_in deps/apt-optional.txt); do is_installed "$p" || optional_missing+=("$p"); done

if [ ${#missing[@]} -gt 0 ] || [ ${#optional_missing[@]} -gt 0 ]; then
  log "apt: updating package lists"
  $SUDO apt-get update -q >/dev/null
  # optional packages only where this release has an install candidate
  for p in "${optional_missing[@]}"; do
    cand=$(apt-cache policy "$p" 2>/dev/null | awk '/Candidate:/ {print $2}')
    if [ -n "$cand" ] && [ "$cand" != "(none)" ]; then missing+=("$p"); else log "apt: $p not in this Debian release, skipped"; fi
  done
  if [ ${#missing[@]} -gt 0 ]; then
    log "apt: installing ${missing[*]}"
    $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}" >/tmp/pr2_perception-apt.log 2>&1 \
      || { tail -n 30 /tmp/pr2_perception-apt.log; log "apt-get install failed (log: /tmp/pr2_perception-apt.log)"; exit 1; }
  fi
else
  log "apt: all Debian packages present"
fi

# roslaunch/rostest resolve the name "localhost" for the local machine; minimal images may lack /etc/hosts
if ! getent hosts localhost >/dev/null 2>&1; then
  log "hosts: 'localhost' does not resolve; adding '127.0.0.1 localhost' to /etc/hosts"
  echo "127.0.0.1 localhost" | $SUDO tee -a /etc/hosts >/dev/null
fi

if [ ! -x "$VENV/bin/python" ]; then
  log "venv: creating $VENV from /usr/bin/python3 (--system-site-packages)"
  /usr/bin/python3 -m venv --system-site-packages "$VENV"
fi

# Constraints from the system's own numpy/scipy/scikit-learn, so pip can never replace them.
constraints="$VENV/constraints.txt"
/usr/bin/python3 - >"$constraints" <<'PY'
import importlib.metadata as md
for dist in ("numpy", "scipy", "scikit-learn", "PyYAML"):
    try:
        print(f"{dist}=={md.version(dist)}")
    except md.PackageNotFoundError:
        pass
PY

stamp="$VENV/.requirements.sha"
want=$(cat deps/requirements.txt "$constraints" | sha256sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  log "pip: installing deps/requirements.txt into $VENV (constrained to Debian's numpy/scipy/scikit-learn)"
  # Where PyPI has no wheel (pybullet on Python 3.13) pip compiles from source; GCC 14 (Debian 13) makes
  # pybullet's pointer-type warnings errors, so keep them warnings.
  CFLAGS="${CFLAGS:-} -Wno-error=incompatible-pointer-types" \
    "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r deps/requirements.txt -c "$constraints"
  echo "$want" >"$stamp"
else
  log "pip: requirements already installed"
fi

# Check the imports the project relies on, with the interpreter the nodes and tests use.
"$VENV/bin/python" - <<'PY'
import importlib, sys
import numpy, scipy, sklearn
for name in ("numpy", "scipy", "sklearn"):
    mod = sys.modules[name]
    if not mod.__file__.startswith("/usr/lib/python3/"):
        sys.exit(f"[setup] {name} comes from {mod.__file__}, not Debian: the venv replaced it; remove .venv and rerun")
for name in ("rospy", "genpy", "yaml", "open3d", "pybullet"):
    importlib.import_module(name)
try:
    import pcl  # noqa: F401  (python-pcl: Debian 12 only)
    backends = "python-pcl, Open3D"
except ImportError:
    backends = "Open3D (python-pcl not available on this release)"
print(f"[setup] imports ok: numpy {numpy.__version__}, scipy {scipy.__version__}, scikit-learn {sklearn.__version__}; backends: {backends}")
PY
