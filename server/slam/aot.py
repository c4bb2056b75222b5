"""Build the SLAM kernels ahead of time: `python -m server.slam.aot` (`make venv` runs it).

numba's `pycc` compiles every kernel with a signature (`server.slam.jit`) into one extension
module, `server/slam/_kernels_aot.<abi>.so`, for the CPU it is built on, with a digest of the
kernel sources so a stale build is never used. A machine without a C compiler (or a numba
without `pycc`) keeps numba's JIT: the build then warms numba's cache instead
(`server.slam.warmup`), so the first run does not compile either.

A build is kept in a cache outside the work tree (`~/.cache/botlab/slam-kernels`, or under
`$BOTLAB_CACHE_DIR` / `$XDG_CACHE_HOME`), keyed by the kernels' source digest, the CPU, numba's
version and the extension's ABI: a second clone, or a fresh venv of the same sources, copies it
(a second) instead of compiling again (about a minute). `--no-cache` compiles regardless.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import logging
import os
import shutil
import sys
import sysconfig
import tempfile
from pathlib import Path
from typing import Any

from server.slam import jit

_log = logging.getLogger(__name__)


def build(out_dir: Path | None = None, cpu: str = "host") -> Path:
    """Compile the kernels into `out_dir` (default: beside this module); returns the file.

    `cpu` is LLVM's name of the CPU to compile for: "host" (this machine's, the fastest here)
    or "generic" (any CPU of the architecture: for an image that runs elsewhere).

    Raises:
        ImportError: numba or its `pycc` is not there.
        Exception: whatever the compiler raises (no C compiler, a kernel that does not type).
    """
    pycc: Any = importlib.import_module("numba.pycc")  # untyped; deprecated in numba, still there

    target = out_dir or Path(jit.__file__).resolve().parent
    kernels = jit.registered()
    jit.use_numba()  # callees must be numba dispatchers when the exported kernels compile
    module = jit.AOT_MODULE.rsplit(".", 1)[-1]
    with tempfile.TemporaryDirectory() as tmp:
        cc = pycc.CC(module)
        cc.output_dir = tmp
        cc.verbose = False
        cc.target_cpu = "" if cpu == "generic" else cpu
        for k in kernels:
            if k.signature is not None:
                cc.export(k.export_name, k.signature)(k.py_func)
        cc.export("source_digest", "i8()")(_digest_function(jit.source_digest()))
        cc.compile()
        built = next(Path(tmp).glob(f"{module}*"))
        final = target / built.name
        staged = target / f".{built.name}.tmp"
        shutil.copyfile(built, staged)
        staged.replace(final)  # atomic: a process importing it never sees half a file
    return final


def cache_dir() -> Path:
    """Where built kernels are kept between clones (see the module docstring)."""
    if root := os.environ.get("BOTLAB_CACHE_DIR"):
        return Path(root) / "slam-kernels"
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "botlab" / "slam-kernels"


def cache_key(cpu: str) -> str:
    """What a build depends on: the kernels' source, the CPU, numba, the Python ABI."""
    import numba

    if cpu == "host":  # its name and its features (a VM may hide some)
        llvm: Any = importlib.import_module("llvmlite.binding")  # untyped
        features = hashlib.sha256(llvm.get_host_cpu_features().flatten().encode()).hexdigest()
        cpu = f"host-{llvm.get_host_cpu_name()}-{features[:8]}"
    abi = sysconfig.get_config_var("SOABI") or sys.implementation.cache_tag
    return f"{jit.source_digest():016x}-{cpu}-numba{numba.__version__}-{abi}"


def _copy_atomic(src: Path, final: Path) -> None:
    staged = final.parent / f".{final.name}.{os.getpid()}.tmp"
    shutil.copyfile(src, staged)
    staged.replace(final)  # atomic: a process importing it never sees half a file


def build_cached(out_dir: Path | None = None, cpu: str = "host") -> tuple[Path, bool]:
    """`build`, or a copy of the cached build of the same key; the build is cached.

    Returns:
        The file, and whether it came from the cache.
    """
    target = out_dir or Path(jit.__file__).resolve().parent
    kept = cache_dir() / cache_key(cpu)
    hits = sorted(kept.glob(f"{jit.AOT_MODULE.rsplit('.', 1)[-1]}*")) if kept.is_dir() else []
    if hits:
        final = target / hits[0].name
        _copy_atomic(hits[0], final)
        return final, True
    final = build(out_dir, cpu)
    try:
        kept.mkdir(parents=True, exist_ok=True)
        _copy_atomic(final, kept / final.name)
    except OSError as exc:  # a read-only home: the build stands, uncached
        _log.warning("SLAM kernels: not cached in %s (%s)", kept, exc)
    return final, False


def _digest_function(digest: int) -> Any:
    def source_digest() -> int:
        return digest

    return source_digest


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="directory of the build")
    parser.add_argument(
        "--cpu", default="host", help='CPU to compile for: "host" (default) or "generic"'
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="build nothing; exit 1 unless a fresh ahead-of-time build is there",
    )
    parser.add_argument(
        "--no-cache", action="store_true", help=f"compile even if {cache_dir()} has the build"
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.check:
        if jit.aot_build_is_fresh():
            _log.info("SLAM kernels: a fresh ahead-of-time build is there")
            return 0
        _log.error("SLAM kernels: no fresh ahead-of-time build")
        return 1
    try:
        if args.no_cache:
            path, cached = build(args.out, args.cpu), False
        else:
            path, cached = build_cached(args.out, args.cpu)
    except Exception as exc:  # no compiler, no pycc: numba's JIT stays, with a warm cache
        _log.warning("SLAM kernels: no ahead-of-time build (%s); warming numba's cache", exc)
        from server.slam.warmup import warm_up

        warm_up()
        return 0
    if cached:
        _log.info("SLAM kernels: this source's ahead-of-time build, from the cache: %s", path)
        return 0
    _log.info("SLAM kernels built ahead of time: %s", path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
