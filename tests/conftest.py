"""Shared fixtures: lesson files and a helper to run the CLI in-process."""

from __future__ import annotations

import io
import os
import sys
import time
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


class CliResult:
    def __init__(self, code: int, out: str, err: str) -> None:
        self.code, self.out, self.err = code, out, err


@pytest.fixture
def cli():
    """Run `lab ...` in this process and capture (exit code, stdout, stderr)."""
    from lab.cli import main

    def call(*argv: str) -> CliResult:
        out, err = io.StringIO(), io.StringIO()
        with redirect_stdout(out), redirect_stderr(err):
            try:
                code = main(list(argv))
            except SystemExit as exc:  # argparse exits
                code = int(exc.code or 0)
        return CliResult(code, out.getvalue(), err.getvalue())

    return call


@pytest.fixture
def lessons_dir() -> Path:
    return ROOT / "lessons"


def in_ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


def wait_until(predicate, timeout: float = 10.0, period: float = 0.02) -> bool:
    """Poll `predicate` until it is true or `timeout` [s] has passed; its last value."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(period)
    return predicate()
