"""A librealsense software device with one z16 depth stream: the software and sim sources
inject their rendered images into it, so their frames come out of librealsense exactly as a
camera's do (rs.depth_frame with a stream profile, intrinsics, depth units, a frame number
and a timestamp in a declared domain) and take the same path through the service, the
recorder included.

With `record=FILE.db3`, the device is wrapped in an rs.recorder and streamed through the
recorder's sensor: every frame delivered is also written to the file. The file is complete
only once the sensor is stopped and closed and the recorder object destroyed (`close()`):
librealsense writes the stream's end and the file's metadata in the destructors."""

import threading

import pyrealsense2 as rs

from .errors import CameraError


class SoftwareDepthDevice:
    def __init__(self, serial, name, width, height, fps, fx, fy, ppx, ppy, depth_units, record=None, queue_size=4):
        self.serial, self.name = serial, name
        self.width, self.height, self.fps = width, height, fps
        self.depth_units = depth_units
        self.device = rs.software_device()
        self.device.register_info(rs.camera_info.name, name)
        self.device.register_info(rs.camera_info.serial_number, serial)
        self.sensor = self.device.add_sensor("Depth")
        intr = rs.intrinsics()
        intr.width, intr.height = width, height
        intr.fx, intr.fy, intr.ppx, intr.ppy = fx, fy, ppx, ppy
        intr.model = rs.distortion.none
        intr.coeffs = [0.0] * 5
        vs = rs.video_stream()
        vs.type = rs.stream.depth
        vs.index = 0
        vs.uid = 1
        vs.width, vs.height, vs.fps = width, height, fps
        vs.bpp = 2
        vs.fmt = rs.format.z16
        vs.intrinsics = intr
        self.profile = self.sensor.add_video_stream(vs, True).as_video_stream_profile()
        self.sensor.add_read_only_option(rs.option.depth_units, depth_units)
        self.recorder = None
        stream_sensor = self.sensor
        profile = self.profile
        if record:
            try:
                self.recorder = rs.recorder(record, self.device)
            except RuntimeError as e:
                raise CameraError(f"{record}: cannot record to it: {e}") from None
            stream_sensor = self.recorder.query_sensors()[0]
            profile = stream_sensor.get_stream_profiles()[0]
        self._stream_sensor = stream_sensor
        self.queue = rs.frame_queue(queue_size, True)
        stream_sensor.open(profile)
        stream_sensor.start(self.queue)
        self._lock = threading.Lock()
        self._closed = False

    def inject(self, raw, timestamp_ms, frame_number, domain, metadata=()):
        """Hands one z16 image (uint16, height × width, C-contiguous) to librealsense, as
        the camera's USB thread would; `timestamp_ms` is in `domain` (rs.timestamp_domain:
        global_time is CLOCK_REALTIME, hardware_clock an arbitrary device epoch).
        `metadata`: (rs.frame_metadata_value, int) pairs the frame carries (the sensor
        holds them for every later frame, so they are set under the same lock)."""
        f = rs.software_video_frame()
        f.pixels = raw
        f.bpp = 2
        f.stride = 2 * self.width
        f.timestamp = float(timestamp_ms)
        f.domain = domain
        f.frame_number = int(frame_number)
        f.depth_units = self.depth_units
        f.profile = self.profile
        with self._lock:
            if not self._closed:
                for key, value in metadata:
                    self.sensor.set_metadata(key, int(value))
                self.sensor.on_video_frame(f)

    def close(self):
        """Stops streaming and finishes the recording, if any. Frames still queued are
        returned (counted by the caller: delivered, and recorded, but not processed)."""
        with self._lock:
            if self._closed:
                return 0
            self._closed = True
        left = 0
        try:
            self._stream_sensor.stop()
            self._stream_sensor.close()
        except RuntimeError:
            pass
        while self.queue.poll_for_frame():
            left += 1
        # The recorder writes the file's end when it is destroyed.
        self._stream_sensor = None
        self.recorder = None
        return left
