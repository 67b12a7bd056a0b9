# Source me: the environment every script, test and CI run uses.
#   - the catkin workspace (.ws/devel): ROS_PACKAGE_PATH, generated messages on PYTHONPATH
#   - the venv first on PATH, so `#!/usr/bin/env python3` nodes get Debian's python + the pinned PyPI extras
#   - ROS traffic on loopback only
_pr2p_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
if [ -f "$_pr2p_root/.ws/devel/setup.bash" ]; then
  # catkin's setup scripts read unset variables: relax `set -u` while sourcing them
  _pr2p_u=$-; set +u
  # shellcheck disable=SC1091
  source "$_pr2p_root/.ws/devel/setup.bash"
  case $_pr2p_u in *u*) set -u ;; esac; unset _pr2p_u
fi
export PATH="$_pr2p_root/.venv/bin:$PATH"
# catkin's node relays may name /usr/bin/python3 whatever PYTHON_EXECUTABLE says (Debian 13's catkin resolves the
# venv's symlink), so the venv's own packages (pybullet) must be importable from the system interpreter too
for _pr2p_site in "$_pr2p_root"/.venv/lib/python3*/site-packages; do
  [ -d "$_pr2p_site" ] && export PYTHONPATH="${PYTHONPATH:+$PYTHONPATH:}$_pr2p_site"
done
unset _pr2p_site
export ROS_MASTER_URI="http://127.0.0.1:${ROS_PORT:-11311}"
export ROS_IP=127.0.0.1
unset ROS_HOSTNAME
export ROS_HOME="${ROS_HOME:-$_pr2p_root/.ws/ros_home}"
export PYTHONDONTWRITEBYTECODE=1
unset _pr2p_root
