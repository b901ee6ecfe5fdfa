"""The installed package (not the source tree) finds its robots and lessons."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import in_ci


def _installed_lab() -> str | None:
    exe = Path(sys.executable).parent / "lab"
    return str(exe) if exe.exists() else shutil.which("lab")


def test_installed_lab_runs_from_another_folder(tmp_path):
    exe = _installed_lab()
    if exe is None:
        if in_ci():
            pytest.fail("the `lab` console script is not installed in CI")
        pytest.skip("package not installed (pip install .)")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}

    def run(*argv: str) -> subprocess.CompletedProcess:
        return subprocess.run(argv, check=False, cwd=tmp_path, capture_output=True, text=True, env=env, timeout=120)

    r = run(exe, "list")
    assert r.returncode == 0, r.stderr
    assert "pd-horizontal" in r.stdout and "pd-lyapunov" in r.stdout
    r = run(exe, "run", "multi-joint", "--set", "duration=0.1", "--json")
    assert r.returncode == 0, r.stderr
    # the installed package finds its data wherever it was installed
    probe = run(sys.executable, "-c", "import lab.paths as p; print(p.lessons_dir())")
    assert probe.returncode == 0, probe.stderr
    assert Path(probe.stdout.strip(), "01_pd_horizontal.toml").is_file()
