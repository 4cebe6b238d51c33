"""Command line of knead-camera. Every refusal is one line `knead-camera: …` and exit 2."""

import argparse
import math
import os
import sys

from .errors import EXIT_INPUT


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        print(f"knead-camera: {message} (see --help)", file=sys.stderr)
        sys.exit(EXIT_INPUT)


def _floats(n, what):
    def parse(text):
        try:
            v = tuple(float(x) for x in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {n} comma-separated numbers {what}, got {text!r}")
        if len(v) != n or not all(math.isfinite(x) for x in v):
            raise argparse.ArgumentTypeError(f"expected {n} finite comma-separated numbers {what}, got {text!r}")
        return v

    return parse


def _number(kind, accept, expected, unparsable=None):
    """An argparse type: `kind(text)` that `accept`s, else "expected {expected}" (or
    `unparsable` when the text is not a number at all)."""

    def parse(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {unparsable or expected}, got {text!r}")
        if not (math.isfinite(v) and accept(v)):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return v

    return parse


def _positive(kind):
    return _number(kind, lambda v: v > 0, "a positive number")


_non_negative = _number(float, lambda v: v >= 0, "a number ≥ 0")
_finite = _number(float, lambda v: True, "a finite number", unparsable="a number")


def _splat(text):
    if text == "auto":
        return text
    return str(_positive(float)(text))


def parse_args(argv=None):
    p = _Parser(
        prog="knead-camera",
        description="Depth camera → knead/camera/points: world-frame points of what stands on the table "
        "(the table plane and the EE sphere removed), with CLOCK_MONOTONIC exposure stamps and scene time.",
    )
    p.add_argument("--scene", help="scene file (default: shared/scenes/flatten.toml of this repository)")
    p.add_argument(
        "--source",
        default="realsense",
        help="realsense | realsense:SERIAL | software | sim | playback:FILE.db3 (default realsense)",
    )
    p.add_argument("--width", type=_positive(int), help="default 640 (sim: the scene camera's)")
    p.add_argument("--height", type=_positive(int), help="default 480 (sim: the scene camera's)")
    p.add_argument("--fps", type=_positive(int), help="default 30 (sim: 1 / the scene camera's period)")
    p.add_argument("--fov-y-deg", type=_positive(float), help="software/sim intrinsics (default: the scene camera's)")
    p.add_argument("--extrinsics", help="camera → world (TOML; default for software/sim/playback: the scene camera's pose)")
    p.add_argument("--crop", type=_floats(6, "xmin,xmax,ymin,ymax,zmin,zmax"), help="m, world (default: the scene's workspace box)")
    p.add_argument("--max-points", type=_positive(int), default=32768, help="at most 32768, the block's capacity")
    p.add_argument("--noise-sigma", type=_non_negative, help="depth noise σ (m) of the sensor (default: the scene camera's)")
    p.add_argument("--plane-k", type=_positive(float), default=5.0, help="points within k·σ of the table plane are removed (default 5)")
    p.add_argument("--ee-margin", type=_non_negative, help="m added to the EE radius for its removal (default 2 mm + 3σ)")
    p.add_argument("--ee-max-age", type=_positive(float), default=0.05, help="s: an EE pose farther than this from the frame is not used (default 0.05)")
    p.add_argument("--keep-ee", action="store_true", help="keep the EE sphere's points (for `knead calibrate camera`, which fits them)")
    p.add_argument("--box", type=_floats(6, "cx,cy,cz,sx,sy,sz"), help="software: the box (default: the scene's dough block)")
    p.add_argument("--sphere", type=_floats(4, "x,y,z,r"), help="software: the EE sphere drawn (default: none)")
    p.add_argument("--clutter", type=_floats(6, "cx,cy,cz,sx,sy,sz"), action="append", default=[],
                   help="software: another box drawn, e.g. outside the workspace (for the crop); repeatable")
    p.add_argument("--table-height", type=_finite, help="software/sim: the table plane z (default: the scene's)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--dropout", type=_non_negative, help="software/sim: fraction of pixels without return (default: software 0, sim the scene's)")
    p.add_argument("--noise-frames", type=_positive(int), default=8, help="software: distinct noisy images cycled (default 8)")
    p.add_argument("--drop-every", type=_positive(int), help="software: skip frame numbers K, 2K, …")
    p.add_argument("--vanish-after", type=_positive(int), help="software: stop injecting after N frames (an unplugged camera)")
    p.add_argument("--inject-log", help="software: write 'frame_number exposure_ns injection_ns' (CLOCK_MONOTONIC) per frame")
    p.add_argument(
        "--timestamp-domain",
        choices=("global", "hardware"),
        help="software: stamp frames in global_time (CLOCK_REALTIME ms, a D4xx's default) or hardware_clock "
        "(an arbitrary device epoch) (default global)",
    )
    p.add_argument("--splat-radius", type=_splat, default="auto", help="sim: particle splat radius (m), or auto: 0.6 × spacing")
    p.add_argument("--record", help="record the source's frames to FILE.db3 (not with playback)")
    p.add_argument("--timeout", type=_positive(float), default=1.0, help="s without a frame: the device vanished (exit 3)")
    p.add_argument("--frames", type=_positive(int), help="stop after N published frames")
    p.add_argument("--stats-json", help="write the run's statistics to this file at exit")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr (errors still)")
    a = p.parse_args(argv)
    if a.max_points > 32768:
        p.error(f"--max-points: at most 32768 (the PointCloud's capacity), got {a.max_points}")
    kind = a.source.split(":", 1)[0]
    if kind not in ("realsense", "software", "sim", "playback"):
        p.error(f"--source: expected realsense[:SERIAL], software, sim or playback:FILE.db3, got {a.source!r}")
    if kind == "playback" and not a.source[len("playback:") :]:
        p.error("--source playback:FILE.db3: the file is missing")
    if kind == "playback" and a.record:
        p.error("--record: not with --source playback (the recording exists)")
    if kind != "software":
        for opt in ("box", "sphere", "drop_every", "vanish_after", "inject_log", "timestamp_domain"):
            if getattr(a, opt) is not None:
                p.error(f"--{opt.replace('_', '-')}: only with --source software")
    if a.sphere is not None and a.sphere[3] <= 0:
        p.error(f"--sphere: expected a radius > 0, got {a.sphere[3]}")
    if a.box is not None and not all(s > 0 for s in a.box[3:]):
        p.error(f"--box: expected sizes > 0, got {a.box[3:]}")
    if a.crop is not None and not all(a.crop[i] < a.crop[i + 1] for i in (0, 2, 4)):
        p.error(f"--crop: expected xmin < xmax, ymin < ymax, zmin < zmax, got {a.crop}")
    if a.stats_json:
        # Written at exit, after a run of any length: refused up front, not at the end.
        path = os.path.abspath(a.stats_json)
        parent = os.path.dirname(path)
        if not os.path.isdir(parent):
            p.error(f"--stats-json {a.stats_json}: folder {parent} does not exist")
        if os.path.isdir(path):
            p.error(f"--stats-json {a.stats_json}: is a folder")
        if not os.access(parent, os.W_OK):
            p.error(f"--stats-json {a.stats_json}: folder {parent} is not writable")
    return a
