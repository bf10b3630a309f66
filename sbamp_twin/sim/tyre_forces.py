"""Tyre and drivetrain forces of the car, one compiled call per physics step.

MuJoCo owns the rigid body and the normal loads: the tyres are frictionless contacts
(condim 1) whose normal forces a touch sensor per wheel reports. Everything tangential
comes from here, each step, before ``mj_step``:

- the first-order steering servo (bicycle angle -> Ackermann wheel angles, written as the
  steering hinges' position set points);
- the wheel spin of all four wheels as our own state, driven through a viscous centre
  coupling and open front and rear differentials by a VESC-style speed loop on motor
  torque, limited by the car's acceleration / braking torque; integrated implicitly
  (the tyre's longitudinal stiffness makes the spin of a 1e-4 kg m^2 wheel far too stiff
  for explicit 1 ms steps);
- each tyre's slip angle and slip ratio from the chassis velocity at its contact point,
  Pacejka magic-formula forces with combined slip (friction ellipse: the lateral force is
  scaled by sqrt(1 - (F_x / F_x,max)^2)), applied to ``base_link`` at the contact points
  through ``xfrc_applied`` (force and the torque about the body's centre of mass).

The layout of the float state ``f`` and the index array ``ix`` is built by ``TyreModel``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

import sbamp_twin.kernel_cache  # noqa: F401  (before the kernels: a wheel ships them compiled)

# -- float state layout ------------------------------------------------------------------
MU, RADIUS, WHEEL_INERTIA, SPEED_GAIN, TORQUE_DRIVE, TORQUE_BRAKE, V_EPS, DT = range(8)
OMEGA_REF, STEER_BLEND, DELTA_REF, DELTA_LAG, WHEELBASE, HALF_TRACK = range(8, 14)
CENTER_COUPLING = 68  # N m s / rad between the front and rear carriers
OMEGA = 14  # 4 wheel spin rates (rad/s): FL, FR, RL, RR
CURVES = 18  # 3 x (kind, B, C, D, E): front lateral, rear lateral, longitudinal
POINTS = 33  # 4 x 3 contact points in base_link
IPOS = 45  # centre of mass of base_link in base_link
OUT_FX, OUT_FY, OUT_KAPPA, OUT_ALPHA, OUT_FZ = 48, 52, 56, 60, 64  # per wheel, last step
SIZE = 69
# -- index layout ------------------------------------------------------------------------
I_FREE_Q, I_FREE_V, I_BODY, I_STEER_L, I_STEER_R, I_TOUCH = range(6)  # I_TOUCH: 4 entries
I_SIZE = 10


@nb.njit(cache=True, inline="always")
def curve(f: np.ndarray, at: int, s: float) -> tuple[float, float]:
    """Tyre curve per unit load at slip ``s``: (value, d value / d s)."""
    b, c, d, e = f[at + 1], f[at + 2], f[at + 3], f[at + 4]
    if f[at] != 0.0:  # linear, saturating
        y = b * s
        if y > 1.0:
            return 1.0, 0.0
        if y < -1.0:
            return -1.0, 0.0
        return y, b
    bs = b * s
    phi = bs - e * (bs - math.atan(bs))
    dphi = b - e * (b - b / (1.0 + bs * bs))
    a = c * math.atan(phi)
    return d * math.sin(a), d * math.cos(a) * c / (1.0 + phi * phi) * dphi


@nb.njit(cache=True)
def tyre_step(qpos: np.ndarray, qvel: np.ndarray, ctrl: np.ndarray, xfrc: np.ndarray,
              sens: np.ndarray, f: np.ndarray, ix: np.ndarray) -> None:
    """Advance steering servo and wheel spin by one step; write the tyre forces."""
    # steering: first-order lag of the (rate-limited) bicycle angle, Ackermann wheel angles
    lag = f[DELTA_LAG] + f[STEER_BLEND] * (f[DELTA_REF] - f[DELTA_LAG])
    f[DELTA_LAG] = lag
    wb, ht = f[WHEELBASE], f[HALF_TRACK]
    k = math.tan(lag)
    ctrl[0] = math.atan2(wb * k, wb - ht * k)
    ctrl[1] = math.atan2(wb * k, wb + ht * k)

    q, v = ix[I_FREE_Q], ix[I_FREE_V]
    w, x, y, z = qpos[q + 3], qpos[q + 4], qpos[q + 5], qpos[q + 6]
    r00 = 1.0 - 2.0 * (y * y + z * z)
    r01 = 2.0 * (x * y - w * z)
    r02 = 2.0 * (x * z + w * y)
    r10 = 2.0 * (x * y + w * z)
    r11 = 1.0 - 2.0 * (x * x + z * z)
    r12 = 2.0 * (y * z - w * x)
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    vwx, vwy, vwz = qvel[v], qvel[v + 1], qvel[v + 2]
    vbx = r00 * vwx + r10 * vwy + r20 * vwz  # R^T v: body-frame velocity of base_link
    vby = r01 * vwx + r11 * vwy + r21 * vwz
    wx, wy, wz = qvel[v + 3], qvel[v + 4], qvel[v + 5]  # body frame

    mu, rad, inertia, dt, veps = f[MU], f[RADIUS], f[WHEEL_INERTIA], f[DT], f[V_EPS]
    vlong = np.empty(4)
    vlat = np.empty(4)
    denom = np.empty(4)
    fz = np.empty(4)
    cs = np.empty(4)
    sn = np.empty(4)
    for i in range(4):
        p = POINTS + 3 * i
        px, py, pz = f[p], f[p + 1], f[p + 2]
        ux = vbx + wy * pz - wz * py  # v + omega x p, body frame
        uy = vby + wz * px - wx * pz
        delta = 0.0
        if i == 0:
            delta = qpos[ix[I_STEER_L]]
        elif i == 1:
            delta = qpos[ix[I_STEER_R]]
        c, s = math.cos(delta), math.sin(delta)
        cs[i], sn[i] = c, s
        vlong[i] = c * ux + s * uy
        vlat[i] = -s * ux + c * uy
        denom[i] = max(abs(vlong[i]), veps)
        load = sens[ix[I_TOUCH + i]]
        fz[i] = load if load > 0.0 else 0.0

    # wheel spin: the motor drives a centre coupling that splits its torque equally to the
    # front and rear differential carriers and resists their speed difference viscously
    # (a stand-in for the Traxxas centre drive: near-locked under wheel lock-up, no scrub
    # in tight turns); open front / rear differentials. Coordinates (cf, cr, sf, sr):
    # wheels FL, FR, RL, RR = cf + sf, cf - sf, cr + sr, cr - sr. Implicit step with the
    # tyre torques linearised in the wheel speeds.
    omega = f[OMEGA:OMEGA + 4]
    c_f = 0.5 * (omega[0] + omega[1])
    c_r = 0.5 * (omega[2] + omega[3])
    motor = 0.5 * (c_f + c_r)
    gain = f[SPEED_GAIN]
    torque = gain * (f[OMEGA_REF] - motor)
    limit = f[TORQUE_DRIVE] if torque * motor >= 0.0 else f[TORQUE_BRAKE]
    km = 0.25 * gain  # d (T / 2) / d c_x, each carrier
    if torque > limit:
        torque, km = limit, 0.0
    elif torque < -limit:
        torque, km = -limit, 0.0
    kv = f[CENTER_COUPLING]
    lon = CURVES + 10
    tau = np.empty(4)  # torque of the ground on each wheel
    kk = np.empty(4)  # and its stiffness, - d tau / d omega
    for i in range(4):
        kappa = (omega[i] * rad - vlong[i]) / denom[i]
        val, slope = curve(f, lon, kappa)
        stiff = mu * fz[i] * slope * rad / denom[i]  # d F_x / d omega
        tau[i] = -rad * mu * fz[i] * val
        kk[i] = rad * stiff if stiff > 0.0 else 0.0
    couple = kv * (c_r - c_f)  # on the front carrier; minus on the rear
    # carrier rows: (2 I + dt (k0 + k1 + km + kv)) dcf + dt (k0 - k1) dsf + dt (km - kv) dcr
    a_ff = 2.0 * inertia + dt * (kk[0] + kk[1] + km + kv)
    a_rr = 2.0 * inertia + dt * (kk[2] + kk[3] + km + kv)
    a_fr = dt * (km - kv)
    b_f = dt * (kk[0] - kk[1])  # carrier - split coupling, front
    b_r = dt * (kk[2] - kk[3])
    s_f = 2.0 * inertia + dt * (kk[0] + kk[1])  # split rows
    s_r = 2.0 * inertia + dt * (kk[2] + kk[3])
    q_f = dt * (tau[0] + tau[1] + 0.5 * torque + couple)
    q_r = dt * (tau[2] + tau[3] + 0.5 * torque - couple)
    p_f = dt * (tau[0] - tau[1])
    p_r = dt * (tau[2] - tau[3])
    # eliminate the splits, then a 2 x 2 solve for the carriers
    a11, a22 = a_ff - b_f * b_f / s_f, a_rr - b_r * b_r / s_r
    r1, r2 = q_f - b_f * p_f / s_f, q_r - b_r * p_r / s_r
    det = a11 * a22 - a_fr * a_fr
    dcf = (r1 * a22 - a_fr * r2) / det
    dcr = (a11 * r2 - a_fr * r1) / det
    dsf = (p_f - b_f * dcf) / s_f
    dsr = (p_r - b_r * dcr) / s_r
    omega[0] += dcf + dsf
    omega[1] += dcf - dsf
    omega[2] += dcr + dsr
    omega[3] += dcr - dsr

    # forces at the contact points, summed on base_link about its centre of mass
    ip = IPOS
    cx = r00 * f[ip] + r01 * f[ip + 1] + r02 * f[ip + 2]
    cy = r10 * f[ip] + r11 * f[ip + 1] + r12 * f[ip + 2]
    cz = r20 * f[ip] + r21 * f[ip + 1] + r22 * f[ip + 2]
    fsx, fsy, fsz, tx, ty, tz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for i in range(4):
        kappa = (omega[i] * rad - vlong[i]) / denom[i]
        alpha = math.atan2(-vlat[i], denom[i])
        fx0, _ = curve(f, lon, kappa)
        fy0, _ = curve(f, CURVES if i < 2 else CURVES + 5, alpha)
        peak = f[lon + 3] if f[lon] == 0.0 else 1.0
        ratio = fx0 / peak
        scale = 1.0 - ratio * ratio
        fy0 *= math.sqrt(scale) if scale > 0.0 else 0.0
        fx_w, fy_w = mu * fz[i] * fx0, mu * fz[i] * fy0
        f[OUT_FX + i], f[OUT_FY + i] = fx_w, fy_w
        f[OUT_KAPPA + i], f[OUT_ALPHA + i], f[OUT_FZ + i] = kappa, alpha, fz[i]
        bx = cs[i] * fx_w - sn[i] * fy_w  # wheel frame -> body frame
        by = sn[i] * fx_w + cs[i] * fy_w
        gx = r00 * bx + r01 * by  # body -> world
        gy = r10 * bx + r11 * by
        gz = r20 * bx + r21 * by
        p = POINTS + 3 * i
        px, py, pz = f[p], f[p + 1], f[p + 2]
        ax = r00 * px + r01 * py + r02 * pz - cx  # lever from the centre of mass, world
        ay = r10 * px + r11 * py + r12 * pz - cy
        az = r20 * px + r21 * py + r22 * pz - cz
        fsx += gx
        fsy += gy
        fsz += gz
        tx += ay * gz - az * gy
        ty += az * gx - ax * gz
        tz += ax * gy - ay * gx
    body = ix[I_BODY]
    xfrc[body, 0], xfrc[body, 1], xfrc[body, 2] = fsx, fsy, fsz
    xfrc[body, 3], xfrc[body, 4], xfrc[body, 5] = tx, ty, tz
