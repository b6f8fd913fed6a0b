#!/usr/bin/env bash
# Create and raise a virtual CAN interface (default vcan0). Needs root (or
# CAP_NET_ADMIN) and a kernel with SocketCAN's vcan module.
set -euo pipefail
name="${1:-vcan0}"
if ip link show "$name" >/dev/null 2>&1; then
  ip link set up "$name"
  echo "$name is up"
  exit 0
fi
if ! modprobe vcan 2>/dev/null && ! grep -qw vcan /proc/modules 2>/dev/null; then
  if ! ip link add dev "$name" type vcan 2>/dev/null; then
    echo "vcan: this kernel has no SocketCAN vcan support; use interface = \"localcan\" instead" >&2
    exit 1
  fi
else
  ip link add dev "$name" type vcan
fi
ip link set up "$name"
echo "$name is up"
