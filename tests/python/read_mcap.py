"""Reads a knead MCAP with the PyPI `mcap` + `mcap-ros2-support` packages: decodes every
field of every block through the ros2msg schema, checks it against the test pattern and
against the raw CDR body cast to the ctypes mirror, and decodes the /scene channel.

usage: read_mcap.py FILE.mcap EXPECTED_PER_TOPIC [JOINTS]
prints one JSON object {topic: count}; exit 1 on any mismatch."""

import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from knead_pattern import BY_TOPIC, mismatch, walk


def main():
    path, expected = sys.argv[1], int(sys.argv[2])
    joints = int(sys.argv[3]) if len(sys.argv) > 3 else None
    counts = {}
    errors = []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/scene":
                ids = [e.id for e in decoded.entities]
                if "dough" not in ids or any(e.frame_id != "world" for e in decoded.entities):
                    errors.append(f"/scene: unexpected entities {ids}")
                    continue
                dough = decoded.entities[ids.index("dough")]
                if len(dough.spheres) == 0:
                    errors.append("/scene: no vertex spheres")
                if joints is not None:
                    drawn = len(dough.lines[0].points) // 2 if dough.lines else 0
                    if drawn != joints:
                        errors.append(f"/scene: {drawn} joints drawn, expected {joints}")
                continue
            if channel.topic in ("/tf", "/dough"):
                continue  # Foxglove's own messages: tests/python/foxglove_check.py
            kind_index, cls = BY_TOPIC[channel.topic]
            if schema.name != f"knead_msgs/msg/{cls.__name__}" or schema.encoding != "ros2msg":
                errors.append(f"{channel.topic}: schema {schema.name} {schema.encoding}")
            if channel.message_encoding != "cdr" or message.data[:4] != b"\x00\x01\x00\x00":
                errors.append(f"{channel.topic}: not ros2 cdr")
            # Path 1: the ros2msg schema, decoded by mcap-ros2-support.
            bad = mismatch(kind_index, cls, decoded)
            if bad:
                errors.append(f"{channel.topic} (schema decode): {bad}")
            # Path 2: the raw body cast to the ctypes mirror.
            raw = cls.from_buffer_copy(message.data[4:])
            bad = mismatch(kind_index, cls, raw)
            if bad:
                errors.append(f"{channel.topic} (raw bytes): {bad}")
            if message.sequence != raw.header.seq % (1 << 32):
                errors.append(f"{channel.topic}: sequence {message.sequence} != seq {raw.header.seq}")
            if message.log_time < message.publish_time:
                errors.append(f"{channel.topic}: log_time before publish_time")
            if len(errors) > 20:
                break
    for topic, (_, cls) in BY_TOPIC.items():
        if counts.get(topic, 0) != expected:
            errors.append(f"{topic}: {counts.get(topic, 0)} messages, expected {expected}")
    print(json.dumps(counts))
    if errors:
        print("\n".join(errors), file=sys.stderr)
        sys.exit(1)


main()
