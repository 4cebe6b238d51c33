"""An independent zenoh peer for knead-gateway's tests (eclipse-zenoh, the Python binding).

It connects to a gateway, then puts block samples on one key the way a peer gateway would:
the payload a block's raw bytes, the attachment its layout hash and sequence number (two
little-endian u64). Each `--send HASH:SEQ[:SIZE]` is one sample (SIZE defaults to
`--size`); the payload's header carries SEQ and the publish stamp (CLOCK_MONOTONIC ns).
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
    ap.add_argument("--settle", type=float, default=1.5, help="s to wait for the link")
    args = ap.parse_args()

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    publisher = session.declare_publisher(args.key)
    time.sleep(args.settle)
    for item in args.send:
        parts = item.split(":")
        layout_hash, seq = int(parts[0], 16), int(parts[1])
        size = int(parts[2]) if len(parts) > 2 else args.size
        payload = bytearray(size)
        if size >= 16:
            struct.pack_into("<QQ", payload, 0, seq, time.monotonic_ns())
        publisher.put(bytes(payload), attachment=struct.pack("<QQ", layout_hash, seq))
        time.sleep(0.02)
    time.sleep(0.5)
    session.close()
    print(f"sent {len(args.send)} samples on {args.key}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
