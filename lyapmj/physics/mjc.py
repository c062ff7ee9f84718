"""MuJoCo's C functions, called from compiled code.

The loop runs compiled: numba calls MuJoCo's own mj_step (the C function of
the library the Python bindings loaded, by its symbol), so a step of the
closed loop costs the physics, the controller and a few array copies, with
no Python in between. Pointers travel as integers (the addresses the
bindings give)."""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import llvmlite.binding as _llvm
import mujoco
from numba import carray, njit, types
from numba.extending import intrinsic

DISTMAX = 100.0       # distances are capped here; far larger than any scene


def _mujoco_library():
    here = Path(mujoco.__file__).parent
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll"):
        found = sorted(here.glob(pattern))
        if found:
            return ctypes.CDLL(str(found[-1]))
    raise ImportError(f"the MuJoCo library is not beside {mujoco.__file__}")


_LIB = _mujoco_library()
for _name in ("mj_step", "mj_step1", "mj_step2", "mj_mulM", "mj_kinematics", "mj_geomDistance"):
    _llvm.add_symbol(_name, ctypes.cast(getattr(_LIB, _name), ctypes.c_void_p).value)
# pointers travel as integers (the addresses the bindings give)
_mj_step = types.ExternalFunction("mj_step", types.void(types.intp, types.intp))
_mj_step1 = types.ExternalFunction("mj_step1", types.void(types.intp, types.intp))
_mj_step2 = types.ExternalFunction("mj_step2", types.void(types.intp, types.intp))
# mj_mulM(m, d, res, vec): res = M vec (the joint-space inertia, armature in it)
_mj_mulM = types.ExternalFunction("mj_mulM", types.void(types.intp, types.intp, types.intp, types.intp))
_mj_kinematics = types.ExternalFunction("mj_kinematics", types.void(types.intp, types.intp))
_mj_geomDistance = types.ExternalFunction(
    "mj_geomDistance", types.float64(types.intp, types.intp, types.int32, types.int32, types.float64, types.intp))



@intrinsic
def _call_at(typingctx, fnaddr, t):
    """Call the C function ``int64 f(double)`` at an address (an integer)
    with t: a law in Python behind a ctypes callback (lyapmj.physics.loop)."""
    from llvmlite import ir

    def codegen(context, builder, sig, args):
        fn = builder.inttoptr(args[0], ir.FunctionType(ir.IntType(64), [ir.DoubleType()]).as_pointer())
        return builder.call(fn, [args[1]])
    return types.int64(types.intp, types.float64), codegen


@intrinsic
def _f64_at(typingctx, addr):
    """The float64 array MuJoCo keeps at an address (an integer)."""
    def codegen(context, builder, sig, args):
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.float64)))
    return types.CPointer(types.float64)(types.intp), codegen


@intrinsic
def _i64_at(typingctx, addr):
    def codegen(context, builder, sig, args):
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.int64)))
    return types.CPointer(types.int64)(types.intp), codegen


@njit(cache=True, error_model="numpy")
def _equality(daddr, offsets, rows):
    """(largest |violation|, norm of the force) of the first ``rows`` constraint rows."""
    pos = carray(_f64_at(carray(_i64_at(daddr + offsets[0]), 1)[0]), rows)
    frc = carray(_f64_at(carray(_i64_at(daddr + offsets[1]), 1)[0]), rows)
    viol, f2 = 0.0, 0.0
    for i in range(rows):
        viol = max(viol, abs(pos[i]))
        f2 += frc[i] * frc[i]
    return viol, math.sqrt(f2)


