"""MuJoCo's C functions called from compiled kernels, so a twin pass is one Python call.

Why: a twin pass is four MuJoCo calls with a dozen small steps around them (payload masses,
joint angles, compliance, bending); from Python each step is a call of its own, which cost a
small cell more than MuJoCo's work. The Python bindings expose the address of every MjModel
and MjData (`_address`), and the libmujoco they loaded exports the functions: a kernel given
both calls the same code on the same structs as the bindings do, so the bits are the same
(tests/cells/test_twin_pass.py checks it).

The function addresses are arguments, not constants baked into the kernel, so the kernels
stay in numba's on-disk cache. Only the copy of the library the bindings loaded is used, and
only if it reports the bindings' version; otherwise FUNCTIONS is None and the twin takes its
Python path.

Errors: the bindings turn a MuJoCo error into a Python exception only around their own calls;
from compiled code, MuJoCo's default handler would print it and end the process. These three
functions fail only on a broken model or an arena too small for it, which depend on the
model, not on the angles, so each twin makes its first pass through the bindings (an error
there is an exception) and hands later passes of that model to the kernel.
"""

from __future__ import annotations

import ctypes
import os

import mujoco
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

KINEMATICS, COM_POS, RNE = 0, 1, 2  # rows of FUNCTIONS
_NAMES = ("mj_kinematics", "mj_comPos", "mj_rne")


@intrinsic
def call_model_data(typingctx, fn, model, data):
    """fn(model, data) for a C function void(const mjModel*, mjData*) at address fn."""

    def codegen(context, builder, signature, args):
        f, m, d = args
        ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [ptr, ptr])
        target = builder.inttoptr(f, fnty.as_pointer())
        builder.call(target, [builder.inttoptr(m, ptr), builder.inttoptr(d, ptr)])
        return context.get_dummy_value()

    return types.void(fn, model, data), codegen


@intrinsic
def call_rne(typingctx, fn, model, data, flg_acc, result):
    """mj_rne(model, data, flg_acc, result) at address fn; result is a double* address."""

    def codegen(context, builder, signature, args):
        f, m, d, flag, res = args
        ptr = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [ptr, ptr, i32, ir.DoubleType().as_pointer()])
        target = builder.inttoptr(f, fnty.as_pointer())
        out = builder.inttoptr(res, ir.DoubleType().as_pointer())
        builder.call(target, [builder.inttoptr(m, ptr), builder.inttoptr(d, ptr),
                              builder.trunc(flag, i32), out])  # fmt: skip
        return context.get_dummy_value()

    return types.void(fn, model, data, flg_acc, result), codegen


def _library() -> ctypes.CDLL | None:
    """The libmujoco the bindings loaded, never a second copy (RTLD_NOLOAD), if it reports
    their version."""
    names = (f"libmujoco.so.{mujoco.__version__}", f"libmujoco.{mujoco.__version__}.dylib")
    for name in names:
        try:
            lib = ctypes.CDLL(name, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
            version = lib.mj_versionString
        except (OSError, AttributeError):
            continue
        version.restype = ctypes.c_char_p
        if version().decode() == mujoco.mj_versionString():
            return lib
    return None


def _functions() -> np.ndarray | None:
    lib = _library()
    if lib is None:
        return None
    try:
        found = [ctypes.cast(getattr(lib, n), ctypes.c_void_p).value for n in _NAMES]
    except AttributeError:
        return None
    if any(not a for a in found):
        return None
    return np.array(found, dtype=np.int64)


FUNCTIONS: np.ndarray | None = _functions()  # (3,) addresses: KINEMATICS, COM_POS, RNE
