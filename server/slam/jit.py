"""SLAM kernels: compiled ahead of time when a fresh build is there, else by numba at first use.

A kernel is a plain Python function decorated with `@kernel("signature")` (numba's type
signature, e.g. ``"f8(f8[::1], i8)"``), or `@kernel()` for a helper only other kernels call.
The first call of any kernel picks how all of them run:

- **ahead of time** (`server/slam/_kernels_aot*.so`, built by `python -m server.slam.aot`,
  which `make venv` runs): the build holds a digest of the kernel modules' source, and is used
  only if it matches the source on disk. numba is not imported at all, which saves about a
  second of CPU at start-up (numba's import, its type registries, the SciPy it loads for
  BLAS) and the loading of cached kernels.
- **numba's JIT** (`njit(cache=True, nogil=True)`): when there is no build, it is stale (a
  kernel was edited since), or `BOTLAB_SLAM_JIT=1` is set. Every kernel of the registered
  modules is then turned into a numba dispatcher, and the modules' globals are rebound to the
  dispatchers so that kernels calling kernels compile.

`Kernel.py_func` is the plain Python function in either case (for tests and baselines).
"""

from __future__ import annotations

import hashlib
import importlib
import logging
import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, Generic, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

KERNEL_MODULES = ("grid", "rmhc", "tiles", "matcher")
"""Modules of `server.slam` whose kernels are built together (in this order)."""
AOT_MODULE = "server.slam._kernels_aot"
JIT_ENV = "BOTLAB_SLAM_JIT"
"""Set to 1 to ignore an ahead-of-time build and compile with numba."""

_HERE = Path(__file__).resolve().parent
_log = logging.getLogger(__name__)


class Kernel(Generic[F]):
    """A kernel: callable like its function, resolved to compiled code at the first call.

    Attributes:
        py_func: The plain Python function.
        signature: numba signature of the compiled entry point (None: called only by kernels,
            compiled into them).
        inline: Inline into callers (numba's ``inline="always"``).
    """

    def __init__(self, py_func: F, signature: str | None, inline: bool) -> None:
        self.py_func = py_func
        self.signature = signature
        self.inline = inline
        self.__name__ = py_func.__name__
        self.__doc__ = py_func.__doc__
        self.__module__ = py_func.__module__
        self._impl: Callable[..., Any] | None = None

    @property
    def export_name(self) -> str:
        """The kernel's name in the ahead-of-time module (`tiles__tiles_score`)."""
        return f"{self.__module__.rsplit('.', 1)[-1]}__{self.__name__}"

    def __call__(self, *args: Any) -> Any:
        impl = self._impl
        if impl is None:
            _resolve_all()
            impl = self._impl
            assert impl is not None
        return impl(*args)


# Code, not state: the kernels declared at import and how they were compiled (set once, under
# the lock, as the SLAM node may call kernels from several threads).
_REGISTRY: list[Kernel[Any]] = []
_state: dict[str, str] = {}
_lock = threading.Lock()


def kernel(signature: str | None = None, *, inline: bool = False) -> Callable[[F], F]:
    """Declare a kernel (see the module docstring)."""

    def wrap(func: F) -> F:
        k: Kernel[F] = Kernel(func, signature, inline)
        _REGISTRY.append(k)
        return k  # type: ignore[return-value]

    return wrap


def source_digest() -> int:
    """A 63-bit digest of the kernel modules' source files (what a build was made from)."""
    h = hashlib.sha256()
    for name in KERNEL_MODULES:
        h.update((_HERE / f"{name}.py").read_bytes())
    return int.from_bytes(h.digest()[:8], "little") >> 1


def compiled_by() -> str:
    """How the kernels run: "aot", "jit", or "" before the first kernel call."""
    return _state.get("mode", "")


def registered() -> list[Kernel[Any]]:
    """Every kernel of the kernel modules (importing them)."""
    for name in KERNEL_MODULES:
        importlib.import_module(f"server.slam.{name}")
    return list(_REGISTRY)


def _resolve_all() -> None:
    with _lock:
        if not _state.get("mode"):
            _resolve_all_unlocked()


def _resolve_all_unlocked() -> None:
    kernels = registered()
    aot = None if os.environ.get(JIT_ENV) == "1" else _load_aot()
    if aot is not None and all(
        hasattr(aot, k.export_name) for k in kernels if k.signature is not None
    ):
        for k in kernels:
            # A helper called from Python (a test) runs as Python; kernels have it built in.
            k._impl = getattr(aot, k.export_name) if k.signature is not None else k.py_func
        _state["mode"] = "aot"
        return
    use_numba()


def aot_build_is_fresh() -> bool:
    """Whether an ahead-of-time build is there and was made from the kernels on disk."""
    return _load_aot() is not None


def _load_aot() -> Any:
    try:
        module = importlib.import_module(AOT_MODULE)
    except ImportError:
        return None
    try:
        fresh = int(module.source_digest()) == source_digest()
    except (AttributeError, OSError):
        fresh = False
    if not fresh:
        _log.warning(
            "SLAM kernels: the ahead-of-time build is stale (a kernel changed since); using "
            "numba's JIT. Rebuild with `python -m server.slam.aot`."
        )
        return None
    return module


def use_numba() -> None:
    """Compile every kernel with numba (and rebind the modules' globals to the dispatchers)."""
    import numba

    kernels = registered()
    for k in kernels:
        options: dict[str, Any] = {"cache": True, "nogil": True}
        if k.inline:
            options["inline"] = "always"
        k._impl = numba.njit(**options)(k.py_func)
    for name in KERNEL_MODULES:
        namespace = importlib.import_module(f"server.slam.{name}").__dict__
        for key, value in list(namespace.items()):
            if isinstance(value, Kernel) and value._impl is not None:
                namespace[key] = value._impl
    _state["mode"] = "jit"
