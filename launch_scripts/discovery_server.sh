#!/usr/bin/env bash
# A Fast DDS discovery server from the RMW wheel's `fastdds` CLI (its libraries are not on the
# loader's path by default). Nodes find each other through it once ROS_DISCOVERY_SERVER points here:
#   launch_scripts/discovery_server.sh 11811 192.168.1.10     # port, the address to listen on
#   export ROS_DISCOVERY_SERVER=192.168.1.10:11811            # on every host, before starting a node
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$here/../.venv"
port="${1:-11811}"; address="${2:-127.0.0.1}"
libs=("$venv"/lib "$venv"/lib/python3*/site-packages/ros_fastrtps.libs)
export LD_LIBRARY_PATH="$(IFS=:; echo "${libs[*]}")${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
exec "$venv/bin/fastdds" discovery -i 0 -l "$address" -p "$port"
