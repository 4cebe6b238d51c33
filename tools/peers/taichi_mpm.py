"""The same MLS-MPM dough as knead's shared/mpm, on taichi's CPU backend: the speed peer of
`knead bench mpm --vs taichi`.

Same particles (a lattice at Δx / particles-per-cell-axis), same grid box, same Δt, same
material (fixed-corotated, von Mises return in Hencky strain), gravity, a table plane with
Coulomb friction and a sphere collider, f64 throughout. The sphere is static (the EE held), or
with `press` in the configuration it follows the scene's script through an impedance drive,
two-way coupled: the momentum the grid loses to the sphere at contact nodes pushes the sphere
back (the EE's mass), as knead's sim couples it. Prints one JSON object: particles, threads,
particle_steps_per_s, realtime_factor (of the 1 ms robot period).

usage: python taichi_mpm.py '{"dx": 0.0075, "ppc": 2, "size": [0.06, 0.06, 0.04], ...}'
       python taichi_mpm.py - < config.json
"""

import json
import sys
import time

import numpy as np
import taichi as ti


def main():
    cfg = json.loads(sys.stdin.read() if sys.argv[1] == "-" else sys.argv[1])
    threads = int(cfg.get("threads", 2))
    ti.init(arch=ti.cpu, default_fp=ti.f64, cpu_max_num_threads=threads, log_level=ti.ERROR)
    dx = cfg["dx"]
    ppc = cfg["ppc"]
    size = cfg["size"]
    lo = cfg["min_corner"]
    substeps_per_tick = cfg["substeps_per_tick"]
    dt = 1e-3 / substeps_per_tick
    E, nu, sigma_y, rho = cfg["E"], cfg["nu"], cfg["yield_stress"], cfg["density"]
    mu, lam = E / (2 * (1 + nu)), E * nu / ((1 + nu) * (1 - 2 * nu))
    tau_y = (2.0 / 3.0) ** 0.5 * sigma_y
    friction = cfg["table_friction"]
    sphere_c = cfg["sphere_center"]
    sphere_r = cfg["sphere_radius"]
    ticks = int(cfg["ticks"])

    h = dx / ppc
    counts = [max(1, round(size[i] / h)) for i in range(3)]
    hs = [size[i] / counts[i] for i in range(3)]
    pts = np.array(
        [[lo[0] + (i + 0.5) * hs[0], lo[1] + (j + 0.5) * hs[1], lo[2] + (k + 0.5) * hs[2]]
         for i in range(counts[0]) for j in range(counts[1]) for k in range(counts[2])])
    n = len(pts)
    p_vol = hs[0] * hs[1] * hs[2]
    p_mass = rho * p_vol
    # The grid box: the particles' stencils plus 3 nodes of margin, as knead sizes it.
    base_lo = np.floor(pts / dx - 0.5).astype(int).min(axis=0) - 3
    base_hi = np.floor(pts / dx - 0.5).astype(int).max(axis=0) + 2 + 3
    dims = tuple(int(v) for v in (base_hi - base_lo + 1))
    origin = ti.Vector([int(v) for v in base_lo])

    x = ti.Vector.field(3, float, n)
    v = ti.Vector.field(3, float, n)
    C = ti.Matrix.field(3, 3, float, n)
    F = ti.Matrix.field(3, 3, float, n)
    grid_v = ti.Vector.field(3, float, dims)
    grid_m = ti.field(float, dims)
    x.from_numpy(pts)
    F.from_numpy(np.tile(np.eye(3), (n, 1, 1)))
    inv_dx = 1.0 / dx
    g = ti.Vector(cfg["gravity"])
    press = cfg.get("press")
    sp_x = ti.Vector.field(3, float, ())
    sp_v = ti.Vector.field(3, float, ())
    impulse = ti.Vector.field(3, float, ())
    sp_x[None] = sphere_c
    target_x = ti.Vector.field(3, float, ())
    target_v = ti.Vector.field(3, float, ())
    k_drive = press["stiffness"] if press else 0.0
    d_drive = press["damping"] if press else 0.0
    m_ee = press["mass"] if press else 1.0
    moving = 1 if press else 0

    @ti.kernel
    def substep():
        for I in ti.grouped(grid_m):
            grid_v[I] = ti.Vector.zero(float, 3)
            grid_m[I] = 0.0
        for p in x:
            s = x[p] * inv_dx
            base = ti.floor(s - 0.5, int)
            fx = s - base
            w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1) ** 2, 0.5 * (fx - 0.5) ** 2]
            U, sig, V = ti.svd(F[p])
            eps = ti.Vector([ti.log(ti.max(sig[i, i], 1e-3)) for i in ti.static(range(3))])
            dev = eps - eps.sum() / 3.0
            norm = dev.norm()
            dgamma = norm - tau_y / (2 * mu)
            if dgamma > 0 and norm > 0:
                eps -= dgamma / norm * dev
                for i in ti.static(range(3)):
                    sig[i, i] = ti.exp(eps[i])
                F[p] = U @ sig @ V.transpose()
            J = sig[0, 0] * sig[1, 1] * sig[2, 2]
            R = U @ V.transpose()
            stress = 2 * mu * (F[p] - R) @ F[p].transpose() + ti.Matrix.identity(float, 3) * lam * J * (J - 1)
            stress = (-dt * p_vol * 4 * inv_dx * inv_dx) * stress
            affine = stress + p_mass * C[p]
            for o in ti.static(ti.grouped(ti.ndrange(3, 3, 3))):
                dpos = (o - fx) * dx
                weight = w[o[0]][0] * w[o[1]][1] * w[o[2]][2]
                idx = base + o - origin
                grid_v[idx] += weight * (p_mass * v[p] + affine @ dpos)
                grid_m[idx] += weight * p_mass
        for I in ti.grouped(grid_m):
            m = grid_m[I]
            if m > 0:
                vel = grid_v[I] / m + dt * g
                pos = (I + origin) * dx
                d = pos - sp_x[None]
                dist = d.norm()
                if dist < sphere_r:
                    nrm = d / ti.max(dist, 1e-12)
                    rel = vel - sp_v[None]
                    vn = rel.dot(nrm)
                    if vn < 0:
                        t = rel - vn * nrm
                        vt = t.norm()
                        keep = 0.0
                        if vt > 0:
                            keep = ti.max(0.0, 1 - friction * (-vn) / vt)
                        new_vel = sp_v[None] + t * keep
                        impulse[None] += m * (vel - new_vel)
                        vel = new_vel
                if pos[2] <= 0.0 and vel[2] < 0:
                    vt = ti.sqrt(vel[0] ** 2 + vel[1] ** 2)
                    keep = 0.0
                    if vt > 0:
                        keep = ti.max(0.0, 1 - friction * (-vel[2]) / vt)
                    vel = ti.Vector([vel[0] * keep, vel[1] * keep, 0.0])
                grid_v[I] = vel
        for p in x:
            s = x[p] * inv_dx
            base = ti.floor(s - 0.5, int)
            fx = s - base
            w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1) ** 2, 0.5 * (fx - 0.5) ** 2]
            new_v = ti.Vector.zero(float, 3)
            new_C = ti.Matrix.zero(float, 3, 3)
            for o in ti.static(ti.grouped(ti.ndrange(3, 3, 3))):
                dpos = o - fx
                weight = w[o[0]][0] * w[o[1]][1] * w[o[2]][2]
                gv = grid_v[base + o - origin]
                new_v += weight * gv
                new_C += 4 * inv_dx * weight * gv.outer_product(dpos)
            v[p] = new_v
            C[p] = new_C
            x[p] += dt * new_v
            F[p] = (ti.Matrix.identity(float, 3) + dt * new_C) @ F[p]

    @ti.kernel
    def move_sphere():
        # The impedance drive toward the script's target and the contact impulse of this
        # substep, on the EE's mass; a held sphere stays put.
        if moving == 1:
            f = k_drive * (target_x[None] - sp_x[None]) + d_drive * (target_v[None] - sp_v[None])
            sp_v[None] += dt * f / m_ee + impulse[None] / m_ee
            sp_x[None] += dt * sp_v[None]
        impulse[None] = ti.Vector.zero(float, 3)

    def tick(k):
        if press:
            target_x[None] = press["targets"][k]
            target_v[None] = press["velocities"][k]
        for _ in range(substeps_per_tick):
            substep()
            if press:
                move_sphere()

    # Compile and warm up with the sphere held where it starts (targets at its start).
    target_x[None] = sphere_c
    for _ in range(20):
        substep()
        if press:
            move_sphere()
    sp_x[None] = sphere_c
    sp_v[None] = [0.0, 0.0, 0.0]
    ti.sync()
    if press:
        ticks = len(press["targets"])
    steps = ticks * substeps_per_tick
    start = time.perf_counter()
    for k in range(ticks):
        tick(k)
    ti.sync()
    wall = time.perf_counter() - start
    print(json.dumps({
        "particles": n,
        "threads": threads,
        "particle_steps_per_s": n * steps / wall,
        "realtime_factor": ticks * 1e-3 / wall,
        "grid_nodes": int(np.prod(dims)),
        "substeps_per_tick": substeps_per_tick,
        "press": bool(press),
        "sphere_end": [float(v) for v in sp_x[None]],
    }))


if __name__ == "__main__":
    main()
