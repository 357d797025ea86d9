"""The OpenGL context of offscreen rendering: the backend ``MUJOCO_GL`` names, else EGL, then OSMesa.

Importing this module changes nothing: when the first context works and ``MUJOCO_GL`` is unset, it is set to
that backend (rendering has started), so that MuJoCo's own GL code later in the process uses the same one. If
no backend works, :class:`RenderError` names what to install.
"""

from __future__ import annotations

import os
import sys


class RenderError(RuntimeError):
    """Rendering cannot run here (no working OpenGL backend, no video encoder)."""


def _purge_opengl() -> None:
    """Forget PyOpenGL (its platform is fixed at import) so that another backend can load it."""
    for name in [m for m in sys.modules if m == "OpenGL" or m.startswith("OpenGL.")
                 or m.startswith("mujoco.egl") or m.startswith("mujoco.osmesa")]:
        del sys.modules[name]


def _context_class(backend: str):
    if backend == "glfw":
        from mujoco.glfw import GLContext
        return GLContext
    platform = os.environ.get("PYOPENGL_PLATFORM", "")
    if platform and platform.lower() != backend:
        _purge_opengl()  # an earlier backend failed in this process; let PyOpenGL load the other one
        os.environ["PYOPENGL_PLATFORM"] = backend
    if backend == "egl":
        from mujoco.egl import GLContext
    else:
        from mujoco.osmesa import GLContext
    return GLContext


_WORKING_BACKEND = None  # the backend that worked in this process; PyOpenGL stays bound to it


def gl_context(width: int, height: int):
    """A current OpenGL context: MUJOCO_GL's backend, else EGL, else OSMesa."""
    global _WORKING_BACKEND
    wanted = os.environ.get("MUJOCO_GL", "").lower().strip()
    if _WORKING_BACKEND is not None:
        order = [_WORKING_BACKEND]
    else:
        order = [wanted] if wanted in ("egl", "osmesa", "glfw") else []
        order += [b for b in ("egl", "osmesa") if b not in order]
    failures = []
    for backend in order:
        try:
            ctx = _context_class(backend)(width, height)
            ctx.make_current()
        except Exception as err:  # noqa: BLE001 (each backend fails in its own way)
            failures.append(f"{backend}: {str(err).splitlines()[0] if str(err) else type(err).__name__}")
            continue
        _WORKING_BACKEND = backend
        os.environ.setdefault("MUJOCO_GL", backend)  # rendering has started: MuJoCo's GL code uses this one too
        return ctx, backend
    raise RenderError(
        "no OpenGL backend for offscreen rendering works (" + "; ".join(failures) + "); "
        "install EGL (Debian/Ubuntu: apt-get install libegl1 libgl1, Mesa or a GPU driver) "
        "or OSMesa (apt-get install libosmesa6), or set MUJOCO_GL=glfw on a machine with a display")

