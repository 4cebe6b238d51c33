"""Subscribes to every knead block service with the PyPI `iceoryx2` binding and the ctypes
mirrors of tools/python/knead_blocks.py, and checks every field of what a Rust process
publishes against the test pattern.

usage: iox2_subscriber.py BUS_PREFIX EXPECTED_PER_KIND
prints `ready`, then one JSON object {type: count}; exit 1 on any mismatch."""

import json
import sys
import time

import iceoryx2 as iox2

from knead_pattern import mismatch
import knead_blocks as kb


def main():
    prefix, expected = sys.argv[1], int(sys.argv[2])
    iox2.set_log_level(iox2.LogLevel.Error)
    config = iox2.config.default()
    config.global_cfg.prefix = iox2.FileName.new(prefix)
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)
    subscribers = []
    for cls, service_name, _layout_hash, _topic, buffer in kb.BLOCKS:
        name = iox2.ServiceName.new("knead/" + service_name)
        deadline = time.monotonic() + 20
        while True:  # the Rust publisher creates the services
            try:
                service = node.service_builder(name).publish_subscribe(cls).open()
                break
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.01)
        subscribers.append(
            (cls, service_name, service, service.subscriber_builder().buffer_size(buffer).create())
        )
    print("ready", flush=True)
    counts = {service_name: 0 for _, service_name, _, _, _ in kb.BLOCKS}
    errors = []
    deadline = time.monotonic() + 30
    while any(c < expected for c in counts.values()) and time.monotonic() < deadline:
        for kind_index, (cls, service_name, _service, sub) in enumerate(subscribers):
            while True:
                sample = sub.receive()
                if sample is None:
                    break
                block = sample.payload().contents
                bad = mismatch(kind_index, cls, block)
                if bad:
                    errors.append(f"{service_name} ({cls.__name__}): {bad}")
                counts[service_name] += 1
                sample.delete()
        time.sleep(0.001)
    print(json.dumps(counts), flush=True)
    if errors or any(c != expected for c in counts.values()):
        print("\n".join(errors[:20]) or f"counts {counts}", file=sys.stderr)
        sys.exit(1)


main()
