"""Build the SLAM kernels ahead of time: `python -m server.slam.aot` (`make venv` runs it).

numba's `pycc` compiles every kernel with a signature (`server.slam.jit`) into one extension
module, `server/slam/_kernels_aot.<abi>.so`, for the CPU it is built on, with a digest of the
kernel sources so a stale build is never used. A machine without a C compiler (or a numba
without `pycc`) keeps numba's JIT: the build then warms numba's cache instead
(`server.slam.warmup`), so the first run does not compile either.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import shutil
import sys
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
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.check:
        if jit.aot_build_is_fresh():
            _log.info("SLAM kernels: a fresh ahead-of-time build is there")
            return 0
        _log.error("SLAM kernels: no fresh ahead-of-time build")
        return 1
    try:
        path = build(args.out, args.cpu)
    except Exception as exc:  # no compiler, no pycc: numba's JIT stays, with a warm cache
        _log.warning("SLAM kernels: no ahead-of-time build (%s); warming numba's cache", exc)
        from server.slam.warmup import warm_up

        warm_up()
        return 0
    _log.info("SLAM kernels built ahead of time: %s", path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
