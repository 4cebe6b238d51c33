"""What the service asks of a source."""

from dataclasses import dataclass

import pyrealsense2 as rs

from ..errors import CameraError


@dataclass
class FrameMeta:
    """What a source knows of a frame beyond librealsense's: the sim source's exact
    exposure stamp and scene time, and the sim cloud it was rendered from (an input slot)."""

    origin_stamp_ns: int | None = None
    scene_time_ns: int | None = None
    input_slot: tuple | None = None


class Source:
    #: "software", "sim", "realsense", "playback".
    kind = "?"
    #: How the device is named in messages ("<name> (serial <serial>)").
    device = "?"
    serial = ""
    #: Extra time allowed for the first frame on top of `--timeout` (a camera's pipeline
    #: takes a moment to start streaming).
    first_frame_grace_s = 0.0
    #: A device clock whose offset to CLOCK_MONOTONIC is known (ns), or None: estimate it.
    fixed_clock_offset_ns = None
    #: Timestamps of now (a live device), so a CLOCK_REALTIME domain maps by the host's
    #: realtime − monotonic offset; False (a recording): estimated like hardware_clock.
    live_timestamps = True
    #: (rs.intrinsics, depth units) of the stream once known, to prepare the pipeline
    #: before the first frame (its per-pixel tables take ~0.1 s to build).
    stream_info = None

    def start(self):
        """Begins streaming (called once the publisher is open)."""

    def wait(self, timeout_s: float):
        """The next depth frame (rs.depth_frame), or None when `timeout_s` passed first."""
        raise NotImplementedError

    def ended(self) -> bool:
        """True once no frame can come any more for a normal reason (end of a recording)."""
        return False

    def meta(self, frame) -> FrameMeta | None:
        return None

    def close(self) -> dict:
        """Stops the device; returns source-specific figures for the stats."""
        return {}


def depth_of(frames, what: str):
    """The z16 depth frame of a frameset (or frame), or a CameraError naming `what`."""
    d = frames.get_depth_frame() if frames.is_frameset() else frames.as_depth_frame()
    if not d:
        raise CameraError(f"{what}: delivered a frame without a depth stream")
    fmt = d.get_profile().format()
    if fmt != rs.format.z16:
        raise CameraError(f"{what}: depth stream is {fmt}, expected z16")
    return d


def check_depth_profile(profile, what: str):
    """Refuses a pipeline profile without a z16 depth stream, naming the device or file."""
    return find_depth_profile(profile.get_streams(), what)


def find_depth_profile(stream_profiles, what: str):
    """The first z16 depth stream of `stream_profiles`, or a CameraError naming `what` and
    listing the streams there are."""
    streams = list(stream_profiles)
    for s in streams:
        if s.stream_type() == rs.stream.depth and s.format() == rs.format.z16:
            return s.as_video_stream_profile()
    listed = ", ".join(f"{s.stream_type()} {s.format()}" for s in streams) or "none"
    raise CameraError(f"{what}: no z16 depth stream (streams: {listed})")
