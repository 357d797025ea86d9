"""The plant: one MjData per batch row, reached from compiled code by addresses.

``Plant(models)`` holds the rows' MjModel (the same one, or each row's own: other masses, or a
faulty actuator's gain) and one MjData each, and :data:`ROW` records of the addresses of each
row's model, data and fields (qpos, qvel, ctrl, qfrc_applied, mocap_pos, actuator_force, the
warning counters, actuator_gainprm), which :func:`matrix` and :func:`counters` turn into borrowed arrays inside
compiled code.
:func:`step_physics` calls MuJoCo's ``mj_step`` through its C address.

MuJoCo reports trouble two ways. A warning (a huge acceleration makes it reset the simulation, a
NaN control makes it zero every control) only counts up ``MjData.warning``, which the loop reads
after every control step. An error (out of arena memory) unwinds through the caller, which
compiled code cannot catch: so a model that may raise mid-run (``safe``: contacts on) is stepped
by :meth:`Plant.step_safely`, through the Python bindings, one row at a time.
"""

from __future__ import annotations

import ctypes
import glob
import os

import mujoco
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from ..core.jit import DISABLED, jit, matrix_at
from ..core.records import record_type, records

# addresses of one row's model, data and fields
ROW = record_type({name: "i8" for name in ("mj_model", "mj_data", "qpos", "qvel", "ctrl", "qfrc_applied", "mocap_pos",
                                           "actuator_force", "warning", "actuator_gainprm")})
GAINPRM_WIDTH = mujoco.mjNGAIN  # actuator_gainprm columns


def _libmujoco():
    """MuJoCo's shared library, the one the Python bindings loaded."""
    folder = os.path.dirname(mujoco.__file__)
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        found = sorted(glob.glob(os.path.join(folder, pattern)))
        if found:
            return ctypes.CDLL(found[0])
    raise ImportError(f"MuJoCo's shared library was not found beside the Python bindings in {folder}")


MJ_STEP = ctypes.cast(_libmujoco().mj_step, ctypes.c_void_p).value


@intrinsic
def _call(typingctx, function, model, data):
    """function(model, data) for the address of a MuJoCo function of that signature (mj_step)."""
    def codegen(context, builder, signature, args):
        void_p = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [void_p, void_p])
        builder.call(builder.inttoptr(args[0], fnty.as_pointer()),
                     [builder.inttoptr(args[1], void_p), builder.inttoptr(args[2], void_p)])
        return context.get_dummy_value()
    return types.void(types.int64, types.int64, types.int64), codegen


if DISABLED:  # plain Python (NUMBA_DISABLE_JIT=1): the same views and calls through ctypes
    def matrix(address, rows, cols):
        return np.ctypeslib.as_array(ctypes.cast(int(address), ctypes.POINTER(ctypes.c_double)), (rows, cols))

    def counters(address, rows, cols):
        return np.ctypeslib.as_array(ctypes.cast(int(address), ctypes.POINTER(ctypes.c_int32)), (rows, cols))

    def step_physics(row, function):
        ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(int(function))(int(row.mj_model), int(row.mj_data))
else:
    matrix = matrix_at(np.float64)  # (address, rows, cols): the float64 array there
    counters = matrix_at(np.int32)  # (address, rows, cols): MjData.warning's int32 (lastinfo, number) rows

    @jit
    def step_physics(row, function):
        """One call of ``function`` (mj_step's address) on a ROW's model and data."""
        _call(function, row.mj_model, row.mj_data)


class Plant:
    """B simulations of a scenario's model: one MjData per row, on ``models`` (one MjModel, or one per row)."""

    def __init__(self, models, batch: int, safe: bool = False):
        self.models = list(models) if isinstance(models, (list, tuple)) else [models] * batch
        if len(self.models) != batch:
            raise ValueError(f"plant: expected {batch} models, got {len(self.models)}")
        self.B = batch
        self.safe = bool(safe)
        self.datas = [mujoco.MjData(m) for m in self.models]
        self.rows = records(ROW, batch)
        for b in range(batch):
            self._address(b)
        stat = self.datas[0].warning
        self.nwarning = len(stat.number)
        if stat.lastinfo.strides != (8,) or stat.number.ctypes.data - stat.lastinfo.ctypes.data != 4:
            raise RuntimeError("MjData.warning is not the {int lastinfo; int number} array the loop reads")
        self.mj_step = MJ_STEP

    def _address(self, b: int) -> None:
        m, d = self.models[b], self.datas[b]
        self.rows[b] = (m._address, d._address, *(getattr(d, f).ctypes.data for f in ROW.names[2:8]),
                        d.warning.lastinfo.ctypes.data, m.actuator_gainprm.ctypes.data)

    def replace(self, ids, models) -> None:
        """Rows ids on models of their own from now on (each a new MjData, to be reset before it steps)."""
        for b, m in zip(ids, models):
            self.models[int(b)] = m
            self.datas[int(b)] = mujoco.MjData(m)
            self._address(int(b))

    @classmethod
    def own_models(cls, models, batch: int, safe: bool = False) -> "Plant":
        """A plant whose rows each have a copy of their model (so that per-row model numbers can change)."""
        base = list(models) if isinstance(models, (list, tuple)) else [models] * batch
        import copy
        return cls([copy.copy(m) for m in base], batch, safe)

    def reset(self, ids=None, qpos=None) -> list[tuple[int, str]]:
        """Rows ids (default all) to the keyframe (and ``qpos`` (len(ids), nq) instead of its positions),
        forward; returns (row, message) for each row MuJoCo raised an error in."""
        failed = []
        for j, b in enumerate(range(self.B) if ids is None else ids):
            m, d = self.models[b], self.datas[b]
            try:
                mujoco.mj_resetDataKeyframe(m, d, 0)
                if qpos is not None:
                    d.qpos[:] = qpos[j]
                mujoco.mj_forward(m, d)
            except mujoco.FatalError as err:
                failed.append((int(b), str(err)))
        return failed

    def warning_counts(self) -> np.ndarray:
        """(B, W) MuJoCo warning counters of each row since its reset, in mujoco.mjtWarning order."""
        return np.stack([d.warning.number for d in self.datas]).astype(np.int64)

    def step_safely(self, ids, steps: int = 1) -> list[tuple[int, str]]:
        """mj_step ``steps`` times on rows ids through the bindings, which turn a MuJoCo error into an
        exception; returns (row, message) for each row that raised (its state is as MuJoCo left it)."""
        failed = []
        for b in ids:
            try:
                for _ in range(steps):
                    mujoco.mj_step(self.models[b], self.datas[b])
            except mujoco.FatalError as err:
                failed.append((int(b), str(err)))
        return failed
