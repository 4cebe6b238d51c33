"""Synthetic depth images in numpy, for the software and sim sources: what a depth camera at
a known pose would measure of a known scene, as z16 pixels.

Rays are parametrised by the camera-frame depth s (the z16 quantity itself): pixel (u, v)
has the camera-frame direction d = ((u − ppx)/fx, (v − ppy)/fy, 1) and world direction
D = R d, so its world point at depth s is t + s·D and every intersection below solves for s
directly. The nearest hit per pixel wins (a z-buffer): the box hides the table, the sphere
hides both. Range noise is Gaussian along the ray (σ in metres of range, i.e. σ/|d| of
depth), then the depth is quantised to the stream's depth units; 0 is "no return"."""

import numpy as np


class RayGrid:
    """Per-pixel camera rays of pinhole intrinsics (no distortion: the software device
    declares none)."""

    def __init__(self, width, height, fx, fy, ppx, ppy, rotation, translation):
        u = np.arange(width, dtype=np.float64)
        v = np.arange(height, dtype=np.float64)
        xn = np.broadcast_to((u - ppx) / fx, (height, width)).ravel()
        yn = np.broadcast_to(((v - ppy) / fy)[:, None], (height, width)).ravel()
        d = np.stack([xn, yn, np.ones_like(xn)], axis=1)  # (N, 3) camera frame
        self.width, self.height = width, height
        self.ray_norm = np.linalg.norm(d, axis=1)  # range per unit depth
        self.world_dir = d @ np.asarray(rotation, float).T  # (N, 3) world frame
        self.origin = np.asarray(translation, float)


def hit_plane_z(grid: RayGrid, z0):
    """Depth to the horizontal plane z = z0 (inf where the ray misses it)."""
    dz = grid.world_dir[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (z0 - grid.origin[2]) / dz
    s[~(s > 0)] = np.inf
    return s


def hit_box(grid: RayGrid, centre, size):
    """Depth to an axis-aligned box (slab method), inf on a miss."""
    c = np.asarray(centre, float)
    h = 0.5 * np.asarray(size, float)
    o = grid.origin
    d = grid.world_dir
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (c - h - o) * inv
        t2 = (c + h - o) * inv
    tmin = np.nanmax(np.minimum(t1, t2), axis=1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=1)
    s = np.where((tmax >= tmin) & (tmin > 0), tmin, np.inf)
    return s


def hit_sphere(grid: RayGrid, centre, radius, dirs=None, origin=None):
    """Depth to the near side of a sphere, inf on a miss."""
    d = grid.world_dir if dirs is None else dirs
    o = grid.origin if origin is None else origin
    oc = o - np.asarray(centre, float)
    a = np.einsum("ij,ij->i", d, d)
    b = d @ oc
    c = oc @ oc - radius * radius
    disc = b * b - a * c
    with np.errstate(invalid="ignore"):
        s = (-b - np.sqrt(disc)) / a
    s[~((disc >= 0) & (s > 0))] = np.inf
    return s


def quantise(depth_s, grid: RayGrid, sigma, depth_units, rng, dropout=0.0):
    """Noisy z16 pixels of a depth image (s per pixel, inf = no return)."""
    valid = np.isfinite(depth_s)
    # In depth units, float32 (the noise draw is most of the cost: float32 halves it).
    s = (depth_s[valid] / depth_units).astype(np.float32)
    if sigma > 0:
        noise = rng.standard_normal(len(s), dtype=np.float32)
        noise *= (sigma / depth_units / grid.ray_norm[valid]).astype(np.float32)
        s += noise
    raw = np.zeros(depth_s.shape, np.uint16)
    np.rint(s, out=s)
    np.clip(s, 0, 65535, out=s)
    raw[valid] = s
    if dropout > 0:
        raw[rng.random(raw.shape, dtype=np.float32) < dropout] = 0
    return raw


class SplatRenderer:
    """Particles as small spheres (radius `splat_radius`), the EE sphere and the table plane,
    for the sim source. Each particle is tested against the rays of a square pixel window
    around its projection (the window fits the largest splat of the frame), all particles at
    once; the z-buffer is a minimum per pixel (np.minimum.at)."""

    def __init__(self, grid: RayGrid, fx, fy, ppx, ppy, rotation, table_z):
        self.grid = grid
        self.f = (fx, fy, ppx, ppy)
        self.r_cw = np.asarray(rotation, float).T  # camera_from_world
        self.table = hit_plane_z(grid, table_z)

    def render(self, particles, splat_radius, ee=None):
        g = self.grid
        fx, fy, ppx, ppy = self.f
        depth = self.table.copy()
        if ee is not None:
            np.minimum(depth, hit_sphere(g, ee[0], ee[1]), out=depth)
        if len(particles):
            pc = (particles - g.origin) @ self.r_cw.T  # camera frame
            pc = pc[pc[:, 2] > splat_radius + 0.01]
            if len(pc):
                u0 = fx * pc[:, 0] / pc[:, 2] + ppx
                v0 = fy * pc[:, 1] / pc[:, 2] + ppy
                half = int(np.ceil(fx * splat_radius / (pc[:, 2].min() - splat_radius))) + 1
                off = np.arange(-half, half + 1)
                du, dv = np.meshgrid(off, off)
                uu = (np.rint(u0)[:, None] + du.ravel()[None, :]).astype(np.int64)
                vv = (np.rint(v0)[:, None] + dv.ravel()[None, :]).astype(np.int64)
                inside = (uu >= 0) & (uu < g.width) & (vv >= 0) & (vv < g.height)
                pix = vv * g.width + uu
                # Ray-sphere in the camera frame: ray d = (xn, yn, 1) from the origin.
                xn = (uu - ppx) / fx
                yn = (vv - ppy) / fy
                a = xn * xn + yn * yn + 1.0
                b = xn * pc[:, 0:1] + yn * pc[:, 1:2] + pc[:, 2:3]
                c = (pc * pc).sum(axis=1)[:, None] - splat_radius * splat_radius
                disc = b * b - a * c
                ok = inside & (disc >= 0)
                s = (b[ok] - np.sqrt(disc[ok])) / a[ok]
                np.minimum.at(depth, pix[ok], s)
        return depth
