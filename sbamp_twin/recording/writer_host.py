"""Where a recorder's writer runs: in the run's own thread, or in a writer process beside it.

A recorder (``RerunRecorder``, ``McapRecorder``) does only the cheap part in the run's
thread: each sample packed into its buffers. At a flush it hands the buffers, as one batch,
to its *writer* (``RerunWriter``, ``McapWriter``), which turns them into Arrow columns or
CDR messages, compresses and writes the file. ``InlineLink`` calls the writer in place;
``ProcessLink`` sends the call to the writer process, where the same writer code runs:
the run's thread then only pickles each batch, a feeder thread writes it to a pipe, and the
run goes on while the other core encodes (encoding in a thread would not help: it holds the
GIL the run needs).

The writer process (``writer_child``) is one per Python process, started on first use and
shared by every recorder that follows (a sweep's or a test session's runs do not each pay
its ~1 s of imports); it ends when this process exits, or when its pipe closes however this
process ends: it then still finishes every open file. It ignores SIGINT and SIGTERM, which
a terminal or a process manager sends to the whole process group: this process handles
them and closes its recorders, which needs the writer alive. A writer's error is sent back
at once and raised here at the recorder's next hand-off or at its close.

Wire format: frames of an 8-byte little-endian length and a pickle (protocol 5); commands
``("open", id, kind, kwargs)``, ``("call", id, method, args)``, ``("close", id)``; replies
``("failed", id, text)`` (once, when a writer fails) and ``("closed", id, text | None)``.
"""

from __future__ import annotations

import atexit
import contextlib
import itertools
import os
import pickle
import queue
import struct
import subprocess
import sys
import threading
import warnings
from pathlib import Path
from typing import Any, Protocol

from sbamp_twin.errors import RecordingError

_LENGTH = struct.Struct("<Q")
_PIPE_BYTES = 1 << 20  # the command pipe's buffer (Linux' default is 64 kB)


class WriterLink(Protocol):
    """A recorder's handle on its writer."""

    def call(self, method: str, *args: Any) -> None: ...
    def finish(self) -> None: ...  # ask the writer to finish its file; do not wait
    def close(self) -> None: ...  # the file finished (waits for it)


class InlineLink:
    """The writer called in the run's own thread (``record.writer: inline``)."""

    def __init__(self, writer: Any) -> None:
        self.writer = writer

    def call(self, method: str, *args: Any) -> None:
        getattr(self.writer, method)(*args)

    def finish(self) -> None:
        """Nothing to ask ahead: ``close`` does it all, in this thread."""

    def close(self) -> None:
        self.writer.close()


class ProcessLink:
    """The writer in the writer process; ``kind`` names its class (one of ``KINDS``)
    and ``kwargs`` its constructor's arguments."""

    def __init__(self, name: str, kind: str, kwargs: dict[str, Any]) -> None:
        self.name = name  # for error messages: the file written
        self.host = writer_host()
        self.id = self.host.open(kind, kwargs)
        self.finishing = self.closed = False
        self.error: str | None = None  # the writer's failure, once known

    def call(self, method: str, *args: Any) -> None:
        self._raise_failure()
        if self.finishing:  # (after a failure: the recorder still hands its buffers over)
            raise (self._failed(self.error) if self.error
                   else RecordingError(f"{self.name}: the writer is finishing"))
        self._send(("call", self.id, method, args))

    def finish(self) -> None:
        """Ask the writer to finish its file (``close`` waits for it)."""
        if not self.finishing:
            self.finishing = True
            self._send(("close", self.id))

    def _send(self, command: tuple[Any, ...]) -> None:
        try:
            self.host.send(command)
        except RecordingError as exc:
            self.finishing = self.closed = True
            raise RecordingError(f"{self.name}: {exc}") from None

    def close(self) -> None:
        """The writer's file finished: wait until it is (its error raised)."""
        if self.closed:
            return
        self.finish()
        self.closed = True
        error = self.host.wait_closed(self.id)
        if error is not None:
            raise self._failed(error)

    def _raise_failure(self) -> None:
        error = self.host.failure(self.id)
        if error is not None:
            self.error = error
            self.finish()  # ends the writer's thread there (its file is closed already)
            self.closed = True
            self.host.forget(self.id)
            raise self._failed(error)

    def _failed(self, error: str) -> RecordingError:
        return RecordingError(f"{self.name}: the recording writer failed: {error}")


def make_link(writer: str, name: str, kind: str, kwargs: dict[str, Any]) -> WriterLink:
    """The link for ``writer`` ("process" or "inline") to a writer of ``kind``. Where no
    process can be started (no interpreter to run, a sandbox without fork), the writer
    runs inline, with a warning."""
    if writer not in ("process", "inline"):
        raise ValueError(f"writer must be 'process' or 'inline', got {writer!r}")
    if writer == "process":
        try:
            return ProcessLink(name, kind, kwargs)
        except OSError as exc:
            warnings.warn(f"{name}: no recording writer process ({exc}); writing in the "
                          "run's own thread", RuntimeWarning, stacklevel=2)
    return InlineLink(make_writer(kind, kwargs))


KINDS = ("rerun", "mcap")


def make_writer(kind: str, kwargs: dict[str, Any]) -> Any:
    """A writer of ``kind`` (one of ``KINDS``) built from ``kwargs``."""
    if kind == "rerun":
        # lazy: each kind's library loads only when a writer of that kind is made
        from sbamp_twin.recording.rerun_writer import RerunWriter

        return RerunWriter(**kwargs)
    if kind == "mcap":
        # lazy: as above
        from sbamp_twin.recording.mcap_encode import McapWriter

        return McapWriter(**kwargs)
    raise ValueError(f"unknown writer kind {kind!r} (known: {', '.join(KINDS)})")


class WriterHost:
    """The writer process and the two threads that talk to it (see the module doc)."""

    # Bytes handed over and not yet written to the pipe, at most: a writer that cannot keep
    # up (a slow disk) then slows the run down, as inline writing would, instead of
    # filling this process's memory.
    MAX_QUEUED_BYTES = 256 << 20

    def __init__(self) -> None:
        cmd_r, cmd_w = os.pipe()
        res_r, res_w = os.pipe()
        with contextlib.suppress(AttributeError, OSError):  # Linux only; a hint, not a need
            import fcntl  # lazy: POSIX only

            fcntl.fcntl(cmd_w, fcntl.F_SETPIPE_SZ, _PIPE_BYTES)
        env = dict(os.environ)
        # The child imports this very package, however this process found it, and runs in
        # its root (``-m`` puts the working directory first on the path); file paths are
        # sent absolute.
        root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "sbamp_twin.recording.writer_child",
                 str(cmd_r), str(res_w)],
                pass_fds=(cmd_r, res_w), stdin=subprocess.DEVNULL, env=env, cwd=root,
            )
        except BaseException:
            os.close(cmd_w)
            os.close(res_r)
            raise
        finally:
            os.close(cmd_r)
            os.close(res_w)
        self.pid = os.getpid()  # of the process that owns it (a fork must not use it)
        self._cmd, self._res = cmd_w, res_r
        self._ids = itertools.count(1)
        self._queue: queue.SimpleQueue[bytes | None] = queue.SimpleQueue()
        self._cond = threading.Condition()
        self._closed: dict[int, str | None] = {}
        self._failed: dict[int, str] = {}
        self._forgotten: set[int] = set()
        self._broken: str | None = None  # why the process cannot be used any more
        self._queued = 0  # bytes in the queue, guarded by _cond
        self._feeder = threading.Thread(target=self._feed, name="recording-feeder", daemon=True)
        self._reader = threading.Thread(target=self._read, name="recording-replies", daemon=True)
        self._feeder.start()
        self._reader.start()

    # ------------------------------------------------------------------ run's thread

    def open(self, kind: str, kwargs: dict[str, Any]) -> int:
        wid = next(self._ids)
        self.send(("open", wid, kind, kwargs))
        return wid

    def send(self, command: tuple[Any, ...]) -> None:
        if self._broken is not None:
            raise RecordingError(self._broken)
        data = pickle.dumps(command, protocol=5)
        frame = _LENGTH.pack(len(data)) + data
        with self._cond:
            while self._queued > self.MAX_QUEUED_BYTES and self._broken is None:
                self._cond.wait()
            if self._broken is not None:
                raise RecordingError(self._broken)
            self._queued += len(frame)
        self._queue.put(frame)

    def failure(self, wid: int) -> str | None:
        return self._failed.get(wid)

    def forget(self, wid: int) -> None:
        """Drop a failed writer: its replies are not kept any more."""
        with self._cond:
            self._failed.pop(wid, None)
            self._closed.pop(wid, None)
            self._forgotten.add(wid)

    def wait_closed(self, wid: int) -> str | None:
        """Wait until writer ``wid`` (asked to close) has finished its file; its error."""
        with self._cond:
            while wid not in self._closed and self._broken is None:
                self._cond.wait()
            self._failed.pop(wid, None)
            if wid in self._closed:
                return self._closed.pop(wid)
            return self._broken

    def shutdown(self, timeout_s: float = 120.0) -> None:
        """End the process after it has finished every open file."""
        self._queue.put(None)
        self._feeder.join(timeout_s)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout_s)

    # ------------------------------------------------------------------ threads

    def _feed(self) -> None:
        """Write each queued frame to the pipe (blocking here, not in the run's thread)."""
        try:
            while (frame := self._queue.get()) is not None:
                view = memoryview(frame)
                while view:
                    view = view[os.write(self._cmd, view):]
                with self._cond:
                    self._queued -= len(frame)
                    self._cond.notify_all()
        except OSError as exc:
            self._set_broken(f"the recording writer process stopped reading ({exc})")
        finally:
            os.close(self._cmd)

    def _read(self) -> None:
        try:
            with os.fdopen(self._res, "rb") as replies:
                while head := replies.read(_LENGTH.size):
                    (n,) = _LENGTH.unpack(head)
                    kind, wid, text = pickle.loads(replies.read(n))
                    with self._cond:
                        if wid in self._forgotten:  # a failed writer's last word
                            if kind == "closed":
                                self._forgotten.discard(wid)
                        elif kind == "closed":
                            self._closed[wid] = text
                        else:
                            self._failed[wid] = text
                        self._cond.notify_all()
        finally:
            code = self.proc.wait()
            self._set_broken(f"the recording writer process exited (code {code})")

    def _set_broken(self, reason: str) -> None:
        with self._cond:
            if self._broken is None:
                self._broken = reason
            self._cond.notify_all()


_HOST: WriterHost | None = None
_HOST_LOCK = threading.Lock()


def writer_host() -> WriterHost:
    """This process's writer process, started on first use (again if it died)."""
    global _HOST
    with _HOST_LOCK:
        host = _HOST
        if host is None or host._broken is not None or host.pid != os.getpid():
            host = _HOST = WriterHost()
        return host


@atexit.register
def _shut_down() -> None:
    host = _HOST
    if host is not None and host.pid == os.getpid():
        host.shutdown()


def _forget_after_fork() -> None:
    # a forked child has the host's pipes but not its threads: it starts its own host
    global _HOST
    host, _HOST = _HOST, None
    if host is not None:
        for fd in (host._cmd, host._res):
            with contextlib.suppress(OSError):
                os.close(fd)


os.register_at_fork(after_in_child=_forget_after_fork)


__all__ = ["KINDS", "InlineLink", "ProcessLink", "RecordingError", "WriterLink", "make_link",
           "make_writer", "writer_host"]
