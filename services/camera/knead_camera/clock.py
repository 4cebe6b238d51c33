"""Device time → CLOCK_MONOTONIC, and the scene time of a frame.

Every knead stamp is CLOCK_MONOTONIC, so the exposure time of a frame has to be moved into
it from the domain its timestamp is in (librealsense's rs.timestamp_domain, per frame, ms):

- `global_time` (a D4xx's default): the camera's hardware clock mapped by librealsense onto
  the HOST's system clock, CLOCK_REALTIME: the exposure in wall-clock time. Mapping:

      exposure_mono = device − (realtime − monotonic)

  with the realtime − monotonic offset sampled when the frame arrives (`realtime_offset_ns`:
  the two clocks read back to back, the pair with the smaller gap of two reads). The two
  clocks tick together except for NTP slewing (≤ 500 ppm) and steps, so this is exact to µs;
  no estimate, no settling. The offset is logged at the first frame and whenever it moves by
  more than 1 ms (an NTP step of the system clock).
- `system_time`: CLOCK_REALTIME too, but the time the host received the frame (librealsense
  uses it when the frame carries no metadata, e.g. without the kernel patch): the same
  mapping; the "exposure" is then the arrival, and the service warns once that latency is
  measured from arrival, not exposure.
- `hardware_clock`: the camera's own clock, of an arbitrary epoch: the offset is estimated
  (`OffsetEstimator`, below). So is every domain of a *recording* played back: its times are
  of when it was recorded, not now (`ExposureClock(live=False)`).

A source that knows its clock exactly (the sim source: CLOCK_MONOTONIC itself) sets a fixed
offset; that takes precedence over the domain.

Estimator (hardware_clock): for every frame, `arrival_mono − device_time` is the true offset
plus a transport delay that is never negative and is near its minimum for the fastest frames.
The offset is therefore a *filtered minimum* of that difference:

    offset_k = min(arrival_k − device_k, offset_{k−1} + leak · (device_k − device_{k−1}))

The leak (default 100 µs per s, i.e. 100 ppm) lets the estimate creep up after a frame with
an unusually short delay and follow a device clock running slower than the host's; a clock
running faster pulls it down through the min at once. A jump of more than `reset_ns`
(1 s: a camera re-plug) restarts it.

Properties the tests rely on: origin = device + offset ≤ arrival always (the min), and it
increases strictly with the device time: when the min takes the new difference, origin_k is
arrival_k, later than every earlier origin (each ≤ its own arrival); otherwise the offset
only grows. Its error is the minimum transport delay over the recent frames (under a ms for
USB frames; a few µs for the software device), plus the time frames wait in librealsense's
queue while the service is busy.

`clock_offset_ns` (stats, log) is always device → monotonic: origin = device + offset; for
the realtime domains it is −(realtime − monotonic).

Scene time: the latest `robot/state` sample says which scene time was current when it was
published (`stamp_ns ↔ header.scene_time_ns`), so a frame exposed at origin_mono has
scene_time = origin_mono − (state.stamp_ns − state.scene_time_ns). With no robot/state yet
(a camera on its own), the service's start is scene time 0: scene_time = origin_mono − start.
The sim source uses the sim cloud's own scene time instead (it *is* the frame's scene).

Exposure, not readout: a D4xx stamps a frame (`get_timestamp()`, metadata `frame_timestamp`)
when its readout and transmission begin; the middle of the exposure is the metadata
`sensor_timestamp`, earlier by about half the exposure time plus the readout. Both are µs on
the device's 32-bit counter. The clock mapping above is fed the frame timestamp (the instant
nearest the transport, so the filtered minimum sees the smallest delay), and the exposure is
then that minus `exposure_lag_ns(frame)`: (frame_timestamp − sensor_timestamp) modulo 2³²
µs. Without both metadata fields (no kernel patch, the sim source) the lag is unknown and
the stamp is the frame timestamp (the service says so once)."""

import time

import pyrealsense2 as rs

#: Domains whose timestamps are CLOCK_REALTIME ms (rs.timestamp_domain names).
REALTIME_DOMAINS = ("global_time", "system_time")


def realtime_offset_ns() -> int:
    """CLOCK_REALTIME − CLOCK_MONOTONIC now (ns): two bracketed reads, the tighter one (a
    preemption between the reads shows as a wide gap)."""
    best = None
    for _ in range(2):
        m0 = time.monotonic_ns()
        r = time.clock_gettime_ns(time.CLOCK_REALTIME)
        m1 = time.monotonic_ns()
        if best is None or m1 - m0 < best[0]:
            best = (m1 - m0, r - (m0 + m1) // 2)
    return best[1]


class OffsetEstimator:
    def __init__(self, leak_ppm: float = 100.0, reset_ns: int = 1_000_000_000):
        self.leak = leak_ppm * 1e-6
        self.reset_ns = reset_ns
        self.offset_ns = None
        self._last_device_ns = None
        self.resets = 0

    def fixed(self, offset_ns: int):
        """A source that knows its clock exactly (the sim source: CLOCK_MONOTONIC itself)."""
        self.offset_ns = int(offset_ns)
        self.leak = None

    def update(self, device_ns: int, arrival_ns: int) -> int:
        """Feeds one frame; returns its exposure time in CLOCK_MONOTONIC ns."""
        if self.leak is None:
            return device_ns + self.offset_ns
        diff = arrival_ns - device_ns
        if self.offset_ns is None or abs(diff - self.offset_ns) > self.reset_ns or device_ns <= self._last_device_ns:
            if self.offset_ns is not None:
                self.resets += 1
            self.offset_ns = diff
        else:
            grown = self.offset_ns + int(self.leak * (device_ns - self._last_device_ns))
            self.offset_ns = min(diff, grown)
        self._last_device_ns = device_ns
        return device_ns + self.offset_ns


class ExposureClock:
    """Maps each frame's device timestamp to CLOCK_MONOTONIC by its timestamp domain (see
    the module's docstring). `update` returns the exposure (ns) and why the offset is worth
    logging, or None (the first frame, a change of domain, a realtime offset moved > 1 ms)."""

    STEP_NS = 1_000_000

    def __init__(self, live: bool = True, fixed_offset_ns: int | None = None):
        self.live = live
        self.estimator = OffsetEstimator()
        if fixed_offset_ns is not None:
            self.estimator.fixed(fixed_offset_ns)
        self.fixed = fixed_offset_ns is not None
        self.domain = None
        self.offset_ns = None  # device → monotonic: origin = device + offset_ns
        self.steps = 0  # realtime offset moves > 1 ms after the first (NTP steps)
        self._logged_ns = None

    def mapping(self) -> str:
        if self.fixed:
            return "fixed offset"
        if self.live and self.domain in REALTIME_DOMAINS:
            return "realtime − monotonic"
        return "filtered-minimum estimate"

    def update(self, device_ns: int, domain: str, arrival_ns: int) -> tuple[int, str | None]:
        note = None if domain == self.domain else ("first frame" if self.domain is None else "domain changed")
        self.domain = domain
        if not self.fixed and self.live and domain in REALTIME_DOMAINS:
            self.offset_ns = -realtime_offset_ns()
            if not note and abs(self.offset_ns - self._logged_ns) > self.STEP_NS:
                self.steps += 1
                note = "the system clock stepped"
        else:
            self.estimator.update(device_ns, arrival_ns)
            self.offset_ns = self.estimator.offset_ns
        if note:
            self._logged_ns = self.offset_ns
        return device_ns + self.offset_ns, note


#: frame_timestamp − sensor_timestamp above this is not a lag but broken metadata (µs).
MAX_EXPOSURE_LAG_US = 1_000_000


def exposure_lag_ns(frame) -> int | None:
    """How long before the frame's timestamp its exposure's middle was (ns), from the two
    metadata stamps of the device's µs counter (wrap-safe); None when the frame lacks one
    of them or they disagree by more than a second (broken metadata)."""
    md = rs.frame_metadata_value
    if not (frame.supports_frame_metadata(md.frame_timestamp) and frame.supports_frame_metadata(md.sensor_timestamp)):
        return None
    lag_us = (int(frame.get_frame_metadata(md.frame_timestamp)) - int(frame.get_frame_metadata(md.sensor_timestamp))) % (1 << 32)
    if lag_us > MAX_EXPOSURE_LAG_US:
        return None
    return lag_us * 1000


def scene_time_ns(origin_mono_ns: int, state, start_ns: int) -> int:
    """`state` is (stamp_ns, scene_time_ns) of the latest robot/state, or None."""
    if state is None:
        return origin_mono_ns - start_ns
    stamp, scene = state
    return origin_mono_ns - (stamp - scene)
