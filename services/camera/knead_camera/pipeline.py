"""Depth frame → the world-frame points of what stands on the table.

Steps, for one z16 image (all numpy, whole-image vectorised, tables built once):

1. table plane: fitted on a fixed subsample of ≈ 1200 pixels of the crop (plane.py);
2. crop and table removal in one test on the raw uint16 pixels: the workspace box is turned,
   once per (intrinsics, extrinsics, depth units), into a per-pixel interval of raw z16
   values whose points t + z·D lie inside it (a ray-box slab test per pixel; it drops the
   zero, no-return pixels too), and "more than k·σ above the plane" is folded into the same
   interval (a pixel's distance to the plane is linear in its raw value: see
   _plane_window); the interval is rebuilt only when the fitted plane moves. Per frame
   this is two uint16 comparisons per pixel, before any float work;
3. the surviving pixels (the object, ≈ 5 % of the image) become world points t + z·D, with
   D = R·((u − ppx)/fx, (v − ppy)/fy, 1) precomputed per pixel (librealsense's own
   deprojection builds it when the stream has lens distortion), in float32 (0.1 µm at
   1 m, far below the noise);
4. the EE sphere: points within radius + margin of its centre (the robot's reported pose at
   the frame's time) are removed;
5. decimation to at most `max_points`, evenly over the image (every n/max-th point in pixel
   order: the surface keeps its density profile); written straight into the loaned
   shared-memory sample.

Measured on the 2-core dev machine (services/camera/bench.py, 640 × 480, box + sphere +
table): the whole of this ≈ 1.0 ms p50, 2.0 ms p99. Deprojecting the whole frame first costs
more than that alone: rs.pointcloud + the world transform 2.3 ms p50, this ray grid on every
pixel 2.6 ms; so the pipeline deprojects only what survives the raw-value tests.
"""

import math

import numpy as np
import pyrealsense2 as rs

from .plane import PlaneFitter


def camera_rays(intr):
    """(N, 3) camera-frame rays (x, y, 1) of every pixel, row-major."""
    w, h = intr.width, intr.height
    no_distortion = intr.model == rs.distortion.none or not any(intr.coeffs)
    if no_distortion:
        u = np.arange(w, dtype=np.float64)
        v = np.arange(h, dtype=np.float64)
        xn = np.broadcast_to((u - intr.ppx) / intr.fx, (h, w)).ravel()
        yn = np.broadcast_to(((v - intr.ppy) / intr.fy)[:, None], (h, w)).ravel()
        return np.stack([xn, yn, np.ones_like(xn)], axis=1)
    # Lens distortion: librealsense's model, pixel by pixel, once at start (≈ 1 s at VGA).
    out = np.empty((w * h, 3))
    i = 0
    for v in range(h):
        for u in range(w):
            out[i] = rs.rs2_deproject_pixel_to_point(intr, [float(u), float(v)], 1.0)
            i += 1
    return out


def crop_intervals(origin, dirs, box, depth_units):
    """Per pixel, the raw z16 interval [lo, hi] whose points t + z·D lie in `box`
    (xmin, xmax, ymin, ymax, zmin, zmax); an empty interval is lo > hi."""
    lo_b = np.array(box[0::2], float)
    hi_b = np.array(box[1::2], float)
    par = dirs == 0
    safe = np.where(par, 1.0, dirs)
    ta = (lo_b - origin) / safe
    tb = (hi_b - origin) / safe
    t1 = np.where(par, -np.inf, np.minimum(ta, tb))
    t2 = np.where(par, np.inf, np.maximum(ta, tb))
    # A ray parallel to a slab crosses the box only if the camera is within that slab.
    inside_par = np.all(~par | ((origin >= lo_b) & (origin <= hi_b)), axis=1)
    s_lo = np.max(t1, axis=1)
    s_hi = np.min(t2, axis=1)
    s_lo = np.maximum(s_lo, 0.0)
    lo = np.ceil(s_lo / depth_units)
    hi = np.floor(np.minimum(s_hi, 65535 * depth_units) / depth_units)
    lo = np.maximum(lo, 1)
    empty = ~inside_par | (hi < lo) | ~np.isfinite(lo) | ~np.isfinite(hi)
    lo = np.where(empty, 65535, lo)
    hi = np.where(empty, 0, hi)
    return lo.astype(np.uint16), hi.astype(np.uint16)


class DepthPipeline:
    def __init__(self, extrinsics, crop, sigma, plane_k, max_points, ee_radius, ee_margin, seed=0, plane_sample=1200):
        self.R = np.asarray(extrinsics.rotation, float)
        self.t = np.asarray(extrinsics.translation, float)
        self.crop = crop
        self.sigma = sigma
        self.remove_thr = max(plane_k * sigma, 0.001)
        self.max_points = max_points
        self.ee_reach = ee_radius + ee_margin
        self.fitter = PlaneFitter(sigma, seed)
        self.plane_sample = plane_sample
        self.remove_plane = True
        # The window is rebuilt when the fitted plane moves by more than this (see
        # _plane_window): at most ≈ 0.3 mm of the removal threshold, against k·σ.
        self.tol_angle = 3e-4
        self.tol_offset = max(0.1 * sigma, 5e-5)
        self._key = None
        self._window_plane = None
        self.window_rebuilds = 0

    def _setup(self, intr, units):
        n = intr.width * intr.height
        units = float(np.float32(units))  # frames report float32 units; one key for both
        key = (intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy, int(intr.model), tuple(intr.coeffs), units)
        if key == self._key:
            return
        rays = camera_rays(intr)
        dirs = rays @ self.R.T
        self.dirs = dirs
        self.D = np.ascontiguousarray(dirs, np.float32)
        self.DX, self.DY, self.DZ = (np.ascontiguousarray(self.D[:, i]) for i in range(3))
        self.t32 = self.t.astype(np.float32)
        self.clo, self.chi = crop_intervals(self.t, dirs, self.crop, units)
        self.lo, self.hi = self.clo.copy(), self.chi.copy()
        self.m1 = np.empty(n, bool)
        self.m2 = np.empty(n, bool)
        # The plane's subsample: a fixed, evenly spread set of pixels (a stride prime to
        # 2, 3 and 5, so it does not line up with image columns).
        stride = max(1, n // (4 * self.plane_sample))
        while stride > 1 and any(stride % p == 0 for p in (2, 3, 5)):
            stride += 1
        self.sample_px = np.arange(stride // 2, n, stride)
        self.s_clo, self.s_chi = self.clo[self.sample_px], self.chi[self.sample_px]
        self.s_dirs = dirs[self.sample_px]
        self.units = units
        self.units32 = np.float32(units)
        self._window_plane = None
        self._key = key

    def _plane_window(self, plane):
        """Folds "more than thr above the plane" into the per-pixel raw window. A pixel of
        raw value r on ray D is r·α + β from the plane, α = units·(n·D), β = n·t − offset,
        linear in r: keeping r·α + β > thr is a bound on r (an upper one where deeper is
        closer to the table, α < 0; a lower one where α > 0). The window is rebuilt only
        when the plane has moved by more than tol_angle / tol_offset since the last build:
        a full-image pass then, two uint16 comparisons per pixel in every other frame."""
        wp = self._window_plane
        if wp is not None:
            ang = float(np.linalg.norm(plane.normal - wp.normal))
            if ang <= self.tol_angle and abs(plane.offset - wp.offset) <= self.tol_offset:
                return
        f32 = np.float32
        alpha = self.D @ (self.units * plane.normal).astype(f32)
        beta = f32(plane.normal @ self.t - plane.offset - self.remove_thr)
        with np.errstate(divide="ignore", invalid="ignore"):
            r0 = np.divide(-beta, alpha)  # the raw value on the threshold surface
        # α < 0 (deeper is nearer the table): keep r < r0, i.e. r ≤ ceil(r0) − 1.
        hi_p = np.ceil(r0)
        hi_p -= 1
        hi_p[~(alpha < 0)] = 65535 if beta > 0 else -1  # α ≥ 0 with the plane above: nothing
        np.clip(hi_p, -1, 65535, out=hi_p)
        # α > 0 (deeper is farther from the table, a ray rising above it): keep r > r0.
        pos = alpha > 0
        lo_p = np.zeros_like(alpha)
        if pos.any():
            lo_p[pos] = np.floor(r0[pos]) + 1
            np.clip(lo_p, 0, 65536, out=lo_p)
            hi_p[pos] = 65535
        hi = np.minimum(self.chi, hi_p.astype(np.int32))
        lo = np.maximum(self.clo, lo_p.astype(np.int32))
        empty = (hi < lo) | (hi < 0) | (lo > 65535)
        lo[empty] = 65535
        hi[empty] = 0
        self.lo = lo.astype(np.uint16)
        self.hi = hi.astype(np.uint16)
        self._window_plane = plane
        self.window_rebuilds += 1

    def prepare(self, intr, units):
        """Builds the per-pixel tables and runs two empty frames through, so the first real
        frame is not slower than the rest."""
        out = np.empty((self.max_points, 3))
        for _ in range(2):
            self.process(np.zeros(intr.width * intr.height, np.uint16), intr, units, (0.0, 0.0, 0.0), out)
        self.fitter.failures = 0

    def process(self, raw, intr, units, sphere_centre, out):
        """Writes the world points of one z16 image `raw` (flat uint16) into `out` (an
        (≥ max_points, 3) float64 array: the loaned sample's points); returns their number
        and the table plane (or None)."""
        self._setup(intr, units)
        plane = None
        if self.remove_plane:
            rs_ = raw[self.sample_px]
            ok = (rs_ >= self.s_clo) & (rs_ <= self.s_chi)
            if ok.sum() > self.plane_sample:
                ok[ok] = np.arange(int(ok.sum())) % math.ceil(ok.sum() / self.plane_sample) == 0
            z = rs_[ok] * self.units
            pts = z[:, None] * self.s_dirs[ok] + self.t
            plane = self.fitter.fit(pts, self.t)
            if plane is not None:
                self._plane_window(plane)
        m1, m2 = self.m1, self.m2
        np.greater_equal(raw, self.lo, out=m1)
        np.less_equal(raw, self.hi, out=m2)
        np.logical_and(m1, m2, out=m1)
        idx = np.flatnonzero(m1)
        z = raw[idx] * self.units32
        x = self.DX[idx] * z
        x += self.t32[0]
        y = self.DY[idx] * z
        y += self.t32[1]
        w = self.DZ[idx] * z
        w += self.t32[2]
        if sphere_centre is not None and len(idx):
            cx, cy, cz = (np.float32(v) for v in sphere_centre)
            d2 = (x - cx) ** 2
            d2 += (y - cy) ** 2
            d2 += (w - cz) ** 2
            keep = d2 > np.float32(self.ee_reach**2)
            if not keep.all():
                x, y, w = x[keep], y[keep], w[keep]
        k = len(x)
        if k > self.max_points:
            pick = (np.arange(self.max_points, dtype=np.int64) * k) // self.max_points
            x, y, w = x[pick], y[pick], w[pick]
            k = self.max_points
        out[:k, 0] = x
        out[:k, 1] = y
        out[:k, 2] = w
        return k, plane
