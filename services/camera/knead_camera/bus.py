"""The iceoryx2 side, opened exactly as the Rust bus (shared/bus) opens it, or Rust peers
fail to open the service or never wake:

- the resource prefix is `$KNEAD_BUS_PREFIX` (default `knead_`), service names are
  `knead/<block service>`;
- each block's publish-subscribe service carries the QoS defined beside the block
  (shared/blocks/src/block.rs) and the attribute `knead.layout_hash` (16 lowercase hex
  digits), required through an AttributeVerifier on open_or_create; an existing service with
  another hash is refused before iceoryx2's less legible IncompatibleAttributes;
- beside it, an event service of the same name (max_listeners = max_subscribers + 2,
  max_notifiers = max_publishers + 2); a publisher notifies it after every send, which is
  what Rust consumers wait on.

The PointCloud publisher writes straight into the loaned shared-memory sample through numpy
views: nothing is copied twice."""

import ctypes
import os
import sys
import time
from dataclasses import dataclass

import numpy as np

import iceoryx2 as iox2
import knead_blocks as kb

from .errors import CameraError

PREFIX_ENV = "KNEAD_BUS_PREFIX"
DEFAULT_PREFIX = "knead_"
NAMESPACE = "knead"
LAYOUT_HASH_KEY = "knead.layout_hash"


@dataclass(frozen=True)
class Qos:
    buffer: int
    history: int
    max_subscribers: int
    max_publishers: int
    safe_overflow: bool


def _stream(buffer, max_subscribers=8):
    return Qos(buffer=buffer, history=0, max_subscribers=max_subscribers, max_publishers=2, safe_overflow=True)


#: Block::QOS of the blocks this service touches (shared/blocks/src/block.rs).
QOS = {
    "robot/state": _stream(2048),
    "camera/points": _stream(8, max_subscribers=5),
    # sim/particles is a PointCloud on another service: the PointCloud's QoS.
    "sim/particles": _stream(8, max_subscribers=5),
}


def layout_hash(service: str) -> str:
    for _cls, name, h, _topic, _buffer in kb.BLOCKS:
        if name == service:
            return f"{h:016x}"
    raise KeyError(service)


def block_class(service: str):
    for cls, name, _h, _topic, _buffer in kb.BLOCKS:
        if name == service:
            return cls
    raise KeyError(service)


def bus_config():
    """The global iceoryx2 configuration with the bus prefix (knead_bus::bus_config)."""
    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    config = iox2.config.default()
    prefix = os.environ.get(PREFIX_ENV, DEFAULT_PREFIX)
    try:
        config.global_cfg.prefix = iox2.FileName.new(prefix)
    except Exception:
        print(f"knead-bus: ignoring invalid bus prefix {prefix!r}", file=sys.stderr)
    return config


def monotonic_ns() -> int:
    """CLOCK_MONOTONIC in ns, the one clock every knead stamp is in."""
    return time.monotonic_ns()


class Bus:
    """One iceoryx2 node. Signals are left to Python (SignalHandlingMode.Disabled): the
    service's own handlers end the loop and write the stats."""

    def __init__(self, node_name="knead-camera"):
        self.config = bus_config()
        try:
            self.node = (
                iox2.NodeBuilder.new()
                .name(iox2.NodeName.new(node_name))
                .config(self.config)
                .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
                .create(iox2.ServiceType.Ipc)
            )
        except Exception as e:
            raise CameraError(f"cannot create the iceoryx2 node {node_name}: {e}") from None
        # A process killed with SIGKILL leaves its ports behind; every knead process clears
        # them at start (BusNode::cleanup_dead_nodes).
        try:
            self.node.try_cleanup_dead_nodes()
        except Exception:
            pass

    def _existing_hash(self, name):
        try:
            d = iox2.Service.details(name, self.config, iox2.MessagingPattern.PublishSubscribe, iox2.ServiceType.Ipc)
        except Exception:
            return None
        if d is None:
            return None
        values = d.attributes().key_values(iox2.AttributeKey.new(LAYOUT_HASH_KEY))
        return values[0].to_string() if values else "none"

    def open_block_service(self, service: str):
        """(pub-sub port factory, event port factory) of `knead/<service>`."""
        full = f"{NAMESPACE}/{service}"
        name = iox2.ServiceName.new(full)
        cls = block_class(service)
        qos = QOS[service]
        ours = layout_hash(service)

        def mismatch(theirs):
            return CameraError(
                f"service `{full}` carries {cls.__name__} with layout hash {theirs}, this binary has "
                f"{ours}: rebuild tools/python/knead_blocks.py and the Rust side from the same shared/blocks"
            )

        theirs = self._existing_hash(name)
        if theirs is not None and theirs != ours:
            raise mismatch(theirs)
        verifier = iox2.AttributeVerifier.new().require(
            iox2.AttributeKey.new(LAYOUT_HASH_KEY), iox2.AttributeValue.new(ours)
        )
        try:
            data = (
                self.node.service_builder(name)
                .publish_subscribe(cls)
                .max_publishers(qos.max_publishers)
                .max_subscribers(qos.max_subscribers)
                .subscriber_max_buffer_size(qos.buffer)
                .history_size(qos.history)
                .enable_safe_overflow(qos.safe_overflow)
                .open_or_create_with_attributes(verifier)
            )
        except Exception as e:
            theirs = self._existing_hash(name)
            if theirs is not None and theirs != ours:
                raise mismatch(theirs) from None
            raise CameraError(f"cannot open service `{full}`: {e}") from None
        try:
            event = (
                self.node.service_builder(name)
                .event()
                .max_listeners(qos.max_subscribers + 2)
                .max_notifiers(qos.max_publishers + 2)
                .open_or_create()
            )
        except Exception as e:
            raise CameraError(f"cannot open event service `{full}`: {e}") from None
        return data, event


_PC_OFF = {name: getattr(kb.PointCloud, name).offset for name, _t in kb.PointCloud._fields_}
_PC_SIZE = ctypes.sizeof(kb.PointCloud)


class CloudPublisher:
    """`knead/camera/points`: loan, fill in place, stamp (seq, stamp_ns), send, notify.

    The Rust publisher zeroes every sample before filling it, so a consumer reading the
    whole block (the recorder stores all 786 608 bytes) sees zeros past `count`, never an
    older frame's points. Zeroing 786 kB per frame is measurable here, so this does the
    same thing cheaper: a sample's memory starts zero (a fresh shared-memory segment), the
    highest point count ever written into each sample slot is remembered, and only the
    points between this frame's count and that mark are zeroed; every field before the
    points is written whole."""

    def __init__(self, bus: Bus, service="camera/points"):
        self.service = f"{NAMESPACE}/{service}"
        self._data, self._event = bus.open_block_service(service)
        try:
            self._port = self._data.publisher_builder().create()
            self._notifier = self._event.notifier_builder().create()
        except Exception as e:
            raise CameraError(f"cannot create a publisher on `{self.service}`: {e}") from None
        self.seq = 0
        self._high_water = {}  # sample address → most points ever written there

    def subscriber_count(self):
        return self._data.dynamic_config().number_of_subscribers()

    def loan(self):
        """A loaned sample and a (MAX_POINTS, 3) float64 view of its points, to fill."""
        uninit = self._port.loan_uninit()
        ptr = uninit.payload_ptr
        pts = np.ctypeslib.as_array((ctypes.c_double * (3 * kb.MAX_POINTS)).from_address(ptr + _PC_OFF["points"]))
        return uninit, pts.reshape(kb.MAX_POINTS, 3)

    def send(self, uninit, n, camera_pose, noise_sigma, scene_time_ns, origin_stamp_ns, inputs, mode=1):
        """Completes and sends a loaned sample whose first `n` points are filled; `inputs`:
        up to two (stamp_ns, seq, recv_ns) or None. Returns (seq, stamp_ns)."""
        ptr = uninit.payload_ptr
        hw = self._high_water.get(ptr, 0)
        if hw > n:
            ctypes.memset(ptr + _PC_OFF["points"] + 24 * n, 0, 24 * (hw - n))
        self._high_water[ptr] = max(hw, n)
        ctypes.memset(ptr, 0, _PC_OFF["points"])  # header, count, mode, pose, σ
        hdr = kb.Header.from_address(ptr + _PC_OFF["header"])
        hdr.scene_time_ns = int(scene_time_ns)
        hdr.origin_stamp_ns = int(origin_stamp_ns)
        for i, slot in enumerate(inputs[:2]):
            if slot is not None:
                hdr.inputs[i].stamp_ns, hdr.inputs[i].seq, hdr.inputs[i].recv_ns = (int(v) for v in slot)
        ctypes.c_uint64.from_address(ptr + _PC_OFF["count"]).value = n
        ctypes.c_uint64.from_address(ptr + _PC_OFF["mode"]).value = mode
        (ctypes.c_double * 7).from_address(ptr + _PC_OFF["camera_pose"])[:] = camera_pose
        ctypes.c_double.from_address(ptr + _PC_OFF["noise_sigma"]).value = float(noise_sigma)
        self.seq += 1
        hdr.seq = self.seq
        sample = uninit.assume_init()
        stamp = monotonic_ns()
        hdr.stamp_ns = stamp
        sample.send()
        try:
            self._notifier.notify()
        except Exception:
            # A failed wake-up is not a lost sample: pollers and the next notification find it.
            pass
        return self.seq, stamp


class BlockSubscriber:
    """A subscriber on `knead/<service>`; with `listen`, also a listener on the event service
    beside it (to sleep until a publisher notifies)."""

    def __init__(self, bus: Bus, service: str, buffer: int, listen=False):
        self.service = f"{NAMESPACE}/{service}"
        self.cls = block_class(service)
        data, event = bus.open_block_service(service)
        self._data = data
        try:
            self._port = data.subscriber_builder().buffer_size(min(buffer, QOS[service].buffer)).create()
            self._listener = event.listener_builder().create() if listen else None
        except Exception as e:
            raise CameraError(f"cannot create a subscriber on `{self.service}`: {e}") from None

    def publisher_count(self):
        return self._data.dynamic_config().number_of_publishers()

    def receive(self):
        """(sample, block view, recv_ns) or None. The view is valid until sample.delete()."""
        s = self._port.receive()
        if s is None:
            return None
        return s, s.payload().contents, monotonic_ns()

    def wait(self, timeout_s: float):
        """Sleeps until a publisher notifies or `timeout_s` passes (needs `listen`)."""
        if self._listener is None:
            time.sleep(timeout_s)
            return
        try:
            self._listener.timed_wait(iox2.Duration.from_secs_f64(max(timeout_s, 0.0)))
        except Exception:
            # A signal interrupts the wait (ListenerWaitError.InterruptSignal): the loop
            # sees the stop request it set.
            pass
