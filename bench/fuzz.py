"""The long fuzz: `tests/test_lcm_fuzz.py` with thousands of examples per target.

`make test` runs 25 hypothesis examples per target, always the same ones (seed 20): the fake
bot, SLAM, planner, guidance, explorer, the server, each fed hostile packets on every channel
it subscribes; and issue 19's two: `map-tiles` (SLAM_MAP_TILES messages that decode, with
hostile field values, against a held map: refused or taken, the map never lost) and
`surrogates` (JSON bodies with lone surrogates on every REST route: never a 500, always UTF-8;
`tests/server/test_input_fuzz.py`). This runs
`--examples` per target (default 1000), one pytest process per target so that a crash (a
segfault in a C extension kills the process, not only the test) names its target. Prints per
target: the examples run, the wall time, examples per second and the outcome; the exit status
is 1 if any target failed. There is no baseline: the figure is whether anything broke. The seed
is new on each run (`--seed` to repeat one) and printed first.

Usage: .venv/bin/python bench/fuzz.py [--examples 1000] [--only slam,server] [--seed N]
"""

from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGETS = ("sim", "slam", "planner", "guidance", "explorer", "server", "map-tiles", "surrogates")
TESTS = {
    "map-tiles": "tests/server/test_input_fuzz.py::"
    "test_fuzz_map_tiles_a_refused_message_leaves_the_map_held",
    "surrogates": "tests/server/test_input_fuzz.py::"
    "test_fuzz_lone_surrogates_on_every_route_never_500",
}
"""Targets that are not `tests/test_lcm_fuzz.py`'s per-node ones."""


def run_target(name: str, examples: int, seed: int) -> tuple[float, int, str]:
    """One target's fuzz in its own pytest process: (wall s, return code, last output line)."""
    test = TESTS.get(name, f"tests/test_lcm_fuzz.py::test_fuzz_every_subscribed_channel[{name}]")
    env = {**os.environ, "FUZZ_EXAMPLES": str(examples), "FUZZ_SEED": str(seed)}
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--durations=0", test],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    wall_s = time.perf_counter() - start
    lines = [line for line in done.stdout.splitlines() if line.strip()]
    tail = lines[-1] if lines else done.stderr.strip().splitlines()[-1:]
    if done.returncode != 0:
        sys.stdout.write(done.stdout[-4000:] + done.stderr[-2000:])
    return wall_s, done.returncode, str(tail)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--examples", type=int, default=1000, help="examples per target")
    parser.add_argument("--only", default=",".join(TARGETS), help="comma-separated targets")
    parser.add_argument("--seed", type=int, default=None, help="hypothesis seed (default: new)")
    args = parser.parse_args()
    seed = random.randrange(1 << 31) if args.seed is None else args.seed
    print(f"seed {seed}")
    failed = 0
    print(f"{'target':<10} {'examples':>8} {'wall s':>8} {'examples/s':>10}  outcome")
    for name in args.only.split(","):
        wall_s, code, tail = run_target(name, args.examples, seed)
        outcome = "ok" if code == 0 else f"FAILED (exit {code}): {tail}"
        failed += code != 0
        rate = args.examples / wall_s
        print(f"{name:<10} {args.examples:>8} {wall_s:>8.1f} {rate:>10.1f}  {outcome}", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
