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
them. Set on the device before any sensor starts (`rs.context().load_device`, not
rs.pipeline, which starts playing before its device can be reached), so not even the first
frames race the switch; and the frames are handed over through a callback that blocks while
the service has two waiting, so a slow service slows the player instead of losing frames.
The end of the file is the playback status `stopped` with no frame pending."""

import os
import queue
import time

import pyrealsense2 as rs

from ..errors import CameraError
from .base import Source, depth_of, find_depth_profile


#: s without a frame after the player said `stopped`: the end of the recording.
END_QUIET_S = 0.25


class PlaybackSource(Source):
    kind = "playback"
    first_frame_grace_s = 5.0
    live_timestamps = False  # recorded times are of the recording, not of now

    def __init__(self, path):
        self.path = path
        if not os.path.isfile(path):
            raise CameraError(f"{path}: recording not found")
        try:
            dev = rs.context().load_device(path)
        except RuntimeError as e:
            raise CameraError(f"{path}: cannot play the recording: {e}") from None
        self.playback = dev.as_playback()
        self.playback.set_real_time(False)
        sensors = list(dev.query_sensors())
        profiles = [(s, p) for s in sensors for p in s.get_stream_profiles()]
        self.depth_profile = find_depth_profile((p for _, p in profiles), path)
        self._sensor = next(s for s, p in profiles if p.unique_id() == self.depth_profile.unique_id())
        try:
            units = self._sensor.as_depth_sensor().get_depth_scale()
            self.stream_info = (self.depth_profile.get_intrinsics(), units)
        except RuntimeError:
            pass  # prepared on the first frame instead
        self.serial = dev.get_info(rs.camera_info.serial_number) if dev.supports(rs.camera_info.serial_number) else ""
        name = dev.get_info(rs.camera_info.name) if dev.supports(rs.camera_info.name) else "device"
        self.device = f"{path} ({name}, serial {self.serial or '?'})"
        self._frames = queue.Queue(maxsize=2)
        self._ended = False
        self._started = False
        self._closing = False
        self._received = 0
        self._stopped_since = None

    def start(self):
        def hand_over(frame):
            # Blocks the player (not real time) while two frames wait; never past close().
            frame.keep()
            while not self._closing:
                try:
                    self._frames.put(frame, timeout=0.1)
                    return
                except queue.Full:
                    continue

        try:
            self._sensor.open(self.depth_profile)
            self._sensor.start(hand_over)
        except RuntimeError as e:
            raise CameraError(f"{self.path}: cannot play the recording: {e}") from None
        self._started = True

    def wait(self, timeout_s):
        try:
            frame = self._frames.get(timeout=timeout_s)
        except queue.Empty:
            # `stopped` is also the status before the player's first frame, and the player
            # says it before its last frames have passed the sensor's dispatcher: the end
            # is a stop with nothing handed over for END_QUIET_S.
            if self._received and self.playback.current_status() == rs.playback_status.stopped:
                now = time.monotonic()
                if self._stopped_since is None:
                    self._stopped_since = now
                elif now - self._stopped_since >= END_QUIET_S:
                    self._ended = True
            return None
        self._received += 1
        self._stopped_since = None
        return depth_of(frame, self.path)

    def ended(self):
        return self._ended

    def close(self):
        if self._started:
            self._closing = True  # a player blocked in hand_over returns within 0.1 s
            for step in (self._sensor.stop, self._sensor.close):
                try:
                    step()
                except RuntimeError:
                    pass
        return {}
