"""`--source software`: a librealsense software device showing a KNOWN scene, for tests and
for measuring the pipeline without a camera. The table plane (z = table height), an
axis-aligned box and optionally the EE sphere are ray-cast in numpy from the scene camera's
pose (the true pose: the extrinsics the service is given may differ, as a miscalibration
would) with Gaussian range noise σ, seeded. `--clutter` boxes are drawn beside them (things
outside the workspace box, which only the crop removes).

Images: the geometry is static, so the clean depth is ray-cast once and `--noise-frames`
(default 8) noisy z16 images are drawn from it up front; frames cycle through them. The
renderer then costs nothing while the service runs: on two cores it would otherwise take
CPU and the GIL from the pipeline being measured.

Frames are injected from a thread at `--fps`, like a camera's USB thread, stamped as a D4xx
stamps them. The middle of frame i's exposure is when the thread woke for it; its readout
starts 2–8 ms later, drawn per frame (half an auto exposure plus the readout: a service
that subtracted a constant lag instead of each frame's would be up to 3 ms off). The frame
carries frame number i (1, 2, …), a timestamp of its readout in ms, and the metadata
`sensor_timestamp` (the exposure) and `frame_timestamp` (the readout) in µs of a 32-bit
device counter. The counter wraps inside frame WRAP_FRAME's lag: it is re-based once, at
that frame, so that its exposure reads 2³² − 1 ms (a wrap a service must undo). The timestamp's domain: `--timestamp-domain global` (the
default, a D4xx's global_time) the host's CLOCK_REALTIME (the realtime − monotonic offset
sampled then); `--timestamp-domain hardware` (hardware_clock) a device clock of an
arbitrary epoch, minus a fixed, unknown offset (the service estimates it). A service that
stamped the readout, or the arrival, would be 2 ms or more off the exposure (≈ 7 ms at p90). The frame is
injected after a transport delay from its readout, as a USB camera's frames arrive: 0.1–1 ms
for most, 4–8 ms for one frame in ten, and 6 ms for the very first (so that an estimator
that trusts one frame, or averages, is visibly wrong; the service's filtered minimum is
not). Test
knobs: `--drop-every K` skips frame numbers K, 2K, … (gaps the service must count);
`--vanish-after N` stops injecting after N frames, as an unplugged camera (the service must
notice within `--timeout`). `--inject-log FILE` writes "frame_number exposure_ns
injection_ns" (CLOCK_MONOTONIC, whatever the domain) per injected frame, for the test's clock
check."""

import threading
import time

import numpy as np
import pyrealsense2 as rs

from .. import render
from ..clock import realtime_offset_ns
from ..errors import CameraError
from .base import Source, depth_of

#: The frame whose exposure and readout lie on either side of the device counter's wrap.
WRAP_FRAME = 11

DEPTH_UNITS = 0.0001  # m: 0.1 mm steps (quantisation σ 0.03 mm, far below the noise); z16 reaches 6.5 m


class SoftwareSource(Source):
    kind = "software"

    def __init__(self, args, scene, intr, true_rotation, true_translation):
        from ..softdevice import SoftwareDepthDevice

        self.args = args
        w, h, fx, fy, ppx, ppy = intr
        rng = np.random.default_rng(args.seed)
        self.serial = f"SW{args.seed:010d}"
        self.device = f"knead software depth (serial {self.serial})"
        grid = render.RayGrid(w, h, fx, fy, ppx, ppy, true_rotation, true_translation)
        depth = render.hit_plane_z(grid, args.table_height)
        np.minimum(depth, render.hit_box(grid, args.box[:3], args.box[3:]), out=depth)
        for c in args.clutter:
            np.minimum(depth, render.hit_box(grid, c[:3], c[3:]), out=depth)
        if args.sphere is not None:
            np.minimum(depth, render.hit_sphere(grid, args.sphere[:3], args.sphere[3]), out=depth)
        self.bank = [
            render.quantise(depth, grid, args.noise_sigma, DEPTH_UNITS, rng, args.dropout).reshape(h, w)
            for _ in range(max(1, args.noise_frames))
        ]
        # The device clock: an arbitrary epoch (so the service must estimate the offset).
        self._epoch_ns = int(rng.integers(10**9, 10**12))
        # Transport delay (s) of frame i: 0.1–1 ms, one in ten 4–8 ms, the first 6 ms.
        d = 0.0001 + 0.0009 * rng.random(1 << 16)
        slow = rng.random(1 << 16) < 0.1
        d[slow] = 0.004 + 0.004 * rng.random(int(slow.sum()))
        d[1] = 0.006
        self._delay = d
        # Exposure middle → readout (s), per frame; the device's 32-bit µs counter.
        self._lag = 0.002 + 0.006 * rng.random(1 << 16)
        self._counter_us0 = int(rng.integers(0, 1 << 31))
        self.dev = dev = SoftwareDepthDevice(self.serial, "knead software depth", w, h, args.fps, fx, fy, ppx, ppy, DEPTH_UNITS, record=args.record)
        self.stream_info = (dev.profile.get_intrinsics(), DEPTH_UNITS)
        self._stop = threading.Event()
        self._thread = None
        self.injected = 0
        self._global = (args.timestamp_domain or "global") == "global"
        self._domain = rs.timestamp_domain.global_time if self._global else rs.timestamp_domain.hardware_clock
        try:
            self._log = open(args.inject_log, "w") if args.inject_log else None
        except OSError as e:
            dev.close()
            raise CameraError(f"--inject-log {args.inject_log}: cannot write: {e.strerror}") from None

    def start(self):
        self._thread = threading.Thread(target=self._inject_loop, name="inject", daemon=True)
        self._thread.start()

    def _inject_loop(self):
        a = self.args
        period = 1.0 / a.fps
        t0 = time.monotonic() + 0.01
        self._t0_ns = int(t0 * 1e9)
        i = 0
        while not self._stop.is_set():
            i += 1
            delay = t0 + (i - 1) * period - time.monotonic()
            if delay > 0 and self._stop.wait(delay):
                break
            if a.vanish_after is not None and self.injected >= a.vanish_after:
                break  # unplugged: the sensor stays open, nothing comes any more
            if a.drop_every and i % a.drop_every == 0:
                continue
            exposure = time.monotonic_ns()
            readout = exposure + int(self._lag[i & 0xFFFF] * 1e9)
            if self._stop.wait(self._lag[i & 0xFFFF]):
                break
            stamp_ns = readout + realtime_offset_ns() if self._global else readout - self._epoch_ns
            if self._stop.wait(self._delay[i & 0xFFFF]):
                break
            now = time.monotonic_ns()
            md = rs.frame_metadata_value
            if i == WRAP_FRAME:
                self._counter_us0 = (1 << 32) - 1000 - (exposure - self._t0_ns) // 1000
            counter = [(self._counter_us0 + (t - self._t0_ns) // 1000) % (1 << 32) for t in (exposure, readout)]
            self.dev.inject(
                self.bank[(i - 1) % len(self.bank)], stamp_ns / 1e6, i, self._domain,
                ((md.sensor_timestamp, counter[0]), (md.frame_timestamp, counter[1])),
            )
            self.injected += 1
            if self._log:
                self._log.write(f"{i} {exposure} {now}\n")
                self._log.flush()

    def wait(self, timeout_s):
        ok, f = self.dev.queue.try_wait_for_frame(max(1, int(timeout_s * 1000)))
        return depth_of(f, self.device) if ok else None

    def close(self):
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=2)
        left = self.dev.close()
        if self._log:
            self._log.close()
        return {"frames_injected": self.injected, "frames_unread_at_exit": left}
