# Shared environment for the project's scripts: sourced, not run.
# Keeps DDS on this machine, activates the virtual environment and the colcon install, and puts
# the wheels' own ament prefix (the venv: message packages, rclpy) on AMENT_PREFIX_PATH as a
# sourced /opt/ros/jazzy would, so that `ros2 interface show sensor_msgs/msg/JointState` and the
# ament index see them.
REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export REPO_ROOT
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# Participants re-announce every 0.25 s, so that one started before the others is found at once
# (config/fastdds_localhost.xml says why); a profile of your own wins.
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$REPO_ROOT/config/fastdds_localhost.xml}"
# ROS_DOMAIN_ID: left unset, every bring-up leases a free one (delta_bringup.processes); set it to pin.
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export PYTHONUNBUFFERED=1
export MPLBACKEND=Agg
VENV="${DELTA_VENV:-$REPO_ROOT/.venv}"
if [ -f "$VENV/bin/activate" ]; then
    # shellcheck disable=SC1091
    . "$VENV/bin/activate"
    # The library path the ROS wheels' bootstrapper would set by re-executing every Python
    # process once at start-up: set here, no re-exec happens, and a Ctrl-C in that first moment
    # is not lost across the exec (a node that missed it ran on until its start-up timeout).
    for _delta_lib in "$VENV/lib" "$VENV"/lib/python3*/site-packages/ros_*.libs; do
        case ":${LD_LIBRARY_PATH:-}:" in
            *":$_delta_lib:"*) ;;
            *) [ -d "$_delta_lib" ] && LD_LIBRARY_PATH="$_delta_lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" ;;
        esac
    done
    unset _delta_lib
    export LD_LIBRARY_PATH
    export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
fi
if [ -d "$VENV/share/ament_index/resource_index/packages" ]; then
    case ":${AMENT_PREFIX_PATH:-}:" in
        *":$VENV:"*) ;;
        *) export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$VENV" ;;
    esac
fi
if [ -f "$REPO_ROOT/install/local_setup.bash" ]; then
    # colcon's setup scripts read unset variables; relax nounset while sourcing them.
    _delta_nounset=0; case $- in *u*) _delta_nounset=1; set +u;; esac
    # shellcheck disable=SC1091
    . "$REPO_ROOT/install/local_setup.bash"
    if [ "$_delta_nounset" = 1 ]; then set -u; fi
    unset _delta_nounset
fi

# The project's `ros2` stand-in (scripts/standin/ros2: run, param, bag info|play|record|reindex),
# at the end of PATH: a real ros2 (a sourced Jazzy installation) comes first and is used.
case ":${PATH:-}:" in
    *":$REPO_ROOT/scripts/standin:"*) ;;
    *) export PATH="${PATH:+$PATH:}$REPO_ROOT/scripts/standin" ;;
esac

# Run scripts/setup unless the venv and the last package of the workspace are there, then
# source this file again (the thin entry points call it first).
delta_ensure_setup() {
    if [ ! -x "$VENV/bin/python" ] || [ ! -d "$REPO_ROOT/install/delta_studies" ]; then
        "$REPO_ROOT/scripts/setup"
        # shellcheck disable=SC1091
        . "$REPO_ROOT/scripts/env.sh"
    fi
}
true
