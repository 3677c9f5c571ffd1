# Source me (bash): the environment every swingboard script, test and CI run uses.
# Keeps DDS on loopback and on the project's own domain, and puts the venv's ROS prefix in front.
#   SWINGBOARD_ROOT    repo root (derived from this file)
#   ROS_DOMAIN_ID      kept if already set, else 42 (tests pick a free one per test)
_swingboard_env_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
export SWINGBOARD_ROOT="$(cd "$_swingboard_env_dir/.." && pwd)"
unset _swingboard_env_dir
export SWINGBOARD_VENV="${SWINGBOARD_VENV:-$SWINGBOARD_ROOT/.venv}"

# DDS: loopback only (see config/dds/fastdds_loopback.xml and docs/workspace.md).
export FASTDDS_DEFAULT_PROFILES_FILE="$SWINGBOARD_ROOT/config/dds/fastdds_loopback.xml"
export FASTRTPS_DEFAULT_PROFILES_FILE="$FASTDDS_DEFAULT_PROFILES_FILE"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
unset ROS_STATIC_PEERS
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"

# The venv is the ROS install prefix (ros-jazzy-* wheels); colcon-style variables point at it.
if [ -d "$SWINGBOARD_VENV" ]; then
  export AMENT_PREFIX_PATH="$SWINGBOARD_VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
  export CMAKE_PREFIX_PATH="$SWINGBOARD_VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
  export PATH="$SWINGBOARD_VENV/bin:$PATH"
fi
export PYTHONUNBUFFERED=1
