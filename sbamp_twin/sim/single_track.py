"""A single-track (bicycle) model with the car profile's tyres, independent of MuJoCo.

It is the twin's yardstick (``benchmarks/bench_vehicle.py``, ``tests/sim``) and the model
``sbamp-twin calibrate`` fits to logs: state (x, y, yaw, v_x, v_y, r, delta) at the CG,
static axle loads plus longitudinal load transfer, one Pacejka (or linear) curve per axle,
the drive force split equally between the axles (4WD, open differentials) from a speed
loop on v_x with the profile's acceleration and braking limits, the friction ellipse per
axle, and the first-order steering servo. Explicit Euler at ``dt`` (1 ms by default).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from sbamp_twin.sim.car_profile import GRAVITY, CarProfile

# parameter vector layout
P_M, P_IZ, P_LF, P_LR, P_H, P_MU = range(6)
P_FRONT, P_REAR, P_LONG = 6, 11, 16  # (kind, B, C, D, E) each
P_TAU_STEER, P_TAU_V, P_A_MAX, P_A_DEC, P_V_EPS = range(21, 26)
N_PARAMS = 26
CG_HEIGHT = 0.074  # m, of the MJCF car (models/roboracer.xml)


def params_from_profile(profile: CarProfile, cg_height: float = CG_HEIGHT) -> np.ndarray:
    p = np.zeros(N_PARAMS)
    lr, wheelbase = profile.lr, profile.chassis.wheelbase
    p[P_M], p[P_IZ], p[P_LF], p[P_LR] = profile.mass, profile.yaw_inertia, wheelbase - lr, lr
    p[P_H], p[P_MU] = cg_height, profile.mu
    t = profile.tyres
    p[P_FRONT:P_FRONT + 5] = t.front.as_array()
    p[P_REAR:P_REAR + 5] = t.rear.as_array()
    p[P_LONG:P_LONG + 5] = t.longitudinal.as_array()
    p[P_TAU_STEER] = profile.steering.time_constant
    p[P_TAU_V] = profile.drivetrain.speed_time_constant
    p[P_A_MAX], p[P_A_DEC] = profile.drivetrain.max_accel, profile.drivetrain.max_decel
    p[P_V_EPS] = 0.5
    return p


@nb.njit(cache=True)
def _curve(p: np.ndarray, at: int, s: float) -> float:
    b, c, d, e = p[at + 1], p[at + 2], p[at + 3], p[at + 4]
    if p[at] != 0.0:
        return min(max(b * s, -1.0), 1.0)
    bs = b * s
    return d * math.sin(c * math.atan(bs - e * (bs - math.atan(bs))))


@nb.njit(cache=True)
def simulate(p: np.ndarray, v_ref: np.ndarray, delta_ref: np.ndarray, dt: float,
             state0: np.ndarray) -> np.ndarray:
    """States (N + 1, 7) = (x, y, yaw, v_x, v_y, r, delta) under set points (N,) each."""
    n = v_ref.shape[0]
    out = np.empty((n + 1, 7))
    out[0] = state0
    x, y, yaw, vx, vy, r, delta = state0
    m, iz, lf, lr, h, mu = p[P_M], p[P_IZ], p[P_LF], p[P_LR], p[P_H], p[P_MU]
    wb = lf + lr
    tau = p[P_TAU_STEER]
    blend = 1.0 if tau <= 0.0 else -math.expm1(-dt / tau)
    peak_x = p[P_LONG + 3] if p[P_LONG] == 0.0 else 1.0
    ax = 0.0
    for k in range(n):
        delta += blend * (delta_ref[k] - delta)
        fz_f = m * (GRAVITY * lr - ax * h) / wb
        fz_r = m * (GRAVITY * lf + ax * h) / wb
        # drive: speed loop on v_x, the force limited by the motor and by the tyres
        force = m * (v_ref[k] - vx) / p[P_TAU_V]
        limit = m * (p[P_A_MAX] if force * vx >= 0.0 else p[P_A_DEC])
        force = min(max(force, -limit), limit)
        fx_f = min(max(0.5 * force, -mu * peak_x * fz_f), mu * peak_x * fz_f)
        fx_r = min(max(0.5 * force, -mu * peak_x * fz_r), mu * peak_x * fz_r)
        den = max(abs(vx), p[P_V_EPS])
        c, s = math.cos(delta), math.sin(delta)
        # front slip angle in the wheel frame, rear at the rear axle
        ufx, ufy = vx, vy + lf * r
        alpha_f = math.atan2(-(-s * ufx + c * ufy), max(abs(c * ufx + s * ufy), p[P_V_EPS]))
        alpha_r = math.atan2(-(vy - lr * r), den)
        ell_f = 1.0 - (fx_f / (mu * peak_x * fz_f)) ** 2 if fz_f > 0.0 else 0.0
        ell_r = 1.0 - (fx_r / (mu * peak_x * fz_r)) ** 2 if fz_r > 0.0 else 0.0
        fy_f = mu * fz_f * _curve(p, P_FRONT, alpha_f) * math.sqrt(max(ell_f, 0.0))
        fy_r = mu * fz_r * _curve(p, P_REAR, alpha_r) * math.sqrt(max(ell_r, 0.0))
        fx_body = fx_f * c - fy_f * s + fx_r
        fy_body = fx_f * s + fy_f * c + fy_r
        ax = fx_body / m
        dvx = ax + r * vy
        dvy = fy_body / m - r * vx
        dr = (lf * (fx_f * s + fy_f * c) - lr * fy_r) / iz
        x += dt * (vx * math.cos(yaw) - vy * math.sin(yaw))
        y += dt * (vx * math.sin(yaw) + vy * math.cos(yaw))
        yaw += dt * r
        vx += dt * dvx
        vy += dt * dvy
        r += dt * dr
        out[k + 1, 0], out[k + 1, 1], out[k + 1, 2] = x, y, yaw
        out[k + 1, 3], out[k + 1, 4], out[k + 1, 5], out[k + 1, 6] = vx, vy, r, delta
    return out


def steady_state(p: np.ndarray, speed: float, delta: float, seconds: float = 6.0,
                 dt: float = 0.001) -> tuple[np.ndarray, bool]:
    """Final state of a run at constant set points, and whether it settled (yaw rate and
    speed change < 0.5% over the last second)."""
    n = round(seconds / dt)
    out = simulate(p, np.full(n, speed), np.full(n, delta), dt, np.zeros(7))
    last, before = out[-1], out[-1 - round(1.0 / dt)]
    settled = bool(abs(last[5] - before[5]) <= 0.005 * max(abs(last[5]), 1e-3)
                   and abs(last[3] - before[3]) <= 0.005 * max(abs(last[3]), 1e-3)
                   and abs(last[3] - speed) <= 0.05 * speed)
    return last, settled
