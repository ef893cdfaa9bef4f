"""Benchmark behind docs/decisions.md #104: would a lockstep batch of campaign members
(members advanced together, innermost, so that the compiler vectorises across them) make
the flight's right-hand side cheaper?

It times the right-hand side's engine loop, the gimbal cosines and sines and the bent
thrust's force and moment of every engine (Eq. engineForce, Eq. ContForces; Falcon 9's
records), per member: as the flight computes it (:func:`flexlv.core.dynamics.
gimbal_cos_sin_into` then :func:`flexlv.core.dynamics.propulsion_loads`, one member at a
time) against the same operations written with the members innermost, for 4 and 8
members (AVX2 holds 4 doubles). numba without fastmath: the same floating-point
operations either way. CPU time, median of 5 after a compile call.

Run: ``python benchmarks/bench_lockstep.py``; prints one JSON object.
"""

from __future__ import annotations

import json
import os
import time

import numpy as np
from numba import njit

from flexlv.core.dynamics import gimbal_cos_sin_into, propulsion_loads
from flexlv.model.prepared import prepare_vehicle

#: Passes over the engine loop per timing.
REPS = 20_000


@njit(cache=False)
def scalar_members(ang, off, xi, reps, cl, sl, rad, gst, phi, sig, sched):  # noqa: ANN001, ANN201
    """The flight's code, one member after the other."""
    L = ang.shape[0]
    n = ang.shape[1]
    gc = np.empty(n)
    gs = np.empty(n)
    a = np.empty(n)
    acc = 0.0
    for r in range(reps):
        for m in range(L):
            for j in range(n):
                a[j] = ang[m, j] + r * 1e-12
            gimbal_cos_sin_into(a, off, gc, gs)
            F, M, U = propulsion_loads(gc, gs, xi[m], 9.0e5, 30.0, cl, sl, rad, gst, phi, sig,
                                       0, 0.3, 10.0, 0, sched)
            acc += F[0] + M[1] + U[2]
    return acc


@njit(cache=False, fastmath=False)
def lane_members(angT, off, xiT, reps, cl, sl, rad, gst, phi, sig):  # noqa: ANN001, ANN201
    """The same operations with the members innermost (lockstep): ``angT`` (2 n_eng, L)
    and ``xiT`` (n_modes, L)."""
    n, L = angT.shape
    nf = xiT.shape[0]
    gc = np.empty((n, L))
    gs = np.empty((n, L))
    acc_t = np.zeros((5, L))  # bending: th_y, th_z, dx, dy, dz
    trig = np.empty((4, L))  # cz, sz, cy, sy
    sums = np.zeros((9, L))  # F, M, U
    acc = 0.0
    i0, w = 0, 0.3
    for r in range(reps):
        for j in range(n):
            for m in range(L):
                x = angT[j, m] + off[j] + r * 1e-12
                z = x * x
                gs[j, m] = x + x * z * (-1.0 / 6.0 + z * (1.0 / 120.0 + z * (
                    -1.0 / 5040.0 + z * (1.0 / 362880.0 + z * (-1.0 / 39916800.0)))))
                gc[j, m] = 1.0 + z * (-0.5 + z * (1.0 / 24.0 + z * (-1.0 / 720.0 + z * (
                    1.0 / 40320.0 + z * (-1.0 / 3628800.0 + z * (1.0 / 479001600.0))))))
        acc_t[:] = 0.0
        for k in range(nf):
            for c, (tab, comp) in enumerate(((sig, 1), (sig, 2), (phi, 0), (phi, 1),
                                             (phi, 2))):
                v = tab[i0, k, comp] + w * (tab[i0 + 1, k, comp] - tab[i0, k, comp])
                for m in range(L):
                    acc_t[c, m] += v * xiT[k, m]
        for m in range(L):
            for c, row in ((1, 0), (0, 2)):
                x = acc_t[c, m]
                z = x * x
                trig[row + 1, m] = x + x * z * (-1.0 / 6.0 + z * (1.0 / 120.0))
                trig[row, m] = 1.0 + z * (-0.5 + z * (1.0 / 24.0))
        sums[:] = 0.0
        for i in range(n // 2):
            c_l = cl[i]
            s_l = sl[i]
            rx0 = -(gst - 30.0)
            ry0 = -rad[i] * s_l
            rz0 = rad[i] * c_l
            for m in range(L):
                cm = gc[2 * i, m]
                sm = gs[2 * i, m]
                ce = gc[2 * i + 1, m]
                se = gs[2 * i + 1, m]
                fx = 9.0e5 * cm * ce
                fy = 9.0e5 * (c_l * sm * ce + s_l * se)
                fz = 9.0e5 * (s_l * sm * ce - c_l * se)
                cz, sz, cy, sy = trig[0, m], trig[1, m], trig[2, m], trig[3, m]
                ax = cy * fx + sy * fz
                hz = -sy * fx + cy * fz
                hx = cz * ax - sz * fy
                hy = sz * ax + cz * fy
                rx = rx0 + acc_t[2, m]
                ry = ry0 + acc_t[3, m]
                rz = rz0 + acc_t[4, m]
                sums[0, m] += hx
                sums[1, m] += hy
                sums[2, m] += hz
                sums[3, m] += ry * hz - rz * hy
                sums[4, m] += rz * hx - rx * hz
                sums[5, m] += rx * hy - ry * hx
                sums[6, m] += fx
                sums[7, m] += fy
                sums[8, m] += fz
        for m in range(L):
            acc += sums[0, m] + sums[4, m] + sums[8, m]
    return acc


def per_member_ns(f, members: int, *args) -> float:  # noqa: ANN001
    """Median CPU time of ``f(*args)`` per member and pass [ns] (after one compile call)."""
    f(*args)
    ts = []
    for _ in range(5):
        t = time.process_time()
        f(*args)
        ts.append(time.process_time() - t)
    return float(np.median(ts)) / (REPS * members) * 1e9


def main() -> None:
    """Time both forms and print the figures."""
    p = prepare_vehicle("falcon9").params
    ne, nf = p.engine_lambda.shape[0], int(p.n_modes)
    rng = np.random.default_rng(0)
    rec = (p.engine_cos_lambda, p.engine_sin_lambda, p.engine_radius, p.gimbal_station,
           p.phi_nozzle, p.sigma_nozzle)
    out = {"benchmark": "lockstep engine loop", "load_before": os.getloadavg()[0]}
    for members in (4, 8):
        ang = rng.normal(0.0, 0.01, (members, 2 * ne))
        xi = rng.normal(0.0, 1e-3, (members, nf))
        scalar = per_member_ns(scalar_members, members, ang, p.gimbal_offset, xi, REPS, *rec,
                               p.engine_schedule)
        lanes = per_member_ns(lane_members, members, np.ascontiguousarray(ang.T),
                              p.gimbal_offset, np.ascontiguousarray(xi.T), REPS, *rec)
        out[f"members_{members}"] = {"one_at_a_time_ns": scalar, "lockstep_ns": lanes,
                                     "speed_up": scalar / lanes}
    out["load_after"] = os.getloadavg()[0]
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
