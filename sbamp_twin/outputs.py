"""Writing results without losing earlier ones.

- ``check_out_dir`` refuses an output directory that cannot be one (a file, a path under a
  file, a name too long) before anything is loaded or written; ``make_out_dir`` creates it.
- Files are written under a temporary name beside their final one (``staged_path``) and
  moved into place in one rename when complete (``atomic_path``, ``write_text``,
  ``write_json``), so a failed or killed run leaves the files of an earlier run whole.
- ``write_json`` writes strict JSON: a NaN or infinity becomes ``null``, never the
  ``NaN``/``Infinity`` tokens that other JSON readers reject.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sbamp_twin.errors import UserInputError
from sbamp_twin.interrupts import interrupt_deferred

NAME_MAX = 255  # bytes per path component on Linux and macOS file systems


def check_out_dir(path: str | Path, option: str = "--out") -> Path:
    """``path`` as a directory that can hold outputs; raises UserInputError (naming
    ``option``) if it cannot. Creates nothing."""
    try:
        p = Path(path).expanduser()
        os.fspath(p).encode()
        if "\x00" in str(p):
            raise ValueError("embedded NUL")
    except (ValueError, UnicodeError):
        raise UserInputError(f"{option} {str(path)!r}: not a valid path") from None
    if str(p) == "" or p == Path(""):
        raise UserInputError(f"{option}: empty path")
    for part in p.parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise UserInputError(f"{option} {p}: a path component is longer than "
                                 f"{NAME_MAX} bytes")
    if p.exists() and not p.is_dir():
        raise UserInputError(f"{option} {p}: is a file, not a directory")
    ancestor = p
    while not ancestor.exists():
        if ancestor.parent == ancestor:
            break
        ancestor = ancestor.parent
    if ancestor.exists() and not ancestor.is_dir():
        raise UserInputError(f"{option} {p}: cannot create a directory under the file "
                             f"{ancestor}")
    if ancestor.exists() and not os.access(ancestor, os.W_OK | os.X_OK):
        raise UserInputError(f"{option} {p}: {ancestor} is not writable")
    return p


def make_out_dir(path: str | Path, option: str = "--out") -> Path:
    """Check and create the output directory (and its parents)."""
    p = check_out_dir(path, option)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserInputError(f"{option} {p}: cannot create the directory "
                             f"({exc.strerror or exc})") from None
    return p


def staged_path(final: Path) -> Path:
    """Where ``final`` is written until it is complete: a hidden name beside it that keeps
    the extension (``.recording.partial.rrd`` for ``recording.rrd``)."""
    final = Path(final)
    return final.with_name(f".{final.stem}.partial{final.suffix}")


def commit(staged: Path, final: Path) -> None:
    """Move a complete staged file into place (one rename; a signal cannot split it)."""
    with interrupt_deferred():
        os.replace(staged, final)


def discard(staged: Path) -> None:
    staged.unlink(missing_ok=True)


@contextmanager
def atomic_path(final: str | Path) -> Iterator[Path]:
    """Yield the staged path to write ``final`` to; on success it is moved into place, on
    an exception (Ctrl-C included) it is removed and ``final`` is left as it was."""
    final = Path(final)
    staged = staged_path(final)
    try:
        yield staged
    except BaseException:
        discard(staged)
        raise
    commit(staged, final)


def write_text(path: str | Path, text: str) -> None:
    """Write a text file atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def finite_json(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None and numpy scalars and arrays
    turned into Python ones (what strict JSON can hold)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_json(v) for v in value]
    if isinstance(value, bool | int | str) or value is None:
        return value
    tolist = getattr(value, "tolist", None)  # numpy scalars and arrays
    if callable(tolist):
        return finite_json(tolist())
    return value


def dumps_strict(value: Any, **kwargs: Any) -> str:
    """``json.dumps`` that never writes NaN or Infinity (they become null)."""
    return json.dumps(finite_json(value), allow_nan=False, **kwargs)


def write_json(path: str | Path, value: Any, *, indent: int | None = 2,
               sort_keys: bool = False) -> None:
    """Write strict JSON atomically (a reader never sees a torn or invalid file)."""
    write_text(path, dumps_strict(value, indent=indent, sort_keys=sort_keys) + "\n")


__all__ = ["atomic_path", "check_out_dir", "commit", "discard", "dumps_strict", "finite_json",
           "make_out_dir", "staged_path", "write_json", "write_text"]
