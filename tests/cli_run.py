"""Run ``sbamp-twin`` in this process (fast: no interpreter start, no re-import) and check
that the outcome is what a user must see: success, or exit 2 with one ``error:`` line."""

from __future__ import annotations

import contextlib
import io
import sys

from hypothesis import event

from sbamp_twin.cli import main


def run_cli(*args: str) -> tuple[int, str]:
    """``sbamp-twin ARGS`` in this process: (exit code, stderr + stdout). A traceback
    propagates and fails the test."""
    buf = io.StringIO()
    argv = sys.argv
    sys.argv = ["sbamp-twin", *args]
    try:
        with contextlib.redirect_stderr(buf), contextlib.redirect_stdout(buf):
            main()
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    finally:
        sys.argv = argv
    return code, buf.getvalue()


def assert_clean_outcome(code: int, text: str) -> None:
    with contextlib.suppress(Exception):  # outside a hypothesis test there is no record
        event(f"exit {code}")
    assert "Traceback" not in text, text
    assert code in (0, 2), (code, text)
    if code == 2:
        errors = [line for line in text.splitlines() if line.startswith("error:")]
        assert len(errors) == 1, text  # one line ...
        assert len(errors[0]) > len("error: ") + 10, text  # ... that says something
