"""A Foxglove WebSocket client (subprotocol foxglove.sdk.v1, the PyPI `websockets`
package) for `knead view`: connects (retrying until the server is up), takes the server's
advertisements, subscribes to every channel and decodes what arrives on each by the ros2msg
schema it was advertised with (`mcap-ros2-support`'s dynamic decoder).

usage: foxglove_ws_client.py ws://HOST:PORT SECONDS [REQUIRED_TOPIC ...]
prints one JSON object {topic: decoded messages}; exit 1 when a required topic (default:
every advertised one) got none, or a message does not decode."""

import asyncio
import json
import struct
import sys
import time

import websockets
from mcap_ros2._dynamic import generate_dynamic

SUBPROTOCOL = "foxglove.sdk.v1"  # the Foxglove SDK server's (the protocol's v1, schemas inline)


async def connect(url, deadline):
    while True:
        try:
            return await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None)
        except (OSError, websockets.exceptions.InvalidHandshake):
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.2)


async def main():
    url, seconds = sys.argv[1], float(sys.argv[2])
    required = sys.argv[3:]
    errors = []
    deadline = time.monotonic() + 60
    ws = await connect(url, deadline)
    channels = {}  # id -> (topic, decoder)
    subs = {}  # subscription id -> channel id
    counts = {}
    end = time.monotonic() + seconds
    async with ws:
        if ws.subprotocol != SUBPROTOCOL:
            errors.append(f"subprotocol {ws.subprotocol}")
        while time.monotonic() < end:
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=max(0.01, end - time.monotonic()))
            except asyncio.TimeoutError:
                break
            if isinstance(raw, str):
                msg = json.loads(raw)
                if msg.get("op") == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        if ch["encoding"] != "cdr" or ch.get("schemaEncoding") != "ros2msg":
                            errors.append(f"{ch['topic']}: encoding {ch['encoding']}/{ch.get('schemaEncoding')}")
                            continue
                        decoder = generate_dynamic(ch["schemaName"], ch["schema"])[ch["schemaName"]]
                        channels[ch["id"]] = (ch["topic"], decoder)
                        counts.setdefault(ch["topic"], 0)
                        sid = len(subs) + 1
                        subs[sid] = ch["id"]
                        new.append({"id": sid, "channelId": ch["id"]})
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            if raw[0] != 0x01:  # message data
                continue
            sid, _stamp = struct.unpack_from("<IQ", raw, 1)
            topic, decoder = channels[subs[sid]]
            try:
                decoder(raw[13:])
                counts[topic] += 1
            except Exception as e:  # a message that does not decode by its schema
                errors.append(f"{topic}: {type(e).__name__}: {e}")
            if required and all(counts.get(t, 0) > 0 for t in required) and time.monotonic() > end - seconds / 2:
                break
    wanted = required or list(counts)
    for t in wanted:
        if counts.get(t, 0) == 0:
            errors.append(f"{t}: nothing received")
    print(json.dumps(counts), flush=True)
    if errors:
        print("\n".join(errors[:20]), file=sys.stderr)
        sys.exit(1)


asyncio.run(main())
