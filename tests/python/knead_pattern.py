"""The test pattern of knead_blocks::testing, computed from the ctypes mirrors alone."""

import ctypes
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools", "python"))
import knead_blocks as kb  # noqa: E402

# BlockKind::ALL order: (block type, service, layout hash, MCAP topic, buffer). A type may
# travel on two services (PointCloud: camera/points and sim/particles).
KINDS = [entry[0] for entry in kb.BLOCKS]
BY_TOPIC = {entry[3]: (i, entry[0]) for i, entry in enumerate(kb.BLOCKS)}
SET_BY_BUS = {"header.seq", "header.stamp_ns"}


def walk(cls, value, prefix=""):
    """Yields (path, ctype, leaf value) in byte order; `value` is a ctypes instance or a
    decoded ROS message with the same field names."""
    for name, ctype in cls._fields_:
        path = f"{prefix}.{name}" if prefix else name
        field = getattr(value, name)
        if issubclass(ctype, ctypes.Array):
            elem = ctype._type_
            for j in range(ctype._length_):
                item = field[j]
                if issubclass(elem, ctypes.Structure):
                    yield from walk(elem, item, f"{path}[{j}]")
                else:
                    yield f"{path}[{j}]", elem, item
        elif issubclass(ctype, ctypes.Structure):
            yield from walk(ctype, field, path)
        else:
            yield path, ctype, field


def expected(kind_index, leaf_index, ctype):
    base = (kind_index + 1) * 1_000_000 + leaf_index
    if ctype is ctypes.c_double:
        return base + 0.25
    if ctype is ctypes.c_int64:
        return -base
    return base


def mismatch(kind_index, cls, value):
    """First leaf that differs from the pattern, or None."""
    for i, (path, ctype, v) in enumerate(walk(cls, value)):
        if path in SET_BY_BUS:
            continue
        want = expected(kind_index, i, ctype)
        if v != want:
            return f"{path}: {v!r} != {want!r}"
    return None
