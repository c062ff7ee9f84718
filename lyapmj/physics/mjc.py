"""MuJoCo's C functions, called from compiled code.

The loop runs compiled: numba calls MuJoCo's own mj_step (the C function of
the library the Python bindings loaded, by its symbol), so a step of the
closed loop costs the physics, the controller and a few array copies, with
no Python in between. Pointers travel as integers (the addresses the
bindings give)."""

from __future__ import annotations

import ctypes
import functools
import math
from pathlib import Path

import llvmlite.binding as _llvm
import mujoco
import numpy as np
from mujoco.introspect import ast_nodes, structs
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


# MuJoCo's public structs as C lays them out, from the bindings' own
# description of its headers (mujoco.introspect): a compiled kernel reads a
# field of mjData as C code does, ``d->efc_force``, at the field's offset
_C_TYPES = {"mjtNum": ctypes.c_double, "mjtSize": ctypes.c_int64, "mjtBool": ctypes.c_bool,
            "mjtByte": ctypes.c_ubyte, "int": ctypes.c_int, "size_t": ctypes.c_size_t,
            "uintptr_t": ctypes.c_size_t, "uint64_t": ctypes.c_uint64, "float": ctypes.c_float}


def _ctype(t):
    if isinstance(t, ast_nodes.PointerType):
        return ctypes.c_void_p
    if isinstance(t, ast_nodes.ArrayType):
        c = _ctype(t.inner_type)
        for extent in reversed(t.extents):
            c = c * extent
        return c
    return _C_TYPES[t.name] if t.name in _C_TYPES else _struct(t.name)


@functools.cache
def _struct(name):
    return type(name, (ctypes.Structure,), {"_fields_": [(f.name, _ctype(f.type)) for f in structs.STRUCTS[name].fields]})


def field_offset(name: str, struct: str = "mjData") -> int:
    """The byte offset of a field of one of MuJoCo's public structs."""
    return getattr(_struct(struct), name).offset


def check_layout(d) -> None:
    """Every array field of an MjData that C has allocated holds, at its
    offset, the address the bindings give for it; RuntimeError naming the
    first that does not (a MuJoCo whose headers and library disagree)."""
    for f in structs.STRUCTS["mjData"].fields:
        a = getattr(d, f.name, None)
        if not isinstance(f.type, ast_nodes.PointerType) or not isinstance(a, np.ndarray) or not a.size:
            continue
        at = ctypes.c_void_p.from_address(d._address + field_offset(f.name)).value
        if at is not None and at != a.ctypes.data:      # (None: not allocated in C, a placeholder in Python)
            raise RuntimeError(f"MuJoCo's mjData.{f.name} is not at the offset its headers give")


@njit(cache=True, error_model="numpy", inline="always")
def _anchor(site, body, anchor, c, site_xpos, xpos, xmat):
    """Component c of a connect's anchor in the world: its site's position,
    or the body's frame applied to the anchor as mj_instantiateEquality
    does (R a + x, R's row summed in order)."""
    if site >= 0:
        return site_xpos[site, c]
    return (xmat[body, 3 * c] * anchor[0] + xmat[body, 3 * c + 1] * anchor[1]
            + xmat[body, 3 * c + 2] * anchor[2]) + xpos[body, c]


@njit(cache=True, error_model="numpy")
def _equality(daddr, chain, site_xpos, xpos, xmat):
    """(largest |violation|, norm of the force) of a closed chain's connect
    equalities: the violation by its definition, the two anchors' distance
    per world axis (MuJoCo's efc_pos for them), the force the constraint
    solver gave their rows (the first ``chain.rows`` rows of efc_force)."""
    viol, f2 = 0.0, 0.0
    for e in range(len(chain.body)):
        for c in range(3):
            p1 = _anchor(chain.site[e, 0], chain.body[e, 0], chain.anchor[e, 0], c, site_xpos, xpos, xmat)
            p2 = _anchor(chain.site[e, 1], chain.body[e, 1], chain.anchor[e, 1], c, site_xpos, xpos, xmat)
            viol = max(viol, abs(p1 - p2))
    frc = carray(_f64_at(carray(_i64_at(daddr + chain.force_at), 1)[0]), chain.rows)
    for i in range(chain.rows):
        f2 += frc[i] * frc[i]
    return viol, math.sqrt(f2)


