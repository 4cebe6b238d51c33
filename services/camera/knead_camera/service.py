"""The service loop: a source's depth frames → the pipeline → knead/camera/points.

Per frame: stamp its arrival (CLOCK_MONOTONIC), count frame-number gaps, map its device
timestamp to CLOCK_MONOTONIC (clock.py), pick the robot/state sample nearest its exposure
(the EE sphere to remove) and the latest (its scene time), run the pipeline, publish. The
frame → publish latency is measured from the arrival stamp to the publish stamp.

While waiting for a frame (in slices of 5 ms), robot/state is drained, so little is pending
when a frame arrives. No frame for `--timeout` s (plus a start-up grace for the first): the
device is gone; the service says so, publishes nothing further and exits 3. SIGINT/SIGTERM:
a clean exit 0. Stats are written at every exit once the source is open.

Diagnostics: with $KNEAD_CAMERA_LATENCY_DUMP=FILE, every frame's frame → publish latency
(ms) is written to FILE at a normal exit; with $KNEAD_CAMERA_FRAME_LOG=FILE, one line
"seq frame_number arrival_ns origin_ns stamp_ns" per published frame at every exit (the test
driver matches the clouds it reads to the frames injected)."""

import os
import signal
import sys
import time

import numpy as np

from . import clock as clk
from .bus import Bus, BlockSubscriber, CloudPublisher, monotonic_ns
from .cli import parse_args
from .errors import EXIT_OK, CameraError, DeviceVanished
from .extrinsics import from_look_at, load_extrinsics, look_at_rotation
from .pipeline import DepthPipeline
from .scene import default_scene_path, load_scene
from .states import StateHistory
from .stats import Stats


class Log:
    def __init__(self, quiet):
        self.quiet = quiet

    def info(self, msg):
        if not self.quiet:
            print(f"knead-camera: {msg}", file=sys.stderr, flush=True)


def _intrinsics(args, scene):
    """Pinhole intrinsics of the software/sim device: the scene camera's vertical field of
    view at --width × --height, square pixels, the principal point at the image centre
    (pixel centres at integers: the Rust camera's (u + 0.5 − W/2) / f)."""
    import math

    w, h = args.width, args.height
    fov = args.fov_y_deg if args.fov_y_deg is not None else scene.camera.fov_y_deg
    if not 1.0 < fov < 170.0:
        raise CameraError(f"--fov-y-deg: expected 1 … 170 degrees, got {fov}")
    f = 0.5 * h / math.tan(math.radians(0.5 * fov))
    return (w, h, f, f, 0.5 * (w - 1), 0.5 * (h - 1))


def run(args, log, stop_flag):
    scene = load_scene(args.scene or default_scene_path())
    kind, _, spec = args.source.partition(":")
    sigma = args.noise_sigma if args.noise_sigma is not None else scene.camera.noise_sigma
    args.noise_sigma = sigma
    if args.table_height is None:
        args.table_height = scene.table_height
    if args.box is None:
        args.box = scene.dough_box
    if kind == "sim":
        # The simulated camera is the scene's: its resolution and frame rate, unless given.
        args.width = args.width or scene.camera.width
        args.height = args.height or scene.camera.height
        args.fps = args.fps or max(1, round(1.0 / scene.camera.period))
    else:
        args.width, args.height, args.fps = args.width or 640, args.height or 480, args.fps or 30
    if args.dropout is None:
        args.dropout = scene.camera.dropout if kind == "sim" else 0.0
    if args.extrinsics:
        ext = load_extrinsics(args.extrinsics)
    else:
        ext = from_look_at(scene.camera.position, scene.camera.look_at, f"{scene.path} [camera] position/look_at")
        if kind == "realsense":
            # Only good as the first guess `knead calibrate camera` starts from (with
            # --keep-ee): a real camera is never exactly where the scene says.
            print(
                "knead-camera: warning: no --extrinsics: publishing in the frame of the scene's nominal "
                "camera pose, uncalibrated (run `knead calibrate camera`, then pass its file)",
                file=sys.stderr,
                flush=True,
            )
    crop = args.crop or scene.workspace

    bus = Bus()
    states = StateHistory(BlockSubscriber(bus, "robot/state", buffer=256))
    true_r = look_at_rotation(scene.camera.position, scene.camera.look_at)
    true_t = np.asarray(scene.camera.position, float)
    try:
        source = _open_source(kind, spec, args, scene, true_r, true_t, bus, states)
    except CameraError as e:
        # A refused device's librealsense objects (a started playback pipeline) abort the
        # process now and then when destroyed at exit (a heap abort, ~1 exit in 40): nothing
        # is written yet, so main() ends the process without destroying them.
        e.hard_exit = True
        raise

    stats = Stats(kind)
    offset = clk.ExposureClock(live=source.live_timestamps, fixed_offset_ns=source.fixed_clock_offset_ns)
    # Diagnostics: $KNEAD_CAMERA_FRAME_LOG=FILE: "seq frame_number arrival_ns origin_ns
    # stamp_ns" per published frame, written at exit (the test matches clouds to frames).
    frame_log_path = os.environ.get("KNEAD_CAMERA_FRAME_LOG") or None
    frame_log = [] if frame_log_path else None
    margin = args.ee_margin if args.ee_margin is not None else 0.002 + 3 * sigma
    pipe = DepthPipeline(ext, crop, sigma, args.plane_k, args.max_points, scene.ee_radius, margin, seed=args.seed)
    try:
        ext.check_serial(source.serial, source.device)
        pub = CloudPublisher(bus)
        pose7 = ext.pose7()
        if source.stream_info is not None:
            pipe.prepare(*source.stream_info)
        log.info(
            f"source {args.source}: {source.device}; extrinsics {ext.source} (serial {ext.serial or 'any'}); "
            f"crop {tuple(round(v, 4) for v in crop)}; σ {sigma * 1e3:.2f} mm; publishing {pub.service} "
            f"(bus prefix {os.environ.get('KNEAD_BUS_PREFIX', 'knead_')})"
        )
        print("ready", flush=True)
        # Streaming starts last, right before the loop: a frame waiting in a queue while the
        # service starts up would arrive late and skew the clock offset's first estimate.
        source.start()
        start_ns = monotonic_ns()
        _loop(args, log, stop_flag, source, pub, pipe, states, offset, stats, pose7, sigma, start_ns, frame_log)
        if os.environ.get("KNEAD_CAMERA_LATENCY_DUMP"):
            np.savetxt(os.environ["KNEAD_CAMERA_LATENCY_DUMP"], np.asarray(stats.latency_ns) / 1e6, fmt="%.3f")
    finally:
        extra = source.close()
        stats.extra.update(extra)
        stats.extra["device"] = source.device
        stats.extra["state_samples"] = states.n
        stats.clock_offset_ns = offset.offset_ns
        stats.extra["timestamp_domain"] = offset.domain
        stats.extra["clock_mapping"] = offset.mapping()
        stats.extra["clock_offset_steps"] = offset.steps
        stats.extra["plane_fit_failures"] = pipe.fitter.failures
        stats.extra["plane_window_rebuilds"] = pipe.window_rebuilds
        if frame_log is not None:
            try:
                np.savetxt(frame_log_path, np.asarray(frame_log, np.int64).reshape(-1, 5), fmt="%d")
            except OSError as e:
                print(f"knead-camera: $KNEAD_CAMERA_FRAME_LOG {frame_log_path}: cannot write: {e}", file=sys.stderr, flush=True)
        if args.stats_json:
            try:
                stats.write(args.stats_json)
            except OSError as e:
                print(f"knead-camera: --stats-json {args.stats_json}: cannot write: {e.strerror}", file=sys.stderr, flush=True)
        log.info(
            f"{stats.frames_published} frames published of {stats.frames_in} in, {stats.frames_dropped} dropped, "
            f"{stats.frames_lost} lost; latency ms {stats.latency_ms()}; clock offset {stats.clock_offset_ns} ns"
        )
    return EXIT_OK


def _open_source(kind, spec, args, scene, true_r, true_t, bus, states):
    if kind == "software":
        from .sources import SoftwareSource

        return SoftwareSource(args, scene, _intrinsics(args, scene), true_r, true_t)
    elif kind == "sim":
        from .sources import SimSource

        return SimSource(args, scene, _intrinsics(args, scene), true_r, true_t, bus, states)
    elif kind == "playback":
        from .sources import PlaybackSource

        return PlaybackSource(spec)
    else:
        from .sources import RealSenseSource

        return RealSenseSource(spec, args.width, args.height, args.fps, args.record)


def _loop(args, log, stop_flag, source, pub, pipe, states, offset, stats, pose7, sigma, start_ns, frame_log=None):
    last_frame = time.monotonic()
    first = True
    warned_arrival = False
    warned_lag = False
    intr_cache = {}
    next_log = time.monotonic() + 30.0
    max_age_ns = int(args.ee_max_age * 1e9)
    while not stop_flag[0]:
        states.drain()
        limit = args.timeout + (source.first_frame_grace_s if first else 0.0)
        left = last_frame + limit - time.monotonic()
        if left <= 0:
            if source.ended():
                break
            raise DeviceVanished(
                f"device {source.device} vanished: no frame for {limit:.1f} s "
                f"(after {stats.frames_in} frames); publishing nothing further"
            )
        frame = source.wait(min(left, 0.005))
        if frame is None:
            if source.ended():
                log.info(f"end of {source.device}")
                break
            continue
        arrival = monotonic_ns()
        last_frame = time.monotonic()
        states.drain()
        stats.frames_in += 1
        stats.frame_number(int(frame.get_frame_number()))
        try:
            device_ns = int(round(frame.get_timestamp() * 1e6))
            domain = frame.get_frame_timestamp_domain().name
            meta = source.meta(frame)
            mapped, note = offset.update(device_ns, domain, arrival)
            if meta is not None and meta.origin_stamp_ns is not None:
                origin = meta.origin_stamp_ns
            else:
                # The clock maps the frame timestamp (its readout); the exposure's middle
                # was the metadata's lag before it (see clock.py).
                lag = clk.exposure_lag_ns(frame)
                if lag is None:
                    stats.frames_without_exposure_metadata += 1
                    if not warned_lag:
                        warned_lag = True
                        log.info(
                            f"{source.device}: frames without sensor_timestamp/frame_timestamp metadata: "
                            "stamped at their timestamp (the readout; for system_time the arrival), not at the middle of their exposure"
                        )
                else:
                    mapped -= lag
                    stats.exposure_lag_ns = lag
                origin = mapped
                if mapped > arrival:
                    # Nothing is exposed after it arrived: a wrong clock mapping (every frame)
                    # or a badly sampled realtime offset (rare); counted, never hidden.
                    stats.exposure_after_arrival += 1
            origin = min(origin, arrival)
            if note:
                log.info(
                    f"clock offset device → monotonic {offset.offset_ns} ns (timestamp domain {domain}: "
                    f"{offset.mapping()}; {note})"
                )
            first = False
            if domain == "system_time" and not warned_arrival and source.live_timestamps:
                warned_arrival = True
                print(
                    f"knead-camera: warning: {source.device}: frames carry arrival times (timestamp domain "
                    "system_time: no frame metadata), so latency is measured from arrival, not exposure",
                    file=sys.stderr,
                    flush=True,
                )
            latest = states.latest()
            centre = None
            if not args.keep_ee and states.n:
                if meta is not None and meta.scene_time_ns is not None:
                    st = states.nearest_scene(meta.scene_time_ns)
                    age = abs(st.scene_time_ns - meta.scene_time_ns)
                else:
                    st = states.nearest(origin)
                    age = abs(st.stamp_ns - origin)
                if age <= max_age_ns:
                    centre = st.position
                else:
                    stats.frames_unmasked += 1
            if meta is not None and meta.scene_time_ns is not None:
                scene_t = meta.scene_time_ns
            else:
                scene_t = clk.scene_time_ns(origin, (latest.stamp_ns, latest.scene_time_ns) if latest else None, start_ns)
            prof = frame.get_profile()
            key = prof.unique_id()
            intr = intr_cache.get(key)
            if intr is None:
                intr = intr_cache[key] = prof.as_video_stream_profile().get_intrinsics()
            raw = np.asanyarray(frame.get_data()).reshape(-1)
            sample, dst = pub.loan()
            n_pts, plane = pipe.process(raw, intr, frame.get_units(), centre, dst)
            if not np.isfinite(dst[:n_pts]).all():
                raise ValueError("non-finite points")  # Block::validate would reject it
            inputs = [
                (latest.stamp_ns, latest.seq, latest.recv_ns) if latest else None,
                meta.input_slot if meta is not None else None,
            ]
            _seq, stamp = pub.send(sample, n_pts, pose7, sigma, scene_t, origin, inputs)
        except CameraError:
            raise
        except Exception as e:  # a frame that cannot be published is counted, not fatal
            stats.frames_lost += 1
            log.info(f"frame {frame.get_frame_number()} not published: {type(e).__name__}: {e}")
            continue
        stats.latency_ns.append(stamp - arrival)
        if frame_log is not None:
            frame_log.append((_seq, int(frame.get_frame_number()), arrival, origin, stamp))
        stats.frames_published += 1
        stats.points_total += n_pts
        stats.plane = plane
        stats.clock_offset_ns = offset.offset_ns
        if args.frames and stats.frames_published >= args.frames:
            break
        if time.monotonic() >= next_log:
            next_log += 30.0
            log.info(
                f"{stats.frames_published} frames, {stats.frames_dropped} dropped, latency ms {stats.latency_ms()}, "
                f"clock offset {offset.offset_ns} ns"
            )


def main(argv=None):
    args = parse_args(argv)
    log = Log(args.quiet)
    stop_flag = [False]

    def on_signal(signum, _frame):
        stop_flag[0] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        code = run(args, log, stop_flag)
    except CameraError as e:
        print(f"knead-camera: {e.message}", file=sys.stderr, flush=True)
        code = e.code
        if getattr(e, "hard_exit", False):
            sys.stdout.flush()
            os._exit(code)
    sys.stdout.flush()
    sys.stderr.flush()
    return code
