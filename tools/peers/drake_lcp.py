"""Peer for `knead bench lcp --vs drake`: Drake's MobyLcpSolver on the same LCPs.

usage: drake_lcp.py REPEATS FILE.dat [FILE.dat ...]
Each .dat is the Siconos format knead writes (n; 0; n; n; n n; M column-major; q).
Times the solve alone (MathematicalProgram built once per problem) and prints one JSON
object: name -> {n, median_us, p99_us, residual, success, solves, z} (z: Drake's solution,
which knead re-measures with its own residual so both solvers are judged by one function)."""

import json
import os
import sys
import time

import numpy as np
from pydrake.solvers import MathematicalProgram, MobyLcpSolver


def read_dat(path):
    tokens = open(path).read().split()
    n = int(tokens[0])
    values = [float(t) for t in tokens[6:6 + n * n + n]]
    m = np.array(values[:n * n]).reshape((n, n)).T  # column-major on disk
    q = np.array(values[n * n:n * n + n])
    return m, q


def residual(z, m, q):
    w = m @ z + q
    return float(np.max(np.abs(z - np.maximum(0.0, z - w))) / (1.0 + np.max(np.abs(q))))


def main():
    repeats = int(sys.argv[1])
    out = {}
    solver = MobyLcpSolver()
    for path in sys.argv[2:]:
        name = os.path.splitext(os.path.basename(path))[0]
        m, q = read_dat(path)
        n = len(q)
        prog = MathematicalProgram()
        z = prog.NewContinuousVariables(n, "z")
        prog.AddLinearComplementarityConstraint(m, q, z)
        times = []
        result = None
        start = time.monotonic()
        for k in range(repeats):
            if k >= 3 and time.monotonic() - start > 3.0:
                break
            t = time.perf_counter()
            result = solver.Solve(prog)
            times.append((time.perf_counter() - t) * 1e6)
        times.sort()
        zs = result.GetSolution(z)
        out[name] = {
            "n": n,
            "median_us": times[len(times) // 2],
            "p99_us": times[min(len(times) - 1, round(0.99 * (len(times) - 1)))],
            "residual": residual(zs, m, q),
            "success": bool(result.is_success()),
            "solves": len(times),
            "z": [float(v) for v in zs],
        }
    print(json.dumps(out))


main()
