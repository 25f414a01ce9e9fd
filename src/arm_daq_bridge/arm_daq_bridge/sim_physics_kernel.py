"""Compiled motor-link coupling of the physics plant (:class:`arm_daq_bridge.sim_physics.PhysicsSim`).

With a compliant rig every 1 ms physics step needs the spring-damper-with-dead-band force
between each motor body and its absolute link angle (module docstring of
:mod:`arm_daq_bridge.sim_physics`):

    L = phi - q,  q = (T theta)_i,  e = L - clip(L, -b/2, b/2),  f = k e + c L' (while e != 0),

f acts on phi as -f and on theta as T^T f; with a dead band (b > 0) the teeth only push
(f >= 0 for e > 0, f <= 0 for e < 0). In Python, with the brake timers and the call of
``mujoco.mj_step``, that costs ~18 us per step, three times MuJoCo's step itself (the plant's
``reference`` stepping; bench/bench_daq.py section 1 prints both). Here:

* :func:`couple` is one numba call that reads ``qpos``/``qvel`` and writes ``qfrc_applied`` of
  the MjData in place (the arrays are views of MuJoCo's buffers);
* :func:`couple_and_step` runs a whole stretch of steps - the coupling, then MuJoCo's C
  ``mj_step`` on the model's and data's addresses - without returning to Python. It is the C
  function the bindings call (the library in the ``mujoco`` package, made visible to numba's
  linker by :func:`_load_mujoco`), on the same model and data. One difference: a MuJoCo *fatal*
  error, which the bindings turn into a Python exception, would abort the process here; none is
  expected for this fixed model (no contacts, constant memory). Warnings (an unstable
  simulation resets the data) are the same.

The arithmetic is exactly that of :meth:`~arm_daq_bridge.sim_physics.PhysicsSim._couple` (the
reference; tests pin the two together to round-off): the same operations in the same order, no
fast-math. Numba is a required dependency; if it cannot be imported :func:`available` is False
and the plant uses the Python coupling (same results, slower); if MuJoCo's library is not
found, :func:`native_step` is False and the plant calls ``mujoco.mj_step`` from Python after each
:func:`couple`. Compiled code is cached on disk next to this file (``cache=True``): only the
first process after a change compiles; every process still pays numba's start (~1 s CPU:
import and loading from the cache), which :class:`~arm_daq_bridge.sim_physics.PhysicsSim` does
at construction, not in the first sample.

This module knows nothing of ROS.
"""

from __future__ import annotations

import glob
import os
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
F = TypeVar("F", bound=Callable[..., Any])

try:
    import numba

    _NJIT: Callable[[F], F] | None = numba.njit(cache=True, nogil=True)  # type: ignore[assignment]
except ImportError:  # pragma: no cover - numba is in requirements.txt; see available()
    _NJIT = None


def _load_mujoco() -> Any:
    """Return numba's handle on MuJoCo's C ``mj_step(const mjModel*, mjData*)``, or None.

    The library is the one in the ``mujoco`` package (the one the bindings use: loading it again
    returns the same handle); pointers are passed as integers (``MjModel._address``).
    """
    if _NJIT is None:  # pragma: no cover - numba is in requirements.txt
        return None
    try:
        import llvmlite.binding as llvm
        import mujoco

        if not (hasattr(mujoco.MjModel, "_address") and hasattr(mujoco.MjData, "_address")):
            return None  # pragma: no cover - present since mujoco 2.3
        libs = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*"))
                      + glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco*.dylib")))
        if not libs:
            return None  # pragma: no cover - the wheels ship it
        llvm.load_library_permanently(libs[0])
        return numba.types.ExternalFunction("mj_step", numba.types.void(numba.types.intp, numba.types.intp))
    except (ImportError, OSError, RuntimeError):  # pragma: no cover - platform without the library
        return None


_MJ_STEP = _load_mujoco()


def native_step() -> bool:
    """Return whether :func:`couple_and_step` can be used (numba and MuJoCo's C library found)."""
    return _MJ_STEP is not None


def available() -> bool:
    """Return whether the compiled kernel can be used (numba imported)."""
    return _NJIT is not None


def _njit(fn: F) -> F:
    """Compile ``fn`` with numba when it is there; otherwise leave it as plain Python."""
    return _NJIT(fn) if _NJIT is not None else fn


@_njit
def couple(qpos: FloatArray, qvel: FloatArray, qfrc: FloatArray, links: IntArray, rows: IntArray,
           comp: IntArray, par: FloatArray) -> None:  # pragma: no cover - compiled
    """Write the coupling forces of one physics step into ``qfrc`` (every entry: zero elsewhere).

    ``links[0]``/``links[1]``: qpos/dof addresses of the four link hinges theta; ``rows``: the
    transmission T (q_i = sum of theta_j over ``rows[i, j] != 0``, ascending j); per compliant
    joint n: ``comp[n] = (i, motor qpos address, motor dof address)`` and
    ``par[n] = (k, c, b/2)``.
    """
    nj = links.shape[1]
    f_th = np.zeros(nj)
    for a in range(qfrc.size):
        qfrc[a] = 0.0
    for n in range(comp.shape[0]):
        i = comp[n, 0]
        q = 0.0
        qd = 0.0
        for j in range(nj):
            if rows[i, j] != 0:
                q += qpos[links[0, j]]
                qd += qvel[links[1, j]]
        stretch = qpos[comp[n, 1]] - q
        h = par[n, 2]
        if stretch > h:
            e = stretch - h
        elif stretch < -h:
            e = stretch + h
        else:
            continue
        f = par[n, 0] * e + par[n, 1] * (qvel[comp[n, 2]] - qd)
        if h > 0.0:  # with a dead band the teeth only push
            if e > 0.0:
                if f < 0.0:
                    f = 0.0
            elif f > 0.0:
                f = 0.0
        qfrc[comp[n, 2]] = -f
        for j in range(nj):
            if rows[i, j] != 0:
                f_th[j] += f
    for j in range(nj):
        qfrc[links[1, j]] += f_th[j]


@_njit
def couple_and_step(model: int, data: int, n: int, qpos: FloatArray, qvel: FloatArray, qfrc: FloatArray,
                    links: IntArray, rows: IntArray, comp: IntArray,
                    par: FloatArray) -> None:  # pragma: no cover - compiled
    """Run ``n`` physics steps: :func:`couple` into ``qfrc``, then MuJoCo's ``mj_step(model, data)``.

    ``model``/``data``: the addresses of the MjModel and MjData whose buffers ``qpos``, ``qvel``
    and ``qfrc`` (``qfrc_applied``) are. Only when :func:`native_step` is True.
    """
    for _ in range(n):
        couple(qpos, qvel, qfrc, links, rows, comp, par)
        _MJ_STEP(model, data)
