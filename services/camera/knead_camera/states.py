"""The recent `robot/state` samples: the EE sphere's pose at a frame's time (to remove its
points) and the scene clock (to give the frame its scene time).

The 1 kHz stream is drained often (between frames, while waiting for the next), into a ring
of the last `capacity` samples, so the drain at a frame's arrival finds only a few pending
and the search for the sample nearest the frame's exposure is a binary search."""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class State:
    stamp_ns: int
    scene_time_ns: int
    position: tuple
    seq: int
    recv_ns: int


class StateHistory:
    def __init__(self, subscriber, capacity=2048):
        self.sub = subscriber
        self.cap = capacity
        self.stamp = np.zeros(capacity, np.int64)
        self.scene = np.zeros(capacity, np.int64)
        self.pos = np.zeros((capacity, 3))
        self.seq = np.zeros(capacity, np.int64)
        self.recv = np.zeros(capacity, np.int64)
        self.n = 0  # samples ever stored
        self.rejected = 0

    def drain(self, limit=4096):
        """Stores every pending sample; returns how many."""
        if self.sub is None:
            return 0
        got = 0
        while got < limit:
            r = self.sub.receive()
            if r is None:
                break
            sample, s, recv = r
            p = s.ee_position
            x, y, z = p[0], p[1], p[2]
            if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
                self.rejected += 1  # Block::validate's rule: a non-finite pose is not used
                sample.delete()
                continue
            i = self.n % self.cap
            h = s.header
            self.stamp[i] = h.stamp_ns
            self.scene[i] = h.scene_time_ns
            self.pos[i] = (x, y, z)
            self.seq[i] = h.seq
            self.recv[i] = recv
            sample.delete()
            self.n += 1
            got += 1
        return got

    def _state(self, i):
        return State(int(self.stamp[i]), int(self.scene[i]), tuple(self.pos[i]), int(self.seq[i]), int(self.recv[i]))

    def latest(self):
        return None if self.n == 0 else self._state((self.n - 1) % self.cap)

    def _nearest(self, key, t):
        if self.n == 0:
            return None
        m = min(self.n, self.cap)
        start = self.n - m
        order = (np.arange(start, self.n)) % self.cap  # oldest → newest
        keys = key[order]
        j = int(np.searchsorted(keys, t))
        cand = [k for k in (j - 1, j) if 0 <= k < m]
        best = min(cand, key=lambda k: abs(int(keys[k]) - t))
        return self._state(order[best])

    def nearest(self, mono_ns):
        """The sample published nearest CLOCK_MONOTONIC `mono_ns`."""
        return self._nearest(self.stamp, mono_ns)

    def nearest_scene(self, scene_ns):
        """The sample whose scene time is nearest `scene_ns` (the sim source)."""
        return self._nearest(self.scene, scene_ns)
