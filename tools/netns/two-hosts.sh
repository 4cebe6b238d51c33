#!/usr/bin/env bash
# Two "hosts" on one Linux machine for trying the two-host launch files: network namespaces
# knead-rt (10.77.0.1) and knead-ws (10.77.0.2) joined by a veth pair, the addresses that
# shared/launch/gateway-*.toml name. Needs root (ip netns).
#   tools/netns/two-hosts.sh up
#   ip netns exec knead-ws env KNEAD_BUS_PREFIX=knead_ws_ knead launch shared/launch/two-host-workstation.toml &
#   ip netns exec knead-rt env KNEAD_BUS_PREFIX=knead_rt_ knead launch shared/launch/two-host-rt.toml --duration 20s
#   tools/netns/two-hosts.sh cut 500     # drop the link for 500 ms
#   tools/netns/two-hosts.sh down
set -euo pipefail
rt=knead-rt ws=knead-ws
case "${1:-}" in
  up)
    ip netns add "$rt"
    ip netns add "$ws"
    ip link add knead-rt0 type veth peer name knead-ws0
    ip link set knead-rt0 netns "$rt"
    ip link set knead-ws0 netns "$ws"
    ip -n "$rt" addr add 10.77.0.1/24 dev knead-rt0
    ip -n "$ws" addr add 10.77.0.2/24 dev knead-ws0
    for ns in "$rt" "$ws"; do ip -n "$ns" link set lo up; done
    ip -n "$rt" link set knead-rt0 up
    ip -n "$ws" link set knead-ws0 up
    echo "up: $rt 10.77.0.1 <-> $ws 10.77.0.2"
    ;;
  cut)
    ms="${2:-500}"
    ip -n "$rt" link set knead-rt0 down
    sleep "$(awk "BEGIN { print $ms / 1000 }")"
    ip -n "$rt" link set knead-rt0 up
    echo "link cut for $ms ms"
    ;;
  down)
    ip netns del "$rt" 2>/dev/null || true
    ip netns del "$ws" 2>/dev/null || true
    echo "down"
    ;;
  *)
    echo "usage: $0 up | cut [MS] | down" >&2
    exit 2
    ;;
esac
