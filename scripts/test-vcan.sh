#!/usr/bin/env bash
# make test-vcan: the socketcan path on a real vcan0. On a host whose kernel has
# SocketCAN (vcan0 up, or root to create it) it runs directly; elsewhere it boots
# Debian's kernel in a small VM (virtme-ng, qemu under TCG) that sees this
# filesystem, and runs there. The guest's output is kept in logs/vcan-guest.log;
# the last line says what happened.
set -uo pipefail
cd "$(dirname "$0")/.."
root="$PWD"
out="$(mktemp -d /tmp/omr-vcan.XXXXXX)"
keep="$root/logs/vcan-guest.log"
mkdir -p "$root/logs"

finish() { # code, reason
  cp "$out/guest.log" "$keep" 2>/dev/null || true
  echo "$2"
  exit "$1"
}

if [ -e /sys/class/net/vcan0 ] || (modprobe vcan 2>/dev/null && ip link add dev vcan0 type vcan 2>/dev/null); then
  echo "vcan-test: this kernel has SocketCAN; running on the host"
  scripts/vcan-guest.sh "$out" "$root" > "$out/guest.log" 2>&1
  code=$?
  finish "$code" "$(tail -n 1 "$out/result" 2>/dev/null || echo "vcan-test: FAILED: no result (see $keep)")"
fi

need=()
for pkg in qemu-system-x86 linux-image-amd64 busybox-static can-utils; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  echo "vcan-test: installing ${need[*]}"
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}") > "$out/apt.log" 2>&1 \
    || finish 1 "vcan-test: FAILED: apt-get install ${need[*]} (see $out/apt.log)"
fi
[ -x .venv/bin/vng ] || .venv/bin/pip install -q virtme-ng > "$out/pip.log" 2>&1 \
  || finish 1 "vcan-test: FAILED: pip install virtme-ng (see $out/pip.log)"
kernel="$(ls /boot/vmlinuz-*-amd64 2>/dev/null | sort -V | tail -n 1)"
[ -n "$kernel" ] || finish 1 "vcan-test: FAILED: no Debian kernel in /boot"
echo "vcan-test: booting $kernel under TCG (KVM hangs here); a few minutes"
start=$(date +%s)
PATH="$root/.venv/bin:$PATH" timeout 600 vng --disable-kvm --force-9p --run "$kernel" --memory 1G --cpus 2 \
  --rwdir "$out" --exec "sh $root/scripts/vcan-guest.sh $out $root" > "$out/guest.log" 2>&1
vm=$?
echo "vcan-test: guest ran $(( $(date +%s) - start )) s (vng exit $vm)"
[ -f "$out/result.code" ] || finish 1 "vcan-test: FAILED: the guest gave no result (vng exit $vm; see $keep)"
finish "$(cat "$out/result.code")" "$(cat "$out/result")"
