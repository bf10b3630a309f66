"""Stopping cleanly: SIGTERM handled like Ctrl-C, and blocks that a signal cannot split.

A process manager (systemd, docker stop, a job scheduler, ``kill``) stops a program with
SIGTERM, whose default action kills the process on the spot: recorders unclosed, no
metrics. ``sigterm_as_interrupt`` turns SIGTERM into ``Terminated``, a KeyboardInterrupt,
so every ``except KeyboardInterrupt`` / ``finally`` that makes Ctrl-C safe (recorders
closed, partial metrics written, sweep summary kept) runs for SIGTERM too. Use it around
any long-running command (``run``, ``sweep``, the ROS bridge, ``--hardware``)::

    with sigterm_as_interrupt():
        try:
            serve()
        except KeyboardInterrupt:  # Ctrl-C or SIGTERM
            ...
    sys.exit(exit_code())  # 130 after Ctrl-C, 143 after SIGTERM

``interrupt_deferred`` holds both signals back for a short block that must not be split
(writing a file's footer, moving outputs into place) and delivers them right after.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

HANDLED = (signal.SIGINT, signal.SIGTERM)
# What signal.signal takes and returns: a function, SIG_DFL / SIG_IGN, or None (a handler
# not installed from Python).
Handler = Callable[[int, FrameType | None], Any] | int | signal.Handlers | None
_received: list[int] = []  # signals turned into interrupts, in order (for exit codes)
_terminated_in_block = [False]  # a SIGTERM arrived inside the current sigterm_as_interrupt


class Terminated(KeyboardInterrupt):
    """Raised in the main thread when SIGTERM arrives inside ``sigterm_as_interrupt``."""


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    _received.append(signum)
    _terminated_in_block[0] = True
    raise Terminated(f"terminated by signal {signum}")


def _on_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """While the block runs, SIGTERM raises ``Terminated`` (a KeyboardInterrupt) in the main
    thread; the previous handler is restored afterwards. A no-op off the main thread."""
    if not _on_main_thread():
        yield
        return
    try:
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
    except (ValueError, TypeError):  # an embedded interpreter without signals
        yield
        return
    outer, _terminated_in_block[0] = _terminated_in_block[0], False
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
        _terminated_in_block[0] = outer


def raise_if_terminated() -> None:
    """Raise ``Terminated`` if a SIGTERM arrived in this process.

    The handler's exception can be lost: raised while Python runs a ``__del__`` (a
    recorder's stream finalised at the end of a trial) or a callback that swallows
    exceptions, it is printed as "Exception ignored" and the program runs on. Long loops
    call this between units of work (each simulated tick, each finished sweep trial), so a
    SIGTERM always stops them. Only a SIGTERM inside the current ``sigterm_as_interrupt``
    block counts (one handled earlier in the process, e.g. a test's, does not). Cheap."""
    if _terminated_in_block[0]:
        raise Terminated(f"terminated by signal {int(signal.SIGTERM)} (raised again)")


def was_terminated() -> bool:
    """True if a SIGTERM was turned into an interrupt in this process."""
    return signal.SIGTERM in _received


def exit_code(default: int = 130) -> int:
    """The shell's exit code for the interrupt that stopped us: 128 + the signal number
    (143 for SIGTERM), else ``default`` (130, Ctrl-C)."""
    return 128 + int(signal.SIGTERM) if was_terminated() else default


@contextmanager
def interrupt_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back for the duration of the block, then deliver the first.

    Delivery calls the handler that was installed before the block (raising
    KeyboardInterrupt or ``Terminated``), or re-raises the signal if that was the default
    action. Nested blocks forward to the outermost. A no-op off the main thread (signals
    are delivered to the main thread anyway).
    """
    if not _on_main_thread() or sys.is_finalizing():
        # (at interpreter exit, e.g. an environment's episode closed by the garbage
        # collector, there is nothing left to interrupt and handlers cannot be restored)
        yield
        return
    pending: list[tuple[int, FrameType | None]] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        pending.append((signum, frame))

    previous: dict[int, Handler] = {}
    try:
        for sig in HANDLED:
            previous[sig] = signal.signal(sig, hold)
    except (ValueError, TypeError):
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        yield
        return
    try:
        yield
    finally:
        for signum, handler in previous.items():
            try:
                signal.signal(signum, handler)
            except (ValueError, TypeError):  # the interpreter is shutting down
                pass
        if pending:
            signum, frame = pending[0]
            handler = previous[signum]
            if callable(handler):
                handler(signum, frame)  # raises KeyboardInterrupt / Terminated here
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)


__all__ = ["Terminated", "exit_code", "interrupt_deferred", "raise_if_terminated",
           "sigterm_as_interrupt", "was_terminated"]
