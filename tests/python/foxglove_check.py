"""Checks that a knead MCAP opens in Foxglove: every Foxglove topic (/scene, /tf, /dough)
decodes with the PyPI `mcap` reader and `mcap-ros2-support` by the schema embedded in the
file, and every frame_id a message places something in resolves through /tf at its stamp
(the 3D panel draws an entity only when a transform path to its frame exists then).

usage: foxglove_check.py FILE.mcap
prints one JSON object of counts; exit 1 on any failure."""

import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

FOXGLOVE = {
    "/scene": "foxglove_msgs/msg/SceneUpdate",
    "/tf": "foxglove_msgs/msg/FrameTransforms",
    "/dough": "foxglove_msgs/msg/PointCloud",
}
ROOT = "world"


def ns(t):
    return t.sec * 1_000_000_000 + t.nanosec


def main():
    path = sys.argv[1]
    errors = []
    counts = {t: 0 for t in FOXGLOVE}
    placed = []  # (topic, frame_id, stamp_ns)
    transforms = []  # (stamp_ns, parent, child)
    points = 0
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(topics=list(FOXGLOVE)):
            topic = channel.topic
            counts[topic] += 1
            if schema.name != FOXGLOVE[topic] or schema.encoding != "ros2msg" or channel.message_encoding != "cdr":
                errors.append(f"{topic}: schema {schema.name} ({schema.encoding}/{channel.message_encoding})")
                continue
            if topic == "/tf":
                for t in decoded.transforms:
                    q = t.rotation
                    norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w) ** 0.5
                    if abs(norm - 1) > 1e-6:
                        errors.append(f"/tf: {t.child_frame_id} rotation not a unit quaternion ({norm})")
                    transforms.append((ns(t.timestamp), t.parent_frame_id, t.child_frame_id))
            elif topic == "/dough":
                n = len(decoded.data) // max(decoded.point_stride, 1)
                names = [(fl.name, fl.offset, fl.type) for fl in decoded.fields]
                if names != [("x", 0, 7), ("y", 4, 7), ("z", 8, 7)] or decoded.point_stride != 12:
                    errors.append(f"/dough: fields {names}, stride {decoded.point_stride}")
                if len(decoded.data) != 12 * n or n == 0:
                    errors.append(f"/dough: {len(decoded.data)} bytes for {n} points")
                points += n
                placed.append((topic, decoded.frame_id, ns(decoded.timestamp)))
            else:
                for e in decoded.entities:
                    placed.append((topic, e.frame_id, ns(e.timestamp)))
    # A frame resolves at t when a chain of transforms stamped at or before t leads from it to
    # the root, and the root itself is published (some transform has it as parent by then).
    transforms.sort()
    unresolved = {}
    for topic, frame, t in placed:
        parents = {}
        for stamp, parent, child in transforms:
            if stamp > t:
                break
            parents[child] = parent
        root_known = ROOT in parents.values()
        f, hops = frame, 0
        while f != ROOT and f in parents and hops < 16:
            f, hops = parents[f], hops + 1
        if f != ROOT or not root_known:
            unresolved.setdefault((topic, frame), 0)
            unresolved[(topic, frame)] += 1
    for (topic, frame), n in unresolved.items():
        errors.append(f"{topic}: frame `{frame}` does not resolve through /tf at the stamp of {n} message(s)")
    for topic, n in counts.items():
        if n == 0:
            errors.append(f"{topic}: no messages")
    children = sorted({c for _, _, c in transforms})
    print(json.dumps({"counts": counts, "frames": children, "placed": len(placed), "dough_points": points}), flush=True)
    if errors:
        print("\n".join(errors[:20]), file=sys.stderr)
        sys.exit(1)


main()
