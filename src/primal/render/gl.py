"""The one place that starts OpenGL for pyrender: platform variable, numpy-2 shim, OSMesa shim.

``PYOPENGL_PLATFORM`` must be set before the first ``OpenGL`` import and is fixed for the process
after it, so a process renders with one backend (``egl`` or ``osmesa``). pyrender 0.1.45 still
uses ``np.infty`` (removed in numpy 2): :func:`import_pyrender` restores the alias first.

OSMesa: pyrender's OSMesa platform imports ``OSMesaCreateContextAttribs`` and the context
attribute constants, which PyOpenGL 3.1.0 lacks (added in 3.1.x releases that pyrender 0.1.45's
pin excludes), and PyOpenGL 3.1.0 returns the current OSMesa context as an unhashable pointer.
:func:`_patch_osmesa` supplies the function from libOSMesa by ctypes, the constants (Mesa's
``GL/osmesa.h`` values) and a context getter returning the address: with it pyrender renders
through OSMesa (llvmpipe, OpenGL 3.3 core) without upgrading PyOpenGL.
"""
from __future__ import annotations

import ctypes
import os

import numpy as np

BACKENDS = ("egl", "osmesa")
SYSTEM_PACKAGES = {"egl": "libegl1, libegl-mesa0 and libgl1-mesa-dri", "osmesa": "libosmesa6"}
# Mesa GL/osmesa.h context attributes (PyOpenGL 3.1.0 does not define them)
_OSMESA_CONSTANTS = {"OSMESA_DEPTH_BITS": 0x30, "OSMESA_STENCIL_BITS": 0x31, "OSMESA_ACCUM_BITS": 0x32,
                     "OSMESA_PROFILE": 0x33, "OSMESA_CORE_PROFILE": 0x34, "OSMESA_COMPAT_PROFILE": 0x35,
                     "OSMESA_CONTEXT_MAJOR_VERSION": 0x36, "OSMESA_CONTEXT_MINOR_VERSION": 0x37}


class RenderBackendError(RuntimeError):
    """The OpenGL backend cannot start (missing system library, or another backend already loaded)."""


def _fail(backend: str, reason: str) -> RenderBackendError:
    return RenderBackendError(f"render backend {backend!r} cannot start ({reason}); install the system "
                              f"package(s) {SYSTEM_PACKAGES[backend]} (Debian/Ubuntu: apt-get install "
                              f"{SYSTEM_PACKAGES[backend].replace(' and', '').replace(',', '')})")


def select_backend(backend: str) -> None:
    """Set ``PYOPENGL_PLATFORM`` for ``backend``; a clear error when OpenGL already runs on another."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown render backend {backend!r}; use one of {', '.join(BACKENDS)}")
    current = os.environ.get("PYOPENGL_PLATFORM")
    import sys

    if "OpenGL" in sys.modules and current != backend:
        raise RenderBackendError(f"render backend {backend!r} requested, but OpenGL was already loaded in this "
                                 f"process with PYOPENGL_PLATFORM={current!r}: one backend per process")
    os.environ["PYOPENGL_PLATFORM"] = backend


def _patch_osmesa() -> None:
    import OpenGL.osmesa as osmesa
    from OpenGL import platform
    from OpenGL.constant import Constant
    from OpenGL.raw.osmesa._types import OSMesaContext

    for name, value in _OSMESA_CONSTANTS.items():
        if not hasattr(osmesa, name):
            setattr(osmesa, name, Constant(name, value))
    lib = platform.PLATFORM.OSMesa
    if not hasattr(osmesa, "OSMesaCreateContextAttribs"):
        osmesa.OSMesaCreateContextAttribs = platform.createBaseFunction(
            "OSMesaCreateContextAttribs", dll=lib, resultType=OSMesaContext,
            argTypes=[ctypes.POINTER(ctypes.c_int), OSMesaContext], doc="", argNames=("attribList", "sharelist"))
    current = lib.OSMesaGetCurrentContext
    current.restype, current.argtypes = ctypes.c_void_p, []

    def current_context() -> int:  # hashable (PyOpenGL keys per-context data by it); 0 = none
        return current() or 0

    platform.GetCurrentContext = current_context
    platform.CurrentContextIsValid = current_context


def import_pyrender(backend: str = "egl"):
    """``pyrender``, imported for ``backend`` (see the module docstring); raises
    :class:`RenderBackendError` naming the missing system package when the library is absent."""
    select_backend(backend)
    if not hasattr(np, "infty"):
        np.infty = np.inf  # pyrender 0.1.45 on numpy 2
    try:
        import OpenGL.GL  # noqa: F401  (loads libEGL / libOSMesa)
        if backend == "osmesa":
            _patch_osmesa()
        import pyrender
    except ModuleNotFoundError as e:
        if e.name and e.name.split(".")[0] in ("OpenGL", "pyrender", "trimesh"):
            raise RenderBackendError(f"the renderer needs the Python package {e.name.split('.')[0]!r}: "
                                     "pip install -e '.[render]'") from None
        raise _fail(backend, f"{type(e).__name__}: {e}") from None
    except (ImportError, OSError, AttributeError) as e:
        raise _fail(backend, f"{type(e).__name__}: {e}") from None
    return pyrender


def set_multisampling(samples: int) -> None:
    """Samples per pixel of the framebuffers pyrender creates from now on (0: no multisampling).

    pyrender 0.1.45 hard-codes 4x MSAA in ``Renderer._configure_main_framebuffer``, which calls
    ``glRenderbufferStorageMultisample`` when a renderer draws its first frame; this wraps that one
    call (in pyrender's module namespace) to use ``samples``. On llvmpipe 4x MSAA costs about 30 %
    of a 640x360 frame's CPU time.
    """
    import pyrender.renderer as r

    if not hasattr(r, "_primal_samples"):
        storage = r.glRenderbufferStorageMultisample

        def multisample_storage(target, _samples, *args):
            return storage(target, r._primal_samples, *args)

        r.glRenderbufferStorageMultisample = multisample_storage
    r._primal_samples = int(samples)


def offscreen_renderer(width: int, height: int, backend: str = "egl"):
    """A pyrender ``OffscreenRenderer``; :class:`RenderBackendError` when no context can be made."""
    pyrender = import_pyrender(backend)
    try:
        return pyrender.OffscreenRenderer(width, height)
    except Exception as e:  # EGL/OSMesa raise many kinds (RuntimeError, GLError, ValueError, ...)
        raise _fail(backend, f"{type(e).__name__}: {' '.join(str(e).split())[:200]}") from None
