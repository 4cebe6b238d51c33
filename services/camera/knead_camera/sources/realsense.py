"""`--source realsense[:SERIAL]`: a RealSense camera through rs.pipeline, a z16 depth
stream at `--width × --height @ --fps`; `--record FILE.db3` records it
(config.enable_record_to_file). The refusals name what is wrong: no camera connected, no
camera with that serial (and which serials there are), no z16 depth stream in that mode."""

import pyrealsense2 as rs

from ..errors import CameraError
from .base import Source, check_depth_profile, depth_of


def connected_devices():
    """[(serial, name)] of the cameras librealsense sees."""
    out = []
    for d in rs.context().query_devices():
        serial = d.get_info(rs.camera_info.serial_number) if d.supports(rs.camera_info.serial_number) else "?"
        name = d.get_info(rs.camera_info.name) if d.supports(rs.camera_info.name) else "RealSense"
        out.append((serial, name))
    return out


class RealSenseSource(Source):
    kind = "realsense"
    first_frame_grace_s = 5.0

    def __init__(self, serial, width, height, fps, record=None):
        devices = connected_devices()
        if not devices:
            wanted = f"with serial {serial} " if serial else ""
            raise CameraError(
                f"no RealSense device {wanted}connected: librealsense sees none (check the USB cable, "
                "the udev rules, and that no other process holds the camera)"
            )
        if serial:
            match = [d for d in devices if d[0] == serial]
            if not match:
                listed = ", ".join(f"{s} ({n})" for s, n in devices)
                raise CameraError(f"no RealSense device with serial {serial}; connected: {listed}")
            self.serial, name = match[0]
        else:
            self.serial, name = devices[0]
        self.device = f"{name} (serial {self.serial})"
        self._args = (width, height, fps, record)
        self.pipeline = rs.pipeline()
        cfg = rs.config()
        cfg.enable_device(self.serial)
        cfg.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        if not cfg.can_resolve(rs.pipeline_wrapper(self.pipeline)):
            raise CameraError(f"{self.device}: no z16 depth stream at {width}×{height} @ {fps} fps")
        # The stream's intrinsics and depth units, known before streaming, so the pipeline's
        # per-pixel tables are built before the first frame.
        resolved = cfg.resolve(rs.pipeline_wrapper(self.pipeline))
        depth = check_depth_profile(resolved, self.device)
        self.stream_info = (depth.get_intrinsics(), resolved.get_device().first_depth_sensor().get_depth_scale())
        if record:  # after resolving: resolve() must not open a recorder of its own
            cfg.enable_record_to_file(record)
        self._cfg = cfg

    def start(self):
        try:
            profile = self.pipeline.start(self._cfg)
        except RuntimeError as e:
            w, h, fps, _ = self._args
            raise CameraError(f"{self.device}: cannot start a z16 depth stream at {w}×{h} @ {fps} fps: {e}") from None
        check_depth_profile(profile, self.device)

    def wait(self, timeout_s):
        ok, frames = self.pipeline.try_wait_for_frames(max(1, int(timeout_s * 1000)))
        return depth_of(frames, self.device) if ok else None

    def close(self):
        try:
            self.pipeline.stop()  # also finishes a recording
        except RuntimeError:
            pass
        return {}
