"""The table plane, fitted in every frame (not assumed to be z = 0: a table is never quite
level with the robot's base, and a calibration is never quite right either).

On a fixed subsample of the cropped pixels (≈ 1200 points):

- RANSAC: 48 random three-point hypotheses (plus the previous frame's plane), all scored at
  once as one (points × planes) distance matrix; the one with most points within 2.5σ wins;
- then least squares: the normal is the eigenvector of the inliers' covariance with the
  smallest eigenvalue (total least squares: the noise is along the rays, not along z),
  twice, re-selecting the inliers with the refined plane.

The table does not move between frames, so a frame first tries the previous plane: if it
still holds at least 90 % of the inliers the last full search found, it is only refined by
least squares; the full RANSAC search runs on the first frame, every 15th, and whenever the
previous plane stops fitting. Consecutive fits are averaged (exponentially, weight 0.2 for
the new one): the table is still, and a steadier plane keeps the pipeline from rebuilding
its per-pixel removal window for fit noise alone; a fit farther than 3 mrad or 10σ from the
average (the table, or the camera, moved) restarts the average from it. The normal is
oriented towards the camera, so "above the table" is a positive distance. The table dominates the crop, so the largest plane is the
table, not the dough's top."""

import numpy as np


class Plane:
    """n · p = offset, |n| = 1, the camera on the positive side."""

    def __init__(self, normal, offset):
        self.normal = np.asarray(normal, float)
        self.offset = float(offset)

    def as_dict(self):
        return {"normal": [float(v) for v in self.normal], "offset": self.offset}


class PlaneFitter:
    def __init__(self, sigma, seed=0, hypotheses=48, min_points=30, search_every=15, smoothing=0.2):
        self.thr = max(2.5 * sigma, 0.0005)
        self.smoothing = smoothing
        self.jump_angle = 3e-3
        self.jump_offset = max(10 * sigma, 0.002)
        self.restarts = 0
        self.rng = np.random.default_rng(seed)
        self.hyp = hypotheses
        self.min_points = min_points
        self.search_every = search_every
        self.prior = None
        self.prior_inliers = 0.0  # inlier fraction of the last full search
        self.frames = 0
        self.failures = 0
        self.searches = 0

    @staticmethod
    def _refine(p):
        c = p.mean(axis=0)
        q = p - c
        w, v = np.linalg.eigh(q.T @ q)
        n = v[:, 0]
        return n, float(n @ c)

    def _search(self, pts):
        m = len(pts)
        tri = self.rng.integers(0, m, (self.hyp, 3))
        p0, p1, p2 = pts[tri[:, 0]], pts[tri[:, 1]], pts[tri[:, 2]]
        nrm = np.cross(p1 - p0, p2 - p0)
        ln = np.linalg.norm(nrm, axis=1)
        good = ln > 1e-12
        nrm = nrm[good] / ln[good, None]
        off = np.einsum("ij,ij->i", nrm, p0[good])
        if self.prior is not None:
            nrm = np.vstack([nrm, self.prior.normal])
            off = np.append(off, self.prior.offset)
        if len(nrm) == 0:
            return None
        counts = (np.abs(pts @ nrm.T - off) < self.thr).sum(axis=0)
        best = int(np.argmax(counts))
        self.searches += 1
        self.prior_inliers = counts[best] / m
        return nrm[best], off[best]

    def fit(self, pts, camera_pos):
        """Plane of `pts` (m, 3), or the previous one (or None) when too few points."""
        m = len(pts)
        self.frames += 1
        if m < self.min_points:
            self.failures += 1
            return self.prior
        found = None
        if self.prior is not None and self.frames % self.search_every != 0:
            n, d = self.prior.normal, self.prior.offset
            inl = np.abs(pts @ n - d) < self.thr
            if inl.sum() >= 0.9 * self.prior_inliers * m and inl.sum() >= 3:
                found = self._refine(pts[inl])
        if found is None:
            found = self._search(pts)
            if found is None:
                self.failures += 1
                return self.prior
            for _ in range(2):
                n, d = found
                inl = np.abs(pts @ n - d) < self.thr
                if inl.sum() < 3:
                    break
                found = self._refine(pts[inl])
        n, d = found
        if n @ camera_pos - d < 0:
            n, d = -n, -d
        p = self.prior
        if p is not None and np.linalg.norm(n - p.normal) <= self.jump_angle and abs(d - p.offset) <= self.jump_offset:
            a = self.smoothing
            n = (1 - a) * p.normal + a * n
            nn = np.linalg.norm(n)
            n, d = n / nn, ((1 - a) * p.offset + a * d) / nn
        elif p is not None:
            self.restarts += 1
        self.prior = Plane(n, d)
        return self.prior
