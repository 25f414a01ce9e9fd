#!/usr/bin/env bash
# Run a command inside a private network namespace with only loopback (as root, where
# `unshare -n` is permitted); fall back to the localhost discovery setting alone elsewhere.
# Usage: tools/in_netns.sh CMD [ARGS...]
set -euo pipefail
if [ "${ARMLAB_IN_NETNS:-}" != 1 ] && [ "${ARMLAB_NO_NETNS:-}" != 1 ] && command -v unshare >/dev/null \
   && unshare -n true 2>/dev/null; then
  export ARMLAB_IN_NETNS=1
  exec unshare -n -- bash -c 'ip link set lo up 2>/dev/null || python3 -c "
import fcntl, socket, struct
s = socket.socket(); ifr = struct.pack(\"16sH\", b\"lo\", 0x1 | 0x40)
fcntl.ioctl(s, 0x8914, ifr)"; exec "$@"' bash "$@"
fi
[ "${ARMLAB_IN_NETNS:-}" = 1 ] || echo "armlab: unshare -n not permitted here; relying on ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" >&2
exec "$@"
