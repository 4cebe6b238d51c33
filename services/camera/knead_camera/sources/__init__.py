"""Frame sources. Each one ends in librealsense depth frames (rs.depth_frame: z16 pixels,
stream intrinsics, depth units, a frame number, a device timestamp), so the point pipeline,
the clock mapping and the fault counting are one code path for a camera, a recording and the
synthetic sources."""

from .base import FrameMeta, Source
from .playback import PlaybackSource
from .realsense import RealSenseSource
from .sim import SimSource
from .software import SoftwareSource

__all__ = ["FrameMeta", "Source", "PlaybackSource", "RealSenseSource", "SimSource", "SoftwareSource"]
