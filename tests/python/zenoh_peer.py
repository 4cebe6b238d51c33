"""An independent zenoh peer for knead-gateway's tests (eclipse-zenoh, the Python binding).

It connects to a gateway and behaves as a peer gateway on another host would:
- it answers the gateway's clock probes on `--clock-key` with its own clock, which runs
  `--skew-ns` ahead of this host's CLOCK_MONOTONIC (as another host's would);
- once the gateway subscribes and has had `--probes` answers, it puts block samples on
  `--key`: the payload a block's raw bytes, the attachment its layout hash and sequence
  number (two little-endian u64). Each `--send HASH:SEQ[:SIZE]` is one sample (SIZE
  defaults to `--size`); the payload's header carries SEQ and the publish stamp, on the
  skewed clock.
"""

import argparse
import json
import struct
import sys
import time

import zenoh


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True, help="tcp/IP:PORT of the gateway")
    ap.add_argument("--key", required=True, help="knead/<host>/<service>")
    ap.add_argument("--size", type=int, required=True, help="the block's size in bytes")
    ap.add_argument("--send", action="append", default=[], help="HASH:SEQ[:SIZE], hex hash")
    ap.add_argument("--clock-key", required=True, help="knead-clock/<host> to answer on")
    ap.add_argument("--skew-ns", type=int, default=0, help="this peer's clock minus ours")
    ap.add_argument("--probes", type=int, default=3, help="probes to answer before sending")
    ap.add_argument("--timeout", type=float, default=20.0, help="s to wait for the gateway")
    args = ap.parse_args()
    answered = [0]

    def now() -> int:
        return time.monotonic_ns() + args.skew_ns

    def on_probe(query) -> None:
        received = now()
        query.reply(query.key_expr, struct.pack("<QQ", received, now()))
        answered[0] += 1

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    queryable = session.declare_queryable(args.clock_key, on_probe)
    publisher = session.declare_publisher(args.key)
    deadline = time.monotonic() + args.timeout
    while not (publisher.matching_status.matching and answered[0] >= args.probes):
        if time.monotonic() > deadline:
            print(f"no gateway: matching {publisher.matching_status.matching}, {answered[0]} probes", file=sys.stderr)
            return 1
        time.sleep(0.01)
    for item in args.send:
        parts = item.split(":")
        layout_hash, seq = int(parts[0], 16), int(parts[1])
        size = int(parts[2]) if len(parts) > 2 else args.size
        payload = bytearray(size)
        if size >= 16:
            struct.pack_into("<QQ", payload, 0, seq, now())
        publisher.put(bytes(payload), attachment=struct.pack("<QQ", layout_hash, seq))
        time.sleep(0.02)
    time.sleep(0.5)
    queryable.undeclare()
    session.close()
    print(f"sent {len(args.send)} samples on {args.key}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
