"""End-to-end checks of knead-camera (services/camera) with its software source: a KNOWN box,
EE sphere and table, σ = 1 mm, under a private bus prefix, read back with the PyPI iceoryx2
binding and the ctypes mirrors of tools/python/knead_blocks.py.

usage: camera_check.py            the checks below, one JSON line of figures, exit 1 on a failure
       camera_check.py --soak 60  30 Hz for 60 s, a benchmark: frames lost/dropped, latency
                                  arrival → publish and injection → publish p50/p99/max
                                  (fails only on a wrong result or published + lost ≠ in)

No assertion depends on the machine's load (the driver's reader, buffer 8, may miss clouds;
the software device's queue may drop frames under a stall; both are accounted, reported);
wall-clock limits are hang guards, ≥ 10× the nominal time.

Checks:
  bus   the service's QoS, layout-hash attribute and event service as the Rust bus opens
        them (this driver opens camera/points and robot/state with the values written out
        here, so a mismatch fails to open), and notifications arrive;
  a     every point lies on the box's surface: p99 ≤ 3σ and max ≤ 6σ of the distance (a
        Gaussian's largest of ~10⁶ draws is ≈ 5σ: "every point within 3σ" cannot hold for
        Gaussian noise, so 3σ is asked of the p99); no point within 3σ of the table, none
        within r + 3σ of the sphere's centre (nor on the clutter boxes outside the workspace
        box: the crop); the box's top is seen (coverage); again with
        the table raised 1 cm off z = 0 (the fit finds it: it is not assumed);
  b     header: seq strictly increasing within 1 … published (misses reported), frames_in =
        published + lost; origin_stamp_ns strictly increasing and ≤ stamp_ns; global_time
        stamps (CLOCK_REALTIME of the readout, like a D4xx, 2–8 ms after the exposure's
        middle, drawn per frame, which the frames' sensor_timestamp/frame_timestamp metadata
        give): the mapped exposure within 1 ms of the true one for 9 frames in 10 (the
        source's --inject-log, matched by frame number through the service's
        $KNEAD_CAMERA_FRAME_LOG; µs when right, reported; a stamp of the readout or the
        arrival is ≥ 2 ms off every frame and ≈ 7 ms at p90, a constant lag subtracted ≈
        2.4 ms at p90); the frame whose lag spans the counter's wrap within 2 ms; not
        clamped to the arrival (a wrong mapping is: every frame);
        scene_time_ns = origin − (state stamp − state scene time) of the robot/state this
        driver publishes; inputs[0] is one of its samples; mode, pose, σ as configured;
  clock_hw  --timestamp-domain hardware (the estimator): origin strictly increasing, ≤
        stamp_ns, never after the arrival, within 3 ms of the true exposure for 9 frames in
        10 after the first 10 (its error is the least transport delay, 0.1 ms here; the
        readout or the arrival is ≈ 7 ms off at p90);
  c     --drop-every 5: frames_dropped ≥ the skipped frame numbers and exactly the skipped
        plus those injected but not received (the inject log against the stats and the
        frame numbers published);
  d     --vanish-after 10: exit 3, the device-vanished message, 1 … 10 clouds (none after);
  e     --record then --source playback: every recorded frame (counted in the .db3 itself)
        is published, and passes (a);
  f     bad extrinsics files (missing, TOML syntax, missing field, wrong shape, non-finite,
        not orthonormal, a mirror, another camera's serial), a recording without a z16 depth
        stream and an unknown RealSense serial, --stats-json/--inject-log into a missing
        folder or onto a folder, non-finite float options: exit 2, one line `knead-camera: …`
        naming the file and the field (the device, the serial, the option);
  g     an existing camera/points service with another layout hash: exit 2, named;
  sig   SIGTERM: exit 0 with the stats written."""

import argparse
import ctypes
import json
import os
import signal
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
import tomllib
from pathlib import Path

# One BLAS thread: OpenBLAS workers spin between small products and take the CPU the
# service is being measured on (knead_camera/__main__.py does the same).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools" / "python"))
import iceoryx2 as iox2  # noqa: E402
import knead_blocks as kb  # noqa: E402

sys.path.insert(0, str(REPO / "services" / "camera"))
from knead_camera.sources.software import WRAP_FRAME  # noqa: E402

CAMERA = REPO / "services" / "camera" / "knead-camera"
EXTRINSICS = REPO / "services" / "camera" / "sim-camera.toml"
SCENE = REPO / "shared" / "scenes" / "flatten.toml"
SIGMA = 0.001
BOX = (0.0, 0.0, 0.02, 0.06, 0.06, 0.04)  # the scene's dough block
SPHERE = (0.085, -0.03, 0.055, 0.02)  # in view, 3.5 cm clear of the box
# Two boxes on the table in view but outside the scene's workspace box (x, y within ±0.3 m):
# only the crop removes them (≈ 6000 pixels each), and one point of theirs left fails (a).
CLUTTER = ((-0.36, 0.0, 0.03, 0.06, 0.06, 0.06), (0.0, 0.36, 0.03, 0.06, 0.06, 0.06))
TABLE = 0.0  # the scene's table
# The "raised" run: the table 1 cm above the world's z = 0 (the fit must find it, not assume
# it), the box on it.
RAISED = 0.01

# The QoS of the two services (shared/blocks/src/block.rs), written out independently of
# the service's own table.
QOS = {
    "robot/state": dict(max_publishers=2, max_subscribers=8, buffer=2048, history=0),
    "camera/points": dict(max_publishers=2, max_subscribers=5, buffer=8, history=0),
}
HASH = {name: f"{h:016x}" for _cls, name, h, _t, _b in kb.BLOCKS}


class Failures:
    def __init__(self):
        self.items = []

    def check(self, ok, what):
        if not ok:
            self.items.append(what)
            print(f"FAIL {what}", file=sys.stderr, flush=True)
        return ok


F = Failures()


# ---- the bus ---------------------------------------------------------------------------


class Bus:
    def __init__(self, prefix):
        self.prefix = prefix
        iox2.set_log_level(iox2.LogLevel.Error)
        self.config = iox2.config.default()
        self.config.global_cfg.prefix = iox2.FileName.new(prefix)
        self.node = iox2.NodeBuilder.new().config(self.config).create(iox2.ServiceType.Ipc)

    def open(self, service, cls, layout_hash=None):
        q = QOS[service]
        name = iox2.ServiceName.new("knead/" + service)
        verifier = iox2.AttributeVerifier.new().require(
            iox2.AttributeKey.new("knead.layout_hash"), iox2.AttributeValue.new(layout_hash or HASH[service])
        )
        data = (
            self.node.service_builder(name)
            .publish_subscribe(cls)
            .max_publishers(q["max_publishers"])
            .max_subscribers(q["max_subscribers"])
            .subscriber_max_buffer_size(q["buffer"])
            .history_size(q["history"])
            .enable_safe_overflow(True)
            .open_or_create_with_attributes(verifier)
        )
        event = (
            self.node.service_builder(name)
            .event()
            .max_listeners(q["max_subscribers"] + 2)
            .max_notifiers(q["max_publishers"] + 2)
            .open_or_create()
        )
        return data, event


class StatePublisher(threading.Thread):
    """robot/state at 1 kHz, the EE at the sphere's centre; scene time = stamp − epoch."""

    def __init__(self, bus, position):
        super().__init__(daemon=True)
        self.data, self.event = bus.open("robot/state", kb.RobotState)
        self.pub = self.data.publisher_builder().create()
        self.notifier = self.event.notifier_builder().create()
        self.position = position
        self.epoch = time.monotonic_ns()
        self.sent = {}  # seq → stamp
        self.halt = threading.Event()
        self.seq = 0

    def run(self):
        t_next = time.monotonic()
        while not self.halt.is_set():
            s = self.pub.loan_uninit()
            blk = kb.RobotState.from_address(s.payload_ptr)
            ctypes.memset(s.payload_ptr, 0, ctypes.sizeof(kb.RobotState))
            self.seq += 1
            blk.ee_position[:] = self.position
            blk.ee_orientation[:] = (0.0, 0.0, 0.0, 1.0)
            blk.header.seq = self.seq
            stamp = time.monotonic_ns()
            blk.header.stamp_ns = stamp
            blk.header.scene_time_ns = stamp - self.epoch
            blk.header.origin_stamp_ns = stamp
            s.assume_init().send()
            self.notifier.notify()
            self.sent[self.seq] = stamp
            t_next += 0.001
            d = t_next - time.monotonic()
            if d > 0:
                time.sleep(d)
            else:
                t_next = time.monotonic()

    def stop(self):
        self.halt.set()
        self.join(2)


class CloudReader(threading.Thread):
    """Reads every camera/points sample; keeps the header fields, and the points unless
    `keep_points` is False (then calls `on_points(points)` for every `every`-th cloud)."""

    def __init__(self, bus, keep_points=True, on_points=None, every=1):
        super().__init__(daemon=True)
        self.data, self.event = bus.open("camera/points", kb.PointCloud)
        self.sub = self.data.subscriber_builder().buffer_size(8).create()
        self.listener = self.event.listener_builder().create()
        self.keep_points, self.on_points, self.every = keep_points, on_points, every
        self.headers, self.points, self.meta = [], [], []
        self.notifications = 0
        self.halt = threading.Event()

    def run(self):
        while not self.halt.is_set():
            self.notifications += len(self.listener.timed_wait(iox2.Duration.from_millis(5)))
            while True:
                s = self.sub.receive()
                if s is None:
                    break
                b = s.payload().contents
                h = b.header
                n = int(b.count)
                self.headers.append(
                    (h.seq, h.stamp_ns, h.scene_time_ns, h.origin_stamp_ns, h.inputs[0].stamp_ns, h.inputs[0].seq, h.inputs[0].recv_ns, h.flags)
                )
                self.meta.append((n, int(b.mode), tuple(b.camera_pose), float(b.noise_sigma)))
                if n <= kb.MAX_POINTS and (self.keep_points or (self.on_points and len(self.headers) % self.every == 0)):
                    pts = np.ctypeslib.as_array(b.points)[: 3 * n].reshape(n, 3).copy()
                    if self.keep_points:
                        self.points.append(pts)
                    else:
                        self.on_points(pts)
                s.delete()

    def stop(self):
        time.sleep(0.05)
        self.halt.set()
        self.join(2)


# ---- the service -------------------------------------------------------------------------


def start_camera(prefix, *args, wait_ready=True, frame_log=None):
    env = dict(os.environ, KNEAD_BUS_PREFIX=prefix)
    if frame_log:
        env["KNEAD_CAMERA_FRAME_LOG"] = str(frame_log)
    p = subprocess.Popen(
        [str(CAMERA), "--scene", str(SCENE), *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    if wait_ready:
        line = p.stdout.readline()
        if line.strip() != "ready":
            p.kill()
            out, err = p.communicate()
            raise RuntimeError(f"knead-camera did not start: {line!r} {err.strip()}")
    return p


def finish(p, timeout=120):
    # A hang guard, not a timing bound: ≥ 10× what any run here takes on an idle machine.
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        err += "\n(killed: timeout)"
    return p.returncode, err


def software_args(tmp, name, *extra, sphere=True, box=BOX, table=TABLE):
    a = [
        "--source", "software", "--extrinsics", EXTRINSICS, "--noise-sigma", SIGMA,
        "--box", ",".join(map(str, box)), "--table-height", table, "--quiet",
        "--stats-json", tmp / f"{name}.json",
    ]
    for c in CLUTTER:
        a.append("--clutter=" + ",".join(map(str, c)))  # "=": the value starts with "-"
    if sphere:
        a += ["--sphere", ",".join(map(str, SPHERE[:2] + (SPHERE[2] + table - TABLE, SPHERE[3])))]
    return a + list(extra)


def load(path):
    with open(path) as f:
        return json.load(f)


def table(path, cols):
    """A whitespace-separated integer table (the inject log, the service's frame log)."""
    rows = [[int(v) for v in line.split()] for line in Path(path).read_text().split("\n") if line.strip()]
    return np.array(rows, np.int64).reshape(-1, cols)


def seq_accounting(tag, seq, published):
    """The reader (buffer 8, safe overflow) may miss clouds under load, so how many it
    missed is a figure (published − received). What must hold: seq increases strictly and
    stays within 1 … published (the service numbers its clouds 1, 2, … as it publishes them,
    so a seq beyond the published count, or a repeat, is a numbering fault)."""
    n = len(seq)
    F.check(bool(np.all(np.diff(seq) > 0)), f"{tag}: seq not strictly increasing")
    if not n:
        return 0
    F.check(seq[0] >= 1 and seq[-1] <= published and n <= published,
            f"{tag}: {n} received with seq {int(seq[0])} … {int(seq[-1])}, {published} published")
    return int(published - n)


def match_frames(tag, hdr, flog, inj):
    """Each received cloud (by seq) → its frame number (the service's frame log) → the
    injected frame (the inject log). Returns [(publish index, exposure_ns, injection_ns)]
    per received cloud, and checks the logs agree with what the bus carried."""
    by_seq = {int(r[0]): (i, r) for i, r in enumerate(flog)}
    by_fn = {int(r[0]): r for r in inj}
    out = []
    ok = True
    for h in hdr:
        got = by_seq.get(int(h[0]))
        if got is None or int(got[1][1]) not in by_fn or got[1][3] != h[3] or got[1][4] != h[1]:
            ok = False
            continue
        i, r = got
        out.append((i, by_fn[int(r[1])][1], by_fn[int(r[1])][2]))
    F.check(ok and len(out) == len(hdr), f"{tag}: a received cloud is not in the service's frame log, or not an injected frame")
    return np.array(out, np.int64).reshape(-1, 3)


def ms_figures(a):
    a = np.asarray(a, float)
    if not len(a):
        return {"p50": None, "p90": None, "p99": None, "max": None}
    return {"p50": float(np.median(a)), "p90": float(np.percentile(a, 90)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def check_exposure_metadata(name, st, frames, inject_log, figures):
    """Every frame's exposure came from its metadata: the lag the source injects (2–8 ms);
    the frame whose lag spans the device counter's wrap (WRAP_FRAME) is stamped within 2 ms
    of its exposure (a wrap not undone is off by 71 min, or clamped to the arrival ≥ 2 ms
    late). `frames` is the service's frame log; returns whether the wrap frame was in it."""
    F.check(st.get("frames_without_exposure_metadata") == 0,
            f"{name}: {st.get('frames_without_exposure_metadata')} frames stamped without their exposure metadata")
    lag = st.get("exposure_lag_ns")
    F.check(lag is not None and 2_000_000 <= lag <= 8_000_000, f"{name}: exposure lag {lag} ns, expected 2–8 ms")
    exposure = {int(r[0]): int(r[1]) for r in inject_log}
    wrap = [int(r[3]) - exposure[int(r[1])] for r in frames if int(r[1]) == WRAP_FRAME and int(r[1]) in exposure]
    if wrap:
        figures[f"{name}_wrap_frame_error_ms"] = wrap[0] / 1e6
        F.check(abs(wrap[0]) <= 2_000_000, f"{name}: frame {WRAP_FRAME} (its lag spans the counter's wrap) stamped {wrap[0] / 1e6} ms off its exposure")
    return bool(wrap)


# ---- geometry ------------------------------------------------------------------------------


def box_distance(p, box=BOX):
    c = np.array(box[:3])
    h = 0.5 * np.array(box[3:])
    q = np.abs(p - c) - h
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = -np.minimum(q.max(axis=1), 0.0)
    return outside + inside  # unsigned distance to the box's surface


class Geometry:
    """Accumulates the (a) figures over clouds."""

    def __init__(self, box=BOX, table=TABLE):
        self.box, self.table = box, table
        self.d = []
        self.table_leaks = self.sphere_leaks = 0
        self.counts = []
        self.top_fraction = []

    def add(self, pts):
        self.counts.append(len(pts))
        if not len(pts):
            return
        self.d.append(box_distance(pts, self.box) / SIGMA)
        self.table_leaks += int((pts[:, 2] < self.table + 3 * SIGMA).sum())
        c = np.array(SPHERE[:3])
        self.sphere_leaks += int((np.linalg.norm(pts - c, axis=1) < SPHERE[3] + 3 * SIGMA).sum())
        top = np.abs(pts[:, 2] - (self.box[2] + 0.5 * self.box[5])) < 3 * SIGMA
        self.top_fraction.append(float(top.mean()))

    def figures(self):
        d = np.concatenate(self.d) if self.d else np.zeros(0)
        return {
            "max_sigma": float(d.max()) if len(d) else None,
            "p99_sigma": float(np.percentile(d, 99)) if len(d) else None,
            "beyond_3_sigma": int((d > 3).sum()),
            "beyond_6_sigma": int((d > 6).sum()),
            "points": int(len(d)),
            "table_leaks": self.table_leaks,
            "sphere_leaks": self.sphere_leaks,
            "min_count": min(self.counts) if self.counts else 0,
            "top_fraction_min": min(self.top_fraction) if self.top_fraction else 0.0,
        }

    def verdict(self, tag):
        g = self.figures()
        F.check(g["points"] > 0, f"{tag}: no points published")
        if g["points"]:
            F.check(g["p99_sigma"] <= 3.0, f"{tag}: p99 distance to the box {g['p99_sigma']:.2f}σ > 3σ")
            F.check(g["max_sigma"] <= 6.0, f"{tag}: max distance to the box {g['max_sigma']:.2f}σ > 6σ")
        F.check(g["table_leaks"] == 0, f"{tag}: {g['table_leaks']} points within 3σ of the table")
        F.check(g["sphere_leaks"] == 0, f"{tag}: {g['sphere_leaks']} points within r + 3σ of the sphere")
        F.check(g["min_count"] >= 2000, f"{tag}: a cloud with only {g['min_count']} points")
        F.check(g["top_fraction_min"] >= 0.2, f"{tag}: the box top is {g['top_fraction_min']:.2f} of a cloud (< 0.2)")
        return g


def quat_matrix(q):
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


# ---- the checks ----------------------------------------------------------------------------


def check_bus_attributes(bus):
    name = iox2.ServiceName.new("knead/camera/points")
    d = iox2.Service.details(name, bus.config, iox2.MessagingPattern.PublishSubscribe, iox2.ServiceType.Ipc)
    vals = [v.to_string() for v in d.attributes().key_values(iox2.AttributeKey.new("knead.layout_hash"))] if d else []
    F.check(vals == [HASH["camera/points"]], f"bus: camera/points layout hash attribute {vals}")


def check_main(tmp, prefix, figures):
    """(a), (b), bus, sig: 60+ frames (global_time domain), then SIGTERM."""
    bus = Bus(prefix)
    states = StatePublisher(bus, SPHERE[:3])
    states.start()
    log = tmp / "inject.log"
    flog = tmp / "frames.log"
    reader = CloudReader(bus)  # first: it sees seq 1 (the service opens the existing service)
    reader.start()
    p = start_camera(prefix, *software_args(tmp, "main", "--inject-log", log), frame_log=flog)
    check_bus_attributes(bus)
    t0 = time.monotonic()
    t_end = t0 + 60  # 2 s at 30 Hz when idle: the wait only ends early
    while len(reader.headers) < 61 and time.monotonic() < t_end:
        time.sleep(0.02)
    figures["main_wait_s"] = round(time.monotonic() - t0, 2)
    p.send_signal(signal.SIGTERM)
    rc, err = finish(p)
    reader.stop()
    states.stop()
    F.check(rc == 0, f"sig: SIGTERM → exit {rc}, expected 0 ({err.strip()[-300:]})")
    st = load(tmp / "main.json") if (tmp / "main.json").exists() else None
    F.check(st is not None, "sig: no stats written at SIGTERM")
    F.check(reader.notifications > 0, "bus: no event notification on knead/camera/points")
    hdr = np.array(reader.headers, dtype=np.int64) if reader.headers else np.zeros((0, 8), np.int64)
    n = len(hdr)
    F.check(n >= 60, f"a/b: only {n} clouds received in {figures['main_wait_s']} s")
    if st:
        # Everything accounted for; how many were lost or dropped is a figure (a stall of
        # the loaded machine may overflow the device's queue).
        F.check(st["frames_in"] == st["frames_published"] + st["frames_lost"],
                f"b: frames_in {st['frames_in']} ≠ published {st['frames_published']} + lost {st['frames_lost']}")
        figures["reader_missed"] = seq_accounting("b", hdr[:, 0], st["frames_published"])
        figures["frames_lost"] = st["frames_lost"]
        figures["frames_dropped"] = st["frames_dropped"]
        figures["latency_p50_ms"] = st["latency_ms"]["p50"]
        figures["latency_p99_ms"] = st["latency_ms"]["p99"]
        figures["latency_max_ms"] = st["latency_ms"]["max"]
        figures["clock_offset_ns"] = st["clock_offset_ns"]
        F.check(st.get("timestamp_domain") == "global_time" and st.get("clock_mapping") == "realtime − monotonic",
                f"b: timestamp domain {st.get('timestamp_domain')!r}, mapping {st.get('clock_mapping')!r}")
    geo = Geometry()
    for pts in reader.points:
        geo.add(pts)
    g = geo.verdict("a")
    figures.update({k: g[k] for k in ("max_sigma", "p99_sigma", "beyond_3_sigma", "beyond_6_sigma", "points")})
    figures["frames"] = n
    if not n or not st:
        return
    seq, stamp, scene, origin, in_stamp, in_seq, in_recv, flags = hdr.T
    F.check(bool(np.all(np.diff(origin) > 0)), "b: origin_stamp_ns not strictly increasing")
    F.check(bool(np.all(origin <= stamp)), "b: origin_stamp_ns after stamp_ns")
    F.check(bool(np.all(flags == 0)), "b: flags not 0")
    # The exposure against the injection, matched by frame number: global_time is the host's
    # CLOCK_REALTIME, mapped by the realtime − monotonic offset: exact to µs from the first
    # frame (reported), and must be within 20 ms on any machine (a wrong mapping is off by
    # the offset, ~10⁹ s).
    frames = table(flog, 5)
    F.check(len(frames) == st["frames_published"], f"b: frame log has {len(frames)} rows, {st['frames_published']} published")
    m = match_frames("b", hdr, frames, table(log, 3))
    err_ms = np.abs(origin[: len(m)] - m[:, 1]) / 1e6 if len(m) == n else np.zeros(0)
    e = ms_figures(err_ms)
    figures["exposure_error_global_ms_p50"] = e["p50"]
    figures["exposure_error_global_ms_max"] = e["max"]
    # p90, not max: a preemption between the two clock reads of a realtime − monotonic
    # sample (the source's or the service's) can move a single frame on a loaded machine.
    F.check(len(err_ms) > 0 and e["p90"] <= 1.0, f"b: mapped exposure (global_time) {e['p90']} ms from the true one at p90 (> 1 ms)")
    figures["wrap_checked"] = check_exposure_metadata("b", st, frames, table(log, 3), figures)
    # The service clamps an exposure mapped after the frame's arrival to the arrival, which
    # is within the transport delay of the truth: a wrong mapping would pass the bound above
    # clamped. Right, a frame is clamped only if both realtime − monotonic samples (the
    # source's, the service's) are off by more than its transport delay (≥ 0.1 ms): nominally
    # none; wrong, every frame.
    clamped = st["exposure_after_arrival"]
    figures["exposure_after_arrival_global"] = clamped
    F.check(clamped <= st["frames_published"] // 2, f"b: {clamped} of {st['frames_published']} exposures mapped after their arrival (a wrong clock mapping)")
    F.check(bool(np.all((stamp - origin) < 10e9)), "b: stamp_ns more than 10 s after the exposure")
    # Scene time from the robot/state this driver sent: scene = stamp − epoch.
    F.check(bool(np.all(np.abs(scene - (origin - states.epoch)) <= 1000)), "b: scene_time_ns ≠ origin − (state stamp − state scene time)")
    F.check(all(states.sent.get(int(s_)) == int(t_) for s_, t_ in zip(in_seq, in_stamp)), "b: inputs[0] is not a robot/state sample sent")
    F.check(bool(np.all(in_recv >= in_stamp)), "b: inputs[0].recv_ns before its stamp")
    counts, modes, poses, sigmas = zip(*reader.meta)
    F.check(set(modes) == {1}, f"b: mode {set(modes)}, expected 1 (DEPTH)")
    F.check(set(sigmas) == {SIGMA}, f"b: noise_sigma {set(sigmas)}, expected {SIGMA}")
    F.check(max(counts) <= kb.MAX_POINTS, "b: count above MAX_POINTS")
    with open(EXTRINSICS, "rb") as f:
        e = tomllib.load(f)["extrinsics"]
    pose = np.array(poses[0])
    F.check(len(set(poses)) == 1, "b: camera_pose changes")
    F.check(np.allclose(pose[:3], e["translation"], atol=1e-9), f"b: camera_pose translation {pose[:3]}")
    F.check(abs(np.linalg.norm(pose[3:]) - 1) < 1e-9, "b: camera_pose quaternion not unit")
    F.check(np.allclose(quat_matrix(pose[3:]), np.array(e["rotation"]), atol=1e-9), "b: camera_pose quaternion ≠ the extrinsics' rotation")
    F.check(all(np.isfinite(p).all() for p in reader.points), "b: non-finite points")


def check_clock_hw(tmp, prefix, figures):
    """(b) on the estimator's path: --timestamp-domain hardware (an arbitrary device epoch)."""
    bus = Bus(prefix)
    log = tmp / "hw_inject.log"
    flog = tmp / "hw_frames.log"
    reader = CloudReader(bus, keep_points=False)
    reader.start()
    p = start_camera(prefix, *software_args(tmp, "clock_hw", "--timestamp-domain", "hardware", "--frames", 40,
                                            "--inject-log", log, sphere=False), frame_log=flog)
    rc, err = finish(p)
    reader.stop()
    F.check(rc == 0, f"clock_hw: exit {rc} ({err.strip()[-300:]})")
    st = load(tmp / "clock_hw.json")
    F.check(st.get("timestamp_domain") == "hardware_clock" and st.get("clock_mapping") == "filtered-minimum estimate",
            f"clock_hw: timestamp domain {st.get('timestamp_domain')!r}, mapping {st.get('clock_mapping')!r}")
    hdr = np.array(reader.headers, dtype=np.int64).reshape(-1, 8)
    F.check(len(hdr) > 0, "clock_hw: no clouds received")
    seq_accounting("clock_hw", hdr[:, 0], st["frames_published"])
    frames = table(flog, 5)
    F.check(len(frames) == st["frames_published"] == 40, f"clock_hw: frame log has {len(frames)} rows, {st['frames_published']} published")
    # Every published frame (the frame log) and every received one (the bus) agree.
    origin, stamp = frames[:, 3], frames[:, 4]
    F.check(bool(np.all(np.diff(origin) > 0)) and bool(np.all(np.diff(hdr[:, 3]) > 0)), "clock_hw: origin_stamp_ns not strictly increasing")
    F.check(bool(np.all(origin <= stamp)) and bool(np.all(hdr[:, 3] <= hdr[:, 1])), "clock_hw: origin_stamp_ns after stamp_ns")
    match_frames("clock_hw", hdr, frames, table(log, 3))
    inj = {int(r[0]): r for r in table(log, 3)}
    ok = all(int(fn) in inj for fn in frames[:, 1])
    F.check(ok, "clock_hw: a published frame number was never injected")
    if not ok:
        return
    true = np.array([inj[int(fn)][1] for fn in frames[:, 1]], np.int64)
    # The filtered minimum needs a few frames to meet a fast one (the first is 6 ms late).
    err_ms = np.abs(origin - true)[10:] / 1e6
    e = ms_figures(err_ms)
    figures["exposure_error_hw_ms_p50"] = e["p50"]
    figures["exposure_error_hw_ms_max"] = e["max"]
    # p90: a frame that waited in librealsense's queue while the service was descheduled
    # arrives late, and the filtered minimum's leak moves later frames by µs only. Its error
    # here is 0.7–1.1 ms (the GIL hand-over from the in-process injecting thread is in every
    # arrival); 3 ms still fails a stamp of the readout or arrival (≈ 7 ms off at p90).
    F.check(len(err_ms) > 0 and e["p90"] <= 3.0, f"clock_hw: mapped exposure {e['p90']} ms from the true one at p90 after 10 frames (> 3 ms)")
    # The software device may drop a frame under a stall: the wrap frame is asked of one
    # of the two runs (main and this), not of each.
    wrapped = check_exposure_metadata("clock_hw", st, frames, table(log, 3), figures)
    F.check(wrapped or figures.get("wrap_checked", True), f"clock_hw and b: frame {WRAP_FRAME} (the counter's wrap) published in neither run")
    # The filtered minimum never maps after the arrival (its offset ≤ arrival − device).
    F.check(st["exposure_after_arrival"] == 0, f"clock_hw: {st['exposure_after_arrival']} exposures mapped after their arrival")


def check_raised_table(tmp, prefix, figures):
    """(a) with the table 1 cm above z = 0: found by the fit, removed, the box kept."""
    box = BOX[:2] + (BOX[2] + RAISED,) + BOX[3:]
    reader = CloudReader(Bus(prefix))
    reader.start()
    p = start_camera(prefix, *software_args(tmp, "raised", "--frames", 20, sphere=False, box=box, table=RAISED))
    rc, err = finish(p)
    reader.stop()
    F.check(rc == 0, f"a (raised table): exit {rc} ({err.strip()[-300:]})")
    geo = Geometry(box=box, table=RAISED)
    for pts in reader.points:
        geo.add(pts)
    g = geo.verdict("a (raised table)")
    st = load(tmp / "raised.json")
    plane = st["plane"]
    F.check(plane is not None and abs(plane["offset"] - RAISED) < 0.2 * SIGMA and plane["normal"][2] > 0.99999,
            f"a (raised table): plane {plane}, expected z = {RAISED}")
    figures["raised_table_max_sigma"] = g["max_sigma"]
    figures["raised_table_plane_offset_mm"] = plane["offset"] * 1e3 if plane else None


def check_drops(tmp, prefix, figures):
    """(c): frames_dropped is exact against what happened: the frame numbers the source
    skipped plus those injected but dropped before the service (the device's queue
    overflows if the service stalls: on a loaded machine, not a failure)."""
    bus = Bus(prefix)
    log = tmp / "drop.log"
    flog = tmp / "drop_frames.log"
    p = start_camera(prefix, *software_args(tmp, "drop", "--drop-every", 5, "--frames", 30, "--inject-log", log, sphere=False), frame_log=flog)
    rc, err = finish(p)
    F.check(rc == 0, f"c: exit {rc} ({err.strip()[-300:]})")
    st = load(tmp / "drop.json")
    first, last = st["frame_numbers"]
    in_range = range(first, last + 1)
    expected = sum(1 for i in in_range if i % 5 == 0)
    injected = {int(line.split()[0]) for line in log.read_text().split("\n") if line}
    skipped = [i for i in in_range if i not in injected]
    injected_in_range = len(in_range) - len(skipped)
    queue_dropped = injected_in_range - st["frames_in"]
    F.check(expected == len(skipped), f"c: the source skipped {len(skipped)} frame numbers, expected {expected}")
    F.check(st["frames_injected"] == len(injected), f"c: stats say {st['frames_injected']} injected, the log {len(injected)}")
    F.check(queue_dropped >= 0, f"c: the service received {st['frames_in']} frames of {injected_in_range} injected in {first} … {last}")
    F.check(st["frames_dropped"] >= expected, f"c: frames_dropped {st['frames_dropped']} < the {expected} skipped")
    F.check(st["frames_dropped"] == len(skipped) + queue_dropped,
            f"c: frames_dropped {st['frames_dropped']} ≠ {len(skipped)} skipped + {queue_dropped} injected, not received")
    F.check(st["frames_published"] == 30 and st["frames_in"] == st["frames_published"] + st["frames_lost"],
            f"c: published {st['frames_published']}, lost {st['frames_lost']}, in {st['frames_in']}")
    # The frame numbers the service published: all injected, increasing; with nothing lost
    # their gaps are exactly frames_dropped.
    fns = table(flog, 5)[:, 1]
    F.check(bool(np.all(np.diff(fns) > 0)) and all(int(f) in injected for f in fns), "c: published frame numbers not increasing injected ones")
    if st["frames_lost"] == 0 and len(fns):
        gaps = int(fns[0] - first) + int(np.sum(np.diff(fns) - 1)) + int(last - fns[-1])
        F.check(gaps == st["frames_dropped"], f"c: frame-number gaps published {gaps} ≠ frames_dropped {st['frames_dropped']}")
    figures["drops_counted"] = st["frames_dropped"]
    figures["drops_skipped"] = len(skipped)
    figures["drops_in_queue"] = queue_dropped
    del bus


def check_vanish(tmp, prefix, figures):
    bus = Bus(prefix)
    reader = CloudReader(bus, keep_points=False)
    reader.start()
    p = start_camera(prefix, *software_args(tmp, "vanish", "--vanish-after", 10, "--timeout", 1.0, sphere=False))
    t0 = time.monotonic()
    rc, err = finish(p)
    wall = time.monotonic() - t0
    reader.stop()
    F.check(rc == 3, f"d: exit {rc}, expected 3 ({err.strip()[-300:]})")
    lines = [line for line in err.strip().split("\n") if line]
    F.check(
        bool(lines) and lines[-1].startswith("knead-camera: device knead software depth") and "vanished" in lines[-1],
        f"d: message {lines[-1:] if lines else err!r}",
    )
    # 10 injected; a stall may overflow the device's queue (fewer), never more.
    st = load(tmp / "vanish.json")
    F.check(1 <= len(reader.headers) <= st["frames_published"] <= 10, f"d: {len(reader.headers)} clouds received, {st['frames_published']} published, expected 1 … 10")
    F.check(wall < 120.0, f"d: the vanished device was noticed after {wall:.1f} s")
    figures["vanish_exit"] = rc
    figures["vanish_wall_s"] = round(wall, 2)


def check_record_playback(tmp, prefix, figures):
    bus = Bus(prefix)
    states = StatePublisher(bus, SPHERE[:3])
    states.start()
    rec = tmp / "rec.db3"
    p = start_camera(prefix, *software_args(tmp, "record", "--record", rec, "--frames", 20))
    rc, err = finish(p)
    F.check(rc == 0, f"e: record exit {rc} ({err.strip()[-300:]})")
    st = load(tmp / "record.json")
    db = sqlite3.connect(str(rec))
    n_rec = db.execute(
        "select count(*) from messages m join topics t on m.topic_id = t.id where t.name like '%/image/data%'"
    ).fetchone()[0]
    db.close()
    F.check(n_rec == st["frames_injected"] and n_rec >= 20, f"e: {n_rec} frames in the file, {st['frames_injected']} injected")
    reader = CloudReader(bus)
    reader.start()
    p = start_camera(prefix, "--source", f"playback:{rec}", "--extrinsics", EXTRINSICS, "--noise-sigma", SIGMA, "--quiet", "--stats-json", tmp / "play.json")
    rc, err = finish(p)
    reader.stop()
    states.stop()
    F.check(rc == 0, f"e: playback exit {rc} ({err.strip()[-300:]})")
    sp = load(tmp / "play.json")
    F.check(sp["frames_published"] == n_rec, f"e: playback published {sp['frames_published']}, recorded {n_rec}")
    seq_accounting("e", np.array([h[0] for h in reader.headers], np.int64), sp["frames_published"])
    F.check(sp["frames_dropped"] == 0, f"e: playback dropped {sp['frames_dropped']}")
    geo = Geometry()
    for pts in reader.points:
        geo.add(pts)
    g = geo.verdict("e")
    figures["playback_frames"] = len(reader.headers)
    figures["recorded_frames"] = n_rec
    figures["playback_max_sigma"] = g["max_sigma"]


BAD_FILES = {
    # name: (text or None for a missing file, what the message must name)
    "missing": (None, "not found"),
    "syntax": ("[extrinsics]\ntranslation = [0.2, -0.1\nrotation = 1\n", ":3:"),
    "no_section": ("[fit]\npositions = 8\nrms_mm = 0.3\nmax_mm = 0.6\n", "extrinsics"),
    "no_translation": ("[extrinsics]\nrotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n", "extrinsics.translation"),
    "shape": ("[extrinsics]\ntranslation = [0.2, 0.1, 0.3]\nrotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]\n", "extrinsics.rotation"),
    "non_finite": ("[extrinsics]\ntranslation = [nan, 0.1, 0.3]\nrotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n", "extrinsics.translation"),
    "not_orthonormal": ("[extrinsics]\ntranslation = [0.2, 0.1, 0.3]\nrotation = [[1.01, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n", "extrinsics.rotation"),
    "mirror": ("[extrinsics]\ntranslation = [0.2, 0.1, 0.3]\nrotation = [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n", "extrinsics.rotation"),
    "serial": (None, "extrinsics.serial"),
}


def make_infrared_recording(path):
    import pyrealsense2 as rs

    w, h = 64, 48
    dev = rs.software_device()
    dev.register_info(rs.camera_info.serial_number, "IR0001")
    sensor = dev.add_sensor("IR")
    intr = rs.intrinsics()
    intr.width, intr.height, intr.ppx, intr.ppy, intr.fx, intr.fy = w, h, w / 2, h / 2, 50.0, 50.0
    intr.model, intr.coeffs = rs.distortion.none, [0.0] * 5
    vs = rs.video_stream()
    vs.type, vs.index, vs.uid, vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = rs.stream.infrared, 1, 2, w, h, 30, 1, rs.format.y8
    vs.intrinsics = intr
    prof = sensor.add_video_stream(vs, True).as_video_stream_profile()
    rec = rs.recorder(str(path), dev)
    rsensor = rec.query_sensors()[0]
    q = rs.frame_queue(8, True)
    rsensor.open(rsensor.get_stream_profiles()[0])
    rsensor.start(q)
    for i in range(1, 4):
        f = rs.software_video_frame()
        f.pixels, f.bpp, f.stride = np.zeros((h, w), np.uint8), 1, w
        f.timestamp, f.domain, f.frame_number, f.profile = 1000.0 * i, rs.timestamp_domain.global_time, i, prof
        sensor.on_video_frame(f)
    rsensor.stop()
    rsensor.close()
    del rsensor, rec  # the recorder finishes the file when destroyed


def check_bad_inputs(tmp, prefix, figures):
    ok = 0
    for name, (text, field) in BAD_FILES.items():
        path = tmp / f"bad_{name}.toml"
        if name == "serial":
            path.write_text(EXTRINSICS.read_text().replace('serial = ""', 'serial = "123456789012"'))
        elif text is not None:
            path.write_text(text)
        args = ["--source", "software", "--extrinsics", path, "--quiet", "--frames", 3]  # accepted: ends soon
        p = start_camera(prefix, *args, wait_ready=False)
        rc, err = finish(p)
        lines = [line for line in err.split("\n") if line]
        good = (
            rc == 2
            and len(lines) == 1
            and lines[0].startswith("knead-camera: ")
            and str(path) in lines[0]
            and field in lines[0]
        )
        ok += F.check(good, f"f: {name}: exit {rc}, stderr {err.strip()!r} (expected exit 2, one line naming {path} and {field!r})")
    # A recording without a z16 depth stream (an infrared-only one, made here).
    y8 = tmp / "infrared_only.db3"
    make_infrared_recording(y8)
    p = start_camera(prefix, "--source", f"playback:{y8}", "--frames", 3, "--quiet", wait_ready=False)
    rc, err = finish(p)
    lines = [line for line in err.split("\n") if line]
    ok += F.check(
        rc == 2 and len(lines) == 1 and str(y8) in lines[0] and "no z16 depth stream" in lines[0],
        f"f: infrared-only recording: exit {rc}, stderr {err.strip()!r}",
    )
    p = start_camera(prefix, "--source", "realsense:000000000000", "--extrinsics", EXTRINSICS, "--frames", 3, wait_ready=False)
    rc, err = finish(p)
    lines = [line for line in err.split("\n") if line]
    ok += F.check(
        rc == 2 and len(lines) == 1 and lines[0].startswith("knead-camera: ") and "000000000000" in lines[0],
        f"f: unknown serial: exit {rc}, stderr {err.strip()!r}",
    )
    # Options: an output into a missing folder, an unwritable inject log, non-finite floats.
    missing = tmp / "no_such_folder"
    for what, extra, names in [
        ("stats-json missing folder", ["--stats-json", missing / "s.json"], ("--stats-json", str(missing / "s.json"))),
        ("stats-json a folder", ["--stats-json", tmp], ("--stats-json", str(tmp))),
        ("inject-log missing folder", ["--inject-log", missing / "i.log"], ("--inject-log", str(missing / "i.log"))),
        ("inject-log a folder", ["--inject-log", tmp], ("--inject-log", str(tmp))),
        ("table-height nan", ["--table-height", "nan"], ("--table-height",)),
        ("table-height inf", ["--table-height", "inf"], ("--table-height",)),
        ("noise-sigma inf", ["--noise-sigma", "inf"], ("--noise-sigma",)),
        ("noise-sigma nan", ["--noise-sigma", "nan"], ("--noise-sigma",)),
        ("fov-y-deg nan", ["--fov-y-deg", "nan"], ("--fov-y-deg",)),
        ("plane-k inf", ["--plane-k", "inf"], ("--plane-k",)),
        ("ee-margin nan", ["--ee-margin", "nan"], ("--ee-margin",)),
        ("ee-max-age inf", ["--ee-max-age", "inf"], ("--ee-max-age",)),
        ("dropout nan", ["--dropout", "nan"], ("--dropout",)),
        ("timeout nan", ["--timeout", "nan"], ("--timeout",)),
        ("splat-radius inf", ["--splat-radius", "inf"], ("--splat-radius",)),
        ("sphere nan", ["--sphere", "0,0,nan,0.02"], ("--sphere",)),
        ("timestamp-domain", ["--timestamp-domain", "system"], ("--timestamp-domain",)),
    ]:
        p = start_camera(prefix, "--source", "software", "--extrinsics", EXTRINSICS, "--quiet", "--frames", 3, *extra, wait_ready=False)
        rc, err = finish(p)
        lines = [line for line in err.split("\n") if line]
        good = rc == 2 and len(lines) == 1 and lines[0].startswith("knead-camera: ") and all(x in lines[0] for x in names)
        ok += F.check(good, f"f: {what}: exit {rc}, stderr {err.strip()!r} (expected exit 2, one line naming {names})")
    F.check(not missing.exists(), f"f: {missing} was created")
    figures["bad_inputs_refused"] = ok


def check_layout_mismatch(tmp, prefix, figures):
    bus = Bus(prefix)
    squatter = bus.open("camera/points", kb.PointCloud, layout_hash="0123456789abcdef")
    p = start_camera(prefix, *software_args(tmp, "mismatch", sphere=False), wait_ready=False)
    rc, err = finish(p)
    F.check(rc == 2 and "layout hash 0123456789abcdef" in err and "knead/camera/points" in err, f"g: exit {rc}, stderr {err.strip()!r}")
    del squatter


def soak(tmp, prefix, seconds):
    """A benchmark: its figures are reported; it fails only on a wrong result or a frame
    unaccounted for (published + lost ≠ frames_in), not on a frame lost under load."""
    bus = Bus(prefix)
    states = StatePublisher(bus, SPHERE[:3])
    states.start()
    geo = Geometry()
    reader = CloudReader(bus, keep_points=False, on_points=geo.add, every=30)
    reader.start()
    log = tmp / "soak_inject.log"
    flog = tmp / "soak_frames.log"
    p = start_camera(prefix, *software_args(tmp, "soak", "--inject-log", log), frame_log=flog)
    time.sleep(seconds)
    p.send_signal(signal.SIGINT)
    rc, err = finish(p)
    reader.stop()
    states.stop()
    F.check(rc == 0, f"soak: SIGINT → exit {rc} ({err.strip()[-300:]})")
    st = load(tmp / "soak.json")
    F.check(st["frames_in"] == st["frames_published"] + st["frames_lost"],
            f"soak: frames_in {st['frames_in']} ≠ published {st['frames_published']} + lost {st['frames_lost']}")
    missed = seq_accounting("soak", np.array([h[0] for h in reader.headers], np.int64), st["frames_published"])
    g = geo.verdict("soak")
    # Injection → publish (matched by frame number): includes the time a frame waits in
    # librealsense's queue, which the service's own arrival → publish does not.
    frames = table(flog, 5)
    inj = {int(r[0]): r for r in table(log, 3)}
    rows = [r for r in frames if int(r[1]) in inj]
    F.check(len(rows) == len(frames) == st["frames_published"], f"soak: {len(rows)} of {len(frames)} frame-log rows matched, {st['frames_published']} published")
    ip = ms_figures([(r[4] - inj[int(r[1])][2]) / 1e6 for r in rows])
    ex = ms_figures([abs(int(r[3]) - int(inj[int(r[1])][1])) / 1e6 for r in rows])
    return {
        "soak_s": seconds,
        "frames": st["frames_published"],
        "frames_nominal": int(seconds * 30),
        "frames_in": st["frames_in"],
        "frames_lost": st["frames_lost"],
        "frames_dropped": st["frames_dropped"],
        "reader_missed": missed,
        "latency_p50_ms": st["latency_ms"]["p50"],
        "latency_p99_ms": st["latency_ms"]["p99"],
        "latency_max_ms": st["latency_ms"]["max"],
        "inject_to_publish_p50_ms": ip["p50"],
        "inject_to_publish_p99_ms": ip["p99"],
        "inject_to_publish_max_ms": ip["max"],
        "exposure_error_ms_p50": ex["p50"],
        "exposure_error_ms_max": ex["max"],
        "max_sigma": g["max_sigma"],
        "p99_sigma": g["p99_sigma"],
    }


def remove_bus(prefix):
    for root in ("/dev/shm", "/tmp/iceoryx2"):
        for dirpath, _dirs, files in os.walk(root):
            for f in files:
                if f.startswith(prefix):
                    try:
                        os.remove(os.path.join(dirpath, f))
                    except OSError:
                        pass


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--soak", type=float, help="seconds at 30 Hz instead of the checks")
    ap.add_argument("--keep", action="store_true", help="keep the temporary directory")
    ap.add_argument("--only", action="append", help="run only this check (main, clock_hw, raised, drop, vanish, playback, bad, mismatch); repeatable")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="camera_check_"))
    # One bus per check, below $KNEAD_BUS_PREFIX when a harness gave one (its clean-up then
    # covers them too).
    base = f"{os.environ.get('KNEAD_BUS_PREFIX', 'camchk_')}{os.getpid()}_"
    figures = {}
    prefixes = []

    def prefix(tag):
        p = f"{base}{tag}_"
        prefixes.append(p)
        return p

    try:
        if a.soak:
            figures = soak(tmp, prefix("soak"), a.soak)
        else:
            for name, fn in [
                ("main", check_main),
                ("clock_hw", check_clock_hw),
                ("raised", check_raised_table),
                ("drop", check_drops),
                ("vanish", check_vanish),
                ("playback", check_record_playback),
                ("bad", check_bad_inputs),
                ("mismatch", check_layout_mismatch),
            ]:
                if a.only and name not in a.only:
                    continue
                try:
                    fn(tmp, prefix(name), figures)
                except Exception as e:  # a crash of one check is a failure, not the end
                    F.check(False, f"{name}: {type(e).__name__}: {e}")
    finally:
        for p in prefixes:
            remove_bus(p)
        if not a.keep:
            for f in tmp.iterdir():
                f.unlink()
            tmp.rmdir()
    figures["failures"] = len(F.items)
    print(json.dumps(figures), flush=True)
    sys.exit(1 if F.items else 0)


if __name__ == "__main__":
    main()
