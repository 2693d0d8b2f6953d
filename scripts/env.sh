# Shared environment for the project's scripts: sourced, not run.
# Keeps DDS on this machine and activates the virtual environment and the colcon install.
REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export REPO_ROOT
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# ROS_DOMAIN_ID: left unset, every bring-up leases a free one (delta_sim.processes); set it to pin.
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export PYTHONUNBUFFERED=1
export MPLBACKEND=Agg
VENV="${DELTA_VENV:-$REPO_ROOT/.venv}"
if [ -f "$VENV/bin/activate" ]; then
    # shellcheck disable=SC1091
    . "$VENV/bin/activate"
fi
if [ -f "$REPO_ROOT/install/local_setup.bash" ]; then
    # colcon's setup scripts read unset variables; relax nounset while sourcing them.
    _delta_nounset=0; case $- in *u*) _delta_nounset=1; set +u;; esac
    # shellcheck disable=SC1091
    . "$REPO_ROOT/install/local_setup.bash"
    if [ "$_delta_nounset" = 1 ]; then set -u; fi
    unset _delta_nounset
fi
true
