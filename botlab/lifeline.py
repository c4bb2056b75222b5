"""Children die with their parent: a pipe they watch, whose write end only the parent holds.

The supervisor (`server.supervision.supervisor`) makes one pipe and hands its read end to every
node it starts (`pass_fds`, its number in `BOTLAB_LIFELINE_FD`); every node (`botlab.nodes`)
watches it on a thread. When the parent dies, however it dies (kill -9 included), the kernel
closes the write end and the read returns end-of-file: the node is asked to stop, as by SIGTERM,
and if it has not stopped `grace_s` later it ends at once (`os._exit`), so no orphan lingers
with parent pid 1, even one whose own stop hangs. The parent-death signal (`PR_SET_PDEATHSIG`)
stays as the first line; this is the one that cannot be missed.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import signal
import sys
import threading
from collections.abc import Callable, Mapping

log = logging.getLogger(__name__)

LIFELINE_ENV = "BOTLAB_LIFELINE_FD"
"""The environment variable that names the inherited read end of the lifeline."""
GRACE_S = 5.0
"""After the parent died, a node has this long to stop cleanly before it is ended, s."""
EXIT_PARENT_GONE = 3
"""The exit code of a node ended because its parent died and it did not stop in time."""


PR_SET_PDEATHSIG = 1


def die_with_parent(sig: signal.Signals = signal.SIGTERM) -> None:
    """In a child before exec (`preexec_fn`): `sig` when the parent dies, even by SIGKILL
    (Linux; elsewhere nothing)."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, sig)
        except (OSError, AttributeError):
            pass


class Lifeline:
    """The parent's side: a pipe whose write end never leaves this process (not inheritable)."""

    def __init__(self) -> None:
        self.read_fd, self.write_fd = os.pipe()  # both non-inheritable (PEP 446)

    def child_env(self, env: Mapping[str, str]) -> dict[str, str]:
        """`env` with the lifeline's fd named; pass `pass_fds=(lifeline.read_fd,)` too."""
        return {**env, LIFELINE_ENV: str(self.read_fd)}

    def close(self) -> None:
        """Cut it: every child still watching is told its parent is gone."""
        for fd in (self.write_fd, self.read_fd):
            with contextlib.suppress(OSError):
                os.close(fd)


def watch(
    on_parent_gone: Callable[[], None],
    *,
    grace_s: float = GRACE_S,
    env: Mapping[str, str] | None = None,
    exit: Callable[[int], object] = os._exit,
) -> threading.Thread | None:
    """Watch the lifeline named in the environment, if any, on a daemon thread.

    Args:
        on_parent_gone: Called (on the watching thread) when the parent is gone: ask the
            process to stop. It must not block.
        grace_s: Then the process ends with `EXIT_PARENT_GONE` unless it exited first, s.
        env: The environment (default `os.environ`).
        exit: How the process ends (tests pass a stand-in).

    Returns:
        The watching thread, None when no lifeline was given (the process was not started by a
        supervisor, or the fd is not open).
    """
    text = (os.environ if env is None else env).get(LIFELINE_ENV, "")
    try:
        fd = int(text)
        os.fstat(fd)
    except (ValueError, OSError):
        return None

    def run() -> None:
        while True:
            try:
                data = os.read(fd, 1)
            except InterruptedError:
                continue
            except OSError:
                data = b""
            if not data:
                break
        log.warning("parent process gone: stopping (ended in %g s if still running)", grace_s)
        on_parent_gone()
        threading.Event().wait(grace_s)
        exit(EXIT_PARENT_GONE)

    thread = threading.Thread(target=run, name="lifeline", daemon=True)
    thread.start()
    return thread
