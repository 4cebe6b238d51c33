"""Pipeline timing on this machine: `services/camera/bench.py [--frames N]` (venv Python).

Frames from the software source's renderer (the scene's dough box, an EE sphere, σ 1 mm,
640 × 480) go through a live software device, and each step is timed per frame:

- rs.pointcloud: librealsense's deprojection of the whole frame to camera-frame xyz, as
  numpy, then to the world (what a pipeline built on it would start from);
- ray grid: this pipeline's deprojection of the whole frame, z · D with D precomputed per
  pixel (world frame directly);
- pipeline: DepthPipeline.process, all steps (crop, plane, EE, decimation): it deprojects only
  the pixels that survive the crop and the plane window, which is why it is faster still.

Prints one JSON line: p50 / p99 (ms) of each."""

import argparse
import json
import math
import os
import sys
import time

here = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [here, os.path.join(here, "..", "..", "tools", "python")]

# One BLAS thread: OpenBLAS workers spin between small products and take the CPU the
# service is being measured on (knead_camera/__main__.py does the same).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
import numpy as np  # noqa: E402
import pyrealsense2 as rs  # noqa: E402

from knead_camera import render  # noqa: E402
from knead_camera.extrinsics import from_look_at, look_at_rotation  # noqa: E402
from knead_camera.pipeline import DepthPipeline  # noqa: E402
from knead_camera.scene import default_scene_path, load_scene  # noqa: E402
from knead_camera.softdevice import SoftwareDepthDevice  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=300)
    a = ap.parse_args()
    scene = load_scene(default_scene_path())
    w, h = 640, 480
    f = 0.5 * h / math.tan(math.radians(0.5 * scene.camera.fov_y_deg))
    r = look_at_rotation(scene.camera.position, scene.camera.look_at)
    t = np.asarray(scene.camera.position)
    grid = render.RayGrid(w, h, f, f, (w - 1) / 2, (h - 1) / 2, r, t)
    depth = render.hit_plane_z(grid, scene.table_height)
    np.minimum(depth, render.hit_box(grid, scene.dough_box[:3], scene.dough_box[3:]), out=depth)
    sphere = (0.085, -0.03, 0.055)
    np.minimum(depth, render.hit_sphere(grid, sphere, scene.ee_radius), out=depth)
    rng = np.random.default_rng(0)
    bank = [render.quantise(depth, grid, 0.001, 1e-4, rng).reshape(h, w) for _ in range(8)]
    dev = SoftwareDepthDevice("BENCH", "bench", w, h, 30, f, f, (w - 1) / 2, (h - 1) / 2, 1e-4)
    ext = from_look_at(scene.camera.position, scene.camera.look_at, "bench")
    pipe = DepthPipeline(ext, scene.workspace, 0.001, 5.0, 32768, scene.ee_radius, 0.005)
    pipe.prepare(dev.profile.get_intrinsics(), 1e-4)
    pc = rs.pointcloud()
    R32 = r.astype(np.float32)
    t32 = t.astype(np.float32)
    out = np.empty((32768, 3))
    times = {"rs_pointcloud": [], "ray_grid": [], "pipeline": []}
    for i in range(a.frames):
        dev.inject(bank[i % len(bank)], time.monotonic_ns() / 1e6, i + 1, rs.timestamp_domain.hardware_clock)
        ok, fr = dev.queue.try_wait_for_frame(1000)
        d = fr.as_depth_frame()
        raw = np.asanyarray(d.get_data()).reshape(-1)
        c0 = time.perf_counter()
        pts = pc.calculate(d)
        v = np.asanyarray(pts.get_vertices()).view(np.float32).reshape(-1, 3)
        world = v @ R32.T
        world += t32
        c1 = time.perf_counter()
        z = raw * np.float32(1e-4)
        world2 = pipe.D * z[:, None]
        world2 += pipe.t32
        c2 = time.perf_counter()
        pipe.process(raw, dev.profile.get_intrinsics(), 1e-4, sphere, out)
        c3 = time.perf_counter()
        times["rs_pointcloud"].append(c1 - c0)
        times["ray_grid"].append(c2 - c1)
        times["pipeline"].append(c3 - c2)
        time.sleep(0.01)
    dev.close()
    out = {}
    for k, v in times.items():
        v = np.asarray(v[5:]) * 1e3
        out[k] = {"p50_ms": round(float(np.percentile(v, 50)), 3), "p99_ms": round(float(np.percentile(v, 99)), 3)}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
