"""`--source sim`: the camera of the closed loop against knead-sim (`knead-sim --camera
external`). Each `knead/sim/particles` cloud (every MPM particle, world frame, one per camera
period) is rendered into a depth image from the scene camera's pose — each particle a sphere
splat, plus the EE sphere at the `robot/state` pose nearest the cloud's scene time, plus the
table plane — with the scene's range noise, injected into a software device and taken from
it like any camera frame.

Splat radius: 0.6 × the particle spacing (`--splat-radius auto`, the default), the spacing
estimated from the first cloud as the cube root of its bounding-box volume per particle (the
block is full of particles: that is the lattice pitch); a bit over half the pitch closes the
surface between neighbours. `--splat-radius R` fixes it; 0.005 m if the cloud cannot say.

Timing: the rendering happens in `wait()`, on the service's thread, before the frame is
injected: it takes no CPU from the pipeline of another frame, and the frame "arrives" when it
is injected. The frame's exposure is the cloud's publish stamp (its clock is CLOCK_MONOTONIC
itself: the device clock offset is 0, not estimated) and its scene time the cloud's. Frame
numbers are the cloud's sequence numbers: a cloud skipped because the previous one was still
being processed shows up as a gap, counted as a dropped frame."""

import numpy as np
import pyrealsense2 as rs

from .. import render
from ..errors import CameraError
from .base import FrameMeta, Source, depth_of
from .software import DEPTH_UNITS


class SimSource(Source):
    kind = "sim"
    fixed_clock_offset_ns = 0
    first_frame_grace_s = 30.0  # the sim may start after the camera

    def __init__(self, args, scene, intr, true_rotation, true_translation, bus, states):
        from ..bus import BlockSubscriber
        from ..softdevice import SoftwareDepthDevice

        self.args, self.scene, self.states = args, scene, states
        w, h, fx, fy, ppx, ppy = intr
        self.serial = "SIM0000001"
        self.device = f"knead sim depth (serial {self.serial}, from knead/sim/particles)"
        self.grid = render.RayGrid(w, h, fx, fy, ppx, ppy, true_rotation, true_translation)
        self.renderer = render.SplatRenderer(self.grid, fx, fy, ppx, ppy, true_rotation, args.table_height)
        self.rng = np.random.default_rng(args.seed)
        self.particles = BlockSubscriber(bus, "sim/particles", buffer=8, listen=True)
        self.dev = dev = SoftwareDepthDevice(self.serial, "knead sim depth", w, h, args.fps, fx, fy, ppx, ppy, DEPTH_UNITS, record=args.record)
        self.stream_info = (dev.profile.get_intrinsics(), DEPTH_UNITS)
        self.splat = None if args.splat_radius == "auto" else float(args.splat_radius)
        self._meta = {}
        self.rendered = 0

    def _splat_radius(self, pts):
        if self.splat is None:
            ext = pts.max(axis=0) - pts.min(axis=0)
            vol = float(np.prod(np.maximum(ext, 1e-4)))
            spacing = (vol / len(pts)) ** (1.0 / 3.0) if len(pts) >= 8 else 0.0
            self.splat = 0.6 * spacing if 1e-4 < spacing < 0.05 else 0.005
        return self.splat

    def _newest_cloud(self):
        newest = None
        while True:
            got = self.particles.receive()
            if got is None:
                break
            sample, blk, recv = got
            n = min(int(blk.count), 32768)
            pts = np.ctypeslib.as_array(blk.points)[: 3 * n].reshape(n, 3).copy()
            hdr = blk.header
            newest = (pts, int(hdr.stamp_ns), int(hdr.seq), int(hdr.scene_time_ns), recv)
            sample.delete()
        return newest

    def wait(self, timeout_s):
        import time

        deadline = time.monotonic() + timeout_s
        while True:
            cloud = self._newest_cloud()
            if cloud is not None:
                break
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.particles.wait(min(left, 0.05))
        pts, stamp, seq, scene_t, recv = cloud
        pts = pts[np.isfinite(pts).all(axis=1)]
        ee = None
        st = self.states.nearest_scene(scene_t)
        if st is not None:
            ee = (st.position, self.scene.ee_radius)
        depth = self.renderer.render(pts, self._splat_radius(pts) if len(pts) else 0.005, ee)
        raw = render.quantise(depth, self.grid, self.args.noise_sigma, DEPTH_UNITS, self.rng, self.args.dropout)
        self._meta[seq] = FrameMeta(origin_stamp_ns=stamp, scene_time_ns=scene_t, input_slot=(stamp, seq, recv))
        if len(self._meta) > 64:
            for k in sorted(self._meta)[:-32]:
                del self._meta[k]
        # CLOCK_MONOTONIC is no host system clock: not global_time (the fixed offset 0 maps it).
        self.dev.inject(raw.reshape(self.grid.height, self.grid.width), stamp / 1e6, seq, rs.timestamp_domain.hardware_clock)
        self.rendered += 1
        ok, f = self.dev.queue.try_wait_for_frame(1000)
        if not ok:
            raise CameraError(f"{self.device}: the software device did not deliver an injected frame")
        return depth_of(f, self.device)

    def meta(self, frame):
        return self._meta.pop(int(frame.get_frame_number()), None)

    def close(self):
        left = self.dev.close()
        return {"clouds_rendered": self.rendered, "splat_radius_m": self.splat, "frames_unread_at_exit": left}
