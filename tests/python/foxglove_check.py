"""Checks that a knead MCAP opens in Foxglove: every Foxglove topic (/scene, /tf, /dough)
decodes with the PyPI `mcap` reader and `mcap-ros2-support` by the schema embedded in the
file, and every frame_id a message places something in resolves through /tf at its stamp
(the 3D panel draws an entity only when a transform path to its frame exists then).

With `--layout LAYOUT.json --schema SCHEMA.json` it also validates the layout against the
JSON schema and resolves every topic and message path the layout names in this log (a plot
of a field the log lacks shows nothing).

usage: foxglove_check.py FILE.mcap [--layout LAYOUT.json --schema SCHEMA.json]
prints one JSON object of counts; exit 1 on any failure."""

import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

FOXGLOVE = {
    "/scene": "foxglove_msgs/msg/SceneUpdate",
    "/tf": "foxglove_msgs/msg/FrameTransforms",
    "/dough": "foxglove_msgs/msg/PointCloud",
    "/judge/surface": "knead_msgs/msg/TopSurface",
}
ROOT = "world"


def ns(t):
    return t.sec * 1_000_000_000 + t.nanosec


def check_layout(path, layout_path, schema_path, errors):
    """The layout against its schema, and its topics and message paths against the log."""
    import re

    import jsonschema

    layout = json.load(open(layout_path))
    try:
        jsonschema.validate(layout, json.load(open(schema_path)))
    except jsonschema.ValidationError as e:
        errors.append(f"{layout_path}: {e.message} at {list(e.absolute_path)}")
        return 0
    # Every panel in the mosaic has a config and every config is placed.
    placed = []

    def walk(node):
        if isinstance(node, str):
            placed.append(node)
        else:
            walk(node["first"])
            walk(node["second"])

    walk(layout["layout"])
    if sorted(placed) != sorted(layout["configById"]):
        errors.append(f"{layout_path}: panels {sorted(placed)} ≠ configs {sorted(layout['configById'])}")
    wanted = {}
    for pid, cfg in layout["configById"].items():
        for topic in cfg.get("topics", {}):
            wanted.setdefault(topic, []).append((pid, None))
        for p in cfg.get("paths", []):
            topic, field = p["value"].split(".", 1)
            wanted.setdefault(topic, []).append((pid, field))
    first = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, decoded in reader.iter_decoded_messages(topics=list(wanted)):
            first.setdefault(channel.topic, decoded)
            if len(first) == len(wanted):
                break
    for topic, uses in wanted.items():
        if topic not in first:
            errors.append(f"{layout_path}: {[u[0] for u in uses]} name {topic}, which the log lacks")
            continue
        for pid, field in uses:
            if field is None:
                continue
            m = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_]*)(?:\[([0-9]+)\])?", field)
            value = getattr(first[topic], m.group(1), None)
            if value is not None and m.group(2) is not None:
                value = value[int(m.group(2))] if int(m.group(2)) < len(value) else None
            if not isinstance(value, (int, float)):
                errors.append(f"{layout_path}: {pid}: {topic}.{field} is not a number in the log ({value!r})")
    return len(wanted)


def main():
    args = sys.argv[1:]
    path = args[0]
    layout = args[args.index("--layout") + 1] if "--layout" in args else None
    schema_file = args[args.index("--schema") + 1] if "--schema" in args else None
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
            elif topic == "/judge/surface":
                if not (0 <= decoded.p50 <= decoded.p90 <= decoded.max and decoded.footprint > 0):
                    errors.append(f"/judge/surface: p50 {decoded.p50} p90 {decoded.p90} max {decoded.max} footprint {decoded.footprint}")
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
    layout_topics = check_layout(path, layout, schema_file, errors) if layout else None
    print(json.dumps({"counts": counts, "frames": children, "placed": len(placed), "dough_points": points, "layout_topics": layout_topics}), flush=True)
    if errors:
        print("\n".join(errors[:20]), file=sys.stderr)
        sys.exit(1)


main()
