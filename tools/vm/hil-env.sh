#!/usr/bin/env bash
# hil-env.sh CMD...: prepares an isolated HIL environment (a QEMU guest or a fresh network
# namespace): vcan0 with the CAN FD MTU, loopback multicast for LCM; then runs CMD in it.
set -euo pipefail
echo "stewart-hil-env: up ($(uname -r))"
fail() { echo "stewart-hil-env: error: $*" >&2; exit 3; }
modprobe vcan 2>/dev/null || true
# The token bucket queue of fault case 24 (TX queue full), loaded now: loading it on demand inside
# the case took up to 0.9 s in the TCG guest. Absent (a namespace on a kernel without it): the
# case says so when tc refuses.
modprobe sch_tbf 2>/dev/null || true
ip link set lo up || fail "cannot bring up lo"
ip link add dev vcan0 type vcan 2>/dev/null \
  || fail "cannot create vcan0: this kernel has no vcan (CONFIG_CAN_VCAN) or the rights are missing"
ip link set vcan0 mtu 72 || fail "cannot set the CAN FD MTU (72) on vcan0"
ip link set vcan0 up || fail "cannot bring up vcan0"
# A second bus for the fault bridge (stewart-faultbridge): the controller on vcan0, the plant on
# vcan1, the bridge between them.
ip link add dev vcan1 type vcan 2>/dev/null || fail "cannot create vcan1"
ip link set vcan1 mtu 72 && ip link set vcan1 up || fail "cannot bring up vcan1"
ip link set lo multicast on || fail "cannot enable multicast on lo"
ip route add 224.0.0.0/4 dev lo 2>/dev/null || ip route replace 224.0.0.0/4 dev lo \
  || fail "cannot add the multicast route on lo"
if [[ "${STEWART_HIL_GUEST:-}" == 1 && -e /proc/sys/net/core/rmem_max ]]; then
  # The guest's own kernel: let LCM's receivers (lcm-logger) have large UDP buffers (16 MiB);
  # SO_RCVBUF is capped by net.core.rmem_max. Not done in a namespace: that is the host's (the
  # sysctl is global, and only the initial namespace shows it; a namespace inside the guest
  # inherits the STEWART_HIL_GUEST variable but not the file).
  sysctl -q -w net.core.rmem_max=16777216 || fail "cannot raise net.core.rmem_max"
fi
if [[ "${STEWART_HIL_GUEST_NET:-}" == 1 ]]; then
  # The guest's one NIC, for the host's forwarded ports only (stewart-hil run --live): QEMU's
  # user network with restrict=on (no route out of the guest), the guest at slirp's 10.0.2.15.
  modprobe virtio_net 2>/dev/null || true
  nic=""
  for d in /sys/class/net/*; do
    [[ "$(readlink -f "$d/device/driver" 2>/dev/null)" == */virtio_net ]] && nic=${d##*/} && break
  done
  [[ -n "$nic" ]] || fail "no virtio NIC in the guest for the forwarded port"
  ip addr add 10.0.2.15/24 dev "$nic" && ip link set "$nic" up \
    || fail "cannot bring up $nic for the forwarded port"
fi
export STEWART_HIL_ENV=ready
export LCM_DEFAULT_URL="udpm://239.255.76.67:7667?ttl=0"
echo "stewart-hil-env: ready (vcan0, vcan1 mtu 72, lo multicast 224.0.0.0/4)"
exec "$@"
