"""``World.step``'s inner loop as one compiled call: servo ramps, tyre forces, ``mj_step``
and the collision-episode count of many physics steps without returning to Python.

Python paid ~3 us per physics step around ``mj_step`` (the ramp, the wall-slot check,
the kernel dispatch of ``tyre_step``, the binding call and the contact-sensor reads). Here
the loop is compiled with numba and calls MuJoCo's C ``mj_step`` itself, through its
address in the ``libmujoco`` the bindings loaded (so the same function on the same
``mjModel``/``mjData``: results are bit-identical to calling it from Python).

The loop stops early, returning the number of steps done, when the car's base has moved
farther from the wall-slot centre than the slots cover: Python refreshes the slots
(``sim/wall_culling.py``) and calls it again for the rest. The slot check comes before the
ramp of the step, which it does not touch, so a step resumed after a refresh is the step
the Python loop made.

One difference from the bindings: a MuJoCo *error* inside ``mj_step`` (none is raised
for a valid model; the engine's warnings only set ``data.warning``) takes MuJoCo's
default handler, which prints it and exits, instead of becoming a Python exception.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import mujoco
import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.core.extending import intrinsic

import sbamp_twin.kernel_cache  # noqa: F401  (before the kernels: a wheel ships them compiled)
from sbamp_twin.sim import tyre_forces as tf
from sbamp_twin.sim.tyre_forces import tyre_step

# -- ramp state layout (float64 array) -----------------------------------------------------
V_CMD, V_REF, D_CMD, D_REF, A_LIM, B_LIM, S_LIM, RAMPING = range(8)
RAMP_SIZE = 8
# -- collision state layout (int64 array) --------------------------------------------------
COUNT, FREE, HIT, RELEASE, ALL_HITS, FLOOR_HITS, FREE_Q = range(7)
STATE_SIZE = 7
# -- wall-slot window (float64 array): centre, squared radius, whether slots are in use -----
CX, CY, R2, ON = range(4)


def _mj_step_address() -> int:
    """Address of ``mj_step`` in the MuJoCo library the bindings use (already loaded)."""
    root = Path(mujoco.__file__).parent
    libs = sorted(root.glob("libmujoco.so*")) or sorted(root.glob("libmujoco*.dylib"))
    if not libs:
        raise ImportError(f"no libmujoco shared library beside {mujoco.__file__}")
    fn = ctypes.CDLL(str(libs[0])).mj_step
    return int(ctypes.cast(fn, ctypes.c_void_p).value or 0)


MJ_STEP = _mj_step_address()


@intrinsic
def _call_md(typingctx, fn, m, d):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Call the C function ``void fn(const mjModel*, mjData*)`` at address ``fn``."""
    sig = types.void(types.uintp, types.uintp, types.uintp)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [ptr, ptr])
        callee = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(callee, [builder.inttoptr(args[1], ptr), builder.inttoptr(args[2], ptr)])
        return context.get_dummy_value()

    return sig, codegen


@nb.njit(cache=True)
def advance_ramps(ramp: np.ndarray, f: np.ndarray) -> None:  # pragma: no cover
    """One physics step of the rate-limited set points (``World.apply`` latched them)."""
    v_ref, d_ref = ramp[V_REF], ramp[D_REF]
    dv = ramp[V_CMD] - v_ref
    lim = ramp[B_LIM] if dv * v_ref < 0.0 else ramp[A_LIM]  # slowing: brakes
    v_ref = ramp[V_CMD] if abs(dv) <= lim else v_ref + math.copysign(lim, dv)
    dd = ramp[D_CMD] - d_ref
    if dd != 0.0:  # the steering set point only when it moves
        d_ref = ramp[D_CMD] if abs(dd) <= ramp[S_LIM] else d_ref + math.copysign(ramp[S_LIM], dd)
        f[tf.DELTA_REF] = d_ref
    ramp[V_REF], ramp[D_REF] = v_ref, d_ref
    ramp[RAMPING] = 1.0 if (v_ref != ramp[V_CMD] or d_ref != ramp[D_CMD]) else 0.0
    f[tf.OMEGA_REF] = v_ref / f[tf.RADIUS]


@nb.njit(cache=True)
def run_steps(fn: int, m: int, d: int, n: int, qpos: np.ndarray, qvel: np.ndarray,
              ctrl: np.ndarray, xfrc: np.ndarray, sens: np.ndarray, f: np.ndarray,
              ix: np.ndarray, ramp: np.ndarray, state: np.ndarray,
              window: np.ndarray) -> int:  # pragma: no cover
    """Up to ``n`` physics steps; returns how many were done (fewer when the wall slots
    need a refresh before the next one)."""
    q = state[FREE_Q]
    count, free, hit, release = state[COUNT], state[FREE], state[HIT], state[RELEASE]
    all_hits, floor_hits = state[ALL_HITS], state[FLOOR_HITS]
    done = n
    for k in range(n):
        if window[ON] != 0.0:
            dx, dy = qpos[q] - window[CX], qpos[q + 1] - window[CY]
            if dx * dx + dy * dy > window[R2]:
                done = k
                break
        if ramp[RAMPING] != 0.0:
            advance_ramps(ramp, f)
        tyre_step(qpos, qvel, ctrl, xfrc, sens, f, ix)
        _call_md(fn, m, d)  # type: ignore[call-arg]  # the intrinsic hides typingctx
        hit = 1 if sens[all_hits] > sens[floor_hits] else 0  # contacts beyond the floor's
        if hit:
            if free >= release:
                count += 1
            free = 0
        else:
            free += 1
    state[COUNT], state[FREE], state[HIT] = count, free, hit
    return done
