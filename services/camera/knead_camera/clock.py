"""Device time → CLOCK_MONOTONIC, and the scene time of a frame.

A depth frame's timestamp is in the device's clock domain (librealsense's `global_time`:
the camera's hardware clock mapped by librealsense to the host's system clock, in ms; a
software or played-back device: whatever its producer wrote). Every knead stamp is
CLOCK_MONOTONIC, so the exposure time of a frame has to be moved into it.

Estimator: for every frame, `arrival_mono − device_time` is the true offset plus a transport
delay that is never negative and is near its minimum for the fastest frames. The offset is
therefore a *filtered minimum* of that difference:

    offset_k = min(arrival_k − device_k, offset_{k−1} + leak · (device_k − device_{k−1}))

The leak (default 100 µs per s, i.e. 100 ppm) lets the estimate creep up after a frame with
an unusually short delay and follow a device clock running slower than the host's; a clock
running faster pulls it down through the min at once. A jump of more than `reset_ns`
(1 s: an NTP step of the system clock behind global_time, a camera re-plug) restarts it.

Properties the tests rely on: origin = device + offset ≤ arrival always (the min), and it
increases strictly with the device time: when the min takes the new difference, origin_k is
arrival_k, later than every earlier origin (each ≤ its own arrival); otherwise the offset
only grows. Its error is the minimum transport delay over the recent frames (under a ms for
USB frames; a few µs for the software device).

Scene time: the latest `robot/state` sample says which scene time was current when it was
published (`stamp_ns ↔ header.scene_time_ns`), so a frame exposed at origin_mono has
scene_time = origin_mono − (state.stamp_ns − state.scene_time_ns). With no robot/state yet
(a camera on its own), the service's start is scene time 0: scene_time = origin_mono − start.
The sim source uses the sim cloud's own scene time instead (it *is* the frame's scene)."""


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


def scene_time_ns(origin_mono_ns: int, state, start_ns: int) -> int:
    """`state` is (stamp_ns, scene_time_ns) of the latest robot/state, or None."""
    if state is None:
        return origin_mono_ns - start_ns
    stamp, scene = state
    return origin_mono_ns - (stamp - scene)
