"""The run's figures, written as JSON at exit (`--stats-json`), whatever the exit."""

import json
import os
from array import array

import numpy as np


class Stats:
    def __init__(self, source_kind):
        self.source = source_kind
        self.frames_in = 0
        self.frames_published = 0
        self.frames_dropped = 0
        self.frames_lost = 0
        self.frames_unmasked = 0
        self.exposure_after_arrival = 0  # mapped exposure later than the arrival: clamped to it
        self.frame_number_restarts = 0
        self.frames_without_exposure_metadata = 0  # stamped at readout: no sensor_timestamp
        self.exposure_lag_ns = None  # the last frame's frame_timestamp − sensor_timestamp
        self.first_frame_number = None
        self.last_frame_number = None
        self.latency_ns = array("q")  # 8 bytes a frame: a day at 30 Hz is 21 MB
        self.points_total = 0
        self.clock_offset_ns = None
        self.plane = None
        self.extra = {}

    def frame_number(self, n):
        """Counts the frame numbers a device skipped: those frames were dropped before they
        reached the service (USB, the device's queue) and are reported, never hidden."""
        if self.last_frame_number is None:
            self.first_frame_number = n
        elif n > self.last_frame_number + 1:
            self.frames_dropped += n - self.last_frame_number - 1
        elif n <= self.last_frame_number:
            self.frame_number_restarts += 1  # the device restarted its numbering
        self.last_frame_number = n

    def latency_ms(self):
        if not self.latency_ns:
            return {"p50": None, "p99": None, "max": None}
        a = np.asarray(self.latency_ns, float) / 1e6
        return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}

    def as_dict(self):
        d = {
            "source": self.source,
            "frames_in": self.frames_in,
            "frames_published": self.frames_published,
            "frames_dropped": self.frames_dropped,
            "frames_lost": self.frames_lost,
            "latency_ms": self.latency_ms(),
            "clock_offset_ns": self.clock_offset_ns,
            "points_per_frame_mean": (self.points_total / self.frames_published) if self.frames_published else 0.0,
            "plane": self.plane.as_dict() if self.plane is not None else None,
            "frames_unmasked": self.frames_unmasked,
            "exposure_after_arrival": self.exposure_after_arrival,
            "frame_number_restarts": self.frame_number_restarts,
            "frames_without_exposure_metadata": self.frames_without_exposure_metadata,
            "exposure_lag_ns": self.exposure_lag_ns,
            "frame_numbers": [self.first_frame_number, self.last_frame_number],
        }
        d.update(self.extra)
        return d

    def write(self, path):
        tmp = f"{path}.tmp{os.getpid()}"
        with open(tmp, "w") as f:
            json.dump(self.as_dict(), f, indent=1)
            f.write("\n")
        os.replace(tmp, path)
