"""`--source playback:FILE.db3`: a librealsense recording (of this service's `--record`, or
of the RealSense Viewer), played once through rs.pipeline, every frame in order.

Why all frames come back only in non-real-time mode (the "1 of 5 frames" seen first):
by default a playback device is *real-time*: it releases each frame at its recorded time
offset, whether or not anyone has taken the previous one, and rs.pipeline keeps only the
newest frame (its queue holds one frameset). A consumer that starts reading later than the
recording's first frames, or that takes longer per frame than the recording's frame
interval, loses frames silently. Measured here with 5 frames recorded within 4 ms: a reader
starting 0.2 s after pipeline.start() got frame 5 only; one taking 50 ms per frame got
frames 1 and 5. It is neither the recorder (all 5 frames are in the file; the file is
complete once the recorder is destroyed), nor timestamps or frame numbers (equal ones play
back too). The fix: `playback.set_real_time(False)` right after start: the player then
waits for the consumer and hands over every frame, at whatever pace the service takes
them. The end of the file is the playback status `stopped` with no frame pending."""

import os

import pyrealsense2 as rs

from ..errors import CameraError
from .base import Source, check_depth_profile, depth_of


class PlaybackSource(Source):
    kind = "playback"
    first_frame_grace_s = 5.0
    live_timestamps = False  # recorded times are of the recording, not of now

    def __init__(self, path):
        self.path = path
        if not os.path.isfile(path):
            raise CameraError(f"{path}: recording not found")
        self.pipeline = rs.pipeline()
        cfg = rs.config()
        try:
            cfg.enable_device_from_file(path, repeat_playback=False)
            profile = self.pipeline.start(cfg)
        except RuntimeError as e:
            raise CameraError(f"{path}: cannot play the recording: {e}") from None
        dev = profile.get_device()
        self.playback = dev.as_playback()
        self.playback.set_real_time(False)
        self.depth_profile = check_depth_profile(profile, path)
        try:
            units = dev.first_depth_sensor().get_depth_scale()
            self.stream_info = (self.depth_profile.get_intrinsics(), units)
        except RuntimeError:
            pass  # prepared on the first frame instead
        self.serial = dev.get_info(rs.camera_info.serial_number) if dev.supports(rs.camera_info.serial_number) else ""
        name = dev.get_info(rs.camera_info.name) if dev.supports(rs.camera_info.name) else "device"
        self.device = f"{path} ({name}, serial {self.serial or '?'})"
        self._ended = False

    def wait(self, timeout_s):
        ok, frames = self.pipeline.try_wait_for_frames(max(1, int(timeout_s * 1000)))
        if ok:
            return depth_of(frames, self.path)
        if self.playback.current_status() == rs.playback_status.stopped:
            self._ended = True
        return None

    def ended(self):
        return self._ended

    def close(self):
        try:
            self.pipeline.stop()
        except RuntimeError:
            pass
        return {}
