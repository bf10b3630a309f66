"""The writer process: runs recorders' writers on the batches their recorders send.

Started by ``writer_host`` as ``python -m sbamp_twin.recording.writer_child CMD_FD REPLY_FD``
(see there for the protocol). Each writer runs its calls in order on a thread of its own;
a writer that fails is reported once and closed, and its later calls are dropped. At the
end of the command pipe (the parent exited, however) every writer still open finishes its
file.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import queue
import signal
import sys
import threading
import traceback
from collections.abc import Callable
from typing import IO, Any

from sbamp_twin.recording.writer_host import _LENGTH, make_writer


def _describe(exc: BaseException) -> str:
    return "".join(traceback.format_exception_only(type(exc), exc)).strip()


class _Worker:
    """One writer and the thread that runs its calls in order (the writers of one run
    encode side by side, and finish their files side by side at close)."""

    BACKLOG = 8  # calls waiting for this writer, at most

    def __init__(self, wid: int, kind: str, kwargs: dict[str, Any],
                 reply: Callable[[str, int, str | None], None]) -> None:
        self.wid, self.reply = wid, reply
        # a few batches at most: a writer that falls behind holds the pipe, and through it
        # the run (see WriterHost.MAX_QUEUED_BYTES), instead of filling this memory
        self.calls: queue.Queue[tuple[str, tuple[Any, ...]] | None] = queue.Queue(
            maxsize=self.BACKLOG)
        self.thread = threading.Thread(target=self._run, args=(kind, kwargs),
                                       name=f"writer-{wid}", daemon=True)
        self.thread.start()

    def _run(self, kind: str, kwargs: dict[str, Any]) -> None:
        error: str | None = None
        writer: Any = None
        try:
            writer = make_writer(kind, kwargs)
        except Exception as exc:
            error = _describe(exc)
            self.reply("failed", self.wid, error)
        while (call := self.calls.get()) is not None:
            if error is not None:
                continue  # a failed writer's later calls are dropped
            try:
                getattr(writer, call[0])(*call[1])
            except Exception as exc:
                error = _describe(exc)
                with contextlib.suppress(Exception):
                    writer.close()  # leave what it has written readable, if it can
                self.reply("failed", self.wid, error)
        if error is None:
            try:
                writer.close()
            except Exception as exc:
                error = _describe(exc)
        self.reply("closed", self.wid, error)


def serve(commands: IO[bytes], replies: IO[bytes]) -> None:
    """Execute commands until the pipe ends, then finish every open writer."""
    lock = threading.Lock()

    def reply(kind: str, wid: int, text: str | None) -> None:
        data = pickle.dumps((kind, wid, text), protocol=5)
        # the parent is gone (or this process is ending): the files still finish
        with lock, contextlib.suppress(OSError, ValueError):
            replies.write(_LENGTH.pack(len(data)) + data)
            replies.flush()

    workers: dict[int, _Worker] = {}
    ended: list[_Worker] = []
    while len(head := commands.read(_LENGTH.size)) == _LENGTH.size:
        (n,) = _LENGTH.unpack(head)
        frame = commands.read(n)
        if len(frame) < n:  # the parent died in the middle of a command: the end
            break
        # (a command that cannot be read, or for a writer that is not open, is dropped:
        # nothing here may end the process, which writes every recorder's files)
        try:
            op, wid, *rest = pickle.loads(frame)
        except Exception as exc:
            print(f"sbamp-twin recording writer: dropped a command ({_describe(exc)})",
                  file=sys.stderr)
            continue
        if op == "open":
            workers[wid] = _Worker(wid, rest[0], rest[1], reply)
        elif op == "call" and wid in workers:
            workers[wid].calls.put((rest[0], rest[1]))
        elif op == "close" and wid in workers:
            worker = workers.pop(wid)
            worker.calls.put(None)
            ended.append(worker)
        ended = [w for w in ended if w.thread.is_alive()]
    for worker in workers.values():  # the parent went away: finish its files anyway
        worker.calls.put(None)
    for worker in [*ended, *workers.values()]:
        worker.thread.join()


def main(argv: list[str]) -> None:
    # The parent handles Ctrl-C and SIGTERM (sent to the whole process group) and then
    # closes its recorders, which needs this process alive: it ends when its pipe does.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    os.dup2(2, 1)  # a library's print must not reach the parent's stdout
    cmd_fd, reply_fd = int(argv[1]), int(argv[2])
    with os.fdopen(cmd_fd, "rb", buffering=1 << 20) as commands, \
            os.fdopen(reply_fd, "wb", buffering=0) as replies:
        serve(commands, replies)


if __name__ == "__main__":
    main(sys.argv)
