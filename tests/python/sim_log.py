"""Reads a `knead sim run` MCAP with the PyPI `mcap` + `mcap-ros2-support` packages, decoding
every message through its ros2msg schema, and summarises it independently of knead.

usage: sim_log.py FILE.mcap
prints one JSON object: per-topic counts, whether scene time rises by 1 ms per robot/state,
the lowest EE height and the last ground-truth frame's extreme points."""

import json
import math
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def main():
    counts = {}
    last_t = None
    steady = True
    ee_z_min = math.inf
    finite = True
    last_truth = None
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, m in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/knead/robot/state":
                t = m.header.scene_time_ns
                if last_t is not None and t - last_t != 1_000_000:
                    steady = False
                last_t = t
                ee_z_min = min(ee_z_min, m.ee_position[2])
                finite &= all(math.isfinite(v) for v in list(m.ee_position) + list(m.external_wrench))
            elif channel.topic == "/knead/sim/truth":
                n = m.vertex_count
                last_truth = [list(m.extreme_points[3 * i:3 * i + 3]) for i in range(n)]
    print(json.dumps({
        "counts": counts,
        "steady_1ms": steady,
        "ee_z_min": ee_z_min,
        "finite": finite,
        "last_truth": last_truth,
    }))


if __name__ == "__main__":
    main()
