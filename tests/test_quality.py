"""Quality gates (issue 13).

The code passes ruff's checks (private members stay in their module: SLF001; numpy-convention docstrings), is
formatted as ruff formats it, and type-checks with mypy (its settings in pyproject.toml). ruff and mypy are pinned
in the test extra, so the gates mean the same everywhere.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PATHS = ["src", "tests", "benchmarks"]


def _ruff(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ruff", *args, *PATHS],
        cwd=ROOT,
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_ruff_check_passes():
    proc = _ruff("check", "--output-format", "concise")
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_the_code_is_formatted():
    proc = _ruff("format", "--check")
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_mypy_passes_on_the_package(tmp_path):
    # A cache of its own: a stale shared cache would hide nothing, but keeps the check independent of past runs.
    proc = subprocess.run(
        [sys.executable, "-m", "mypy", "--cache-dir", str(tmp_path / "mypy-cache")],
        cwd=ROOT,
        check=False,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_the_api_reference_builds_without_warnings(tmp_path):
    # Sphinx autodoc + numpydoc over every module (docs/), warnings as errors: a docstring that does not
    # render, or a reference to nothing, fails here.
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", "docs", str(tmp_path / "html")],
        cwd=ROOT,
        check=False,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    page = (tmp_path / "html" / "api.html").read_text(encoding="utf-8")
    assert "hsiloop.inference.update.calibrate" in page and "hsiloop.crowds.crowd.Crowd" in page
    # The study-file settings table, generated from the declarations (hsiloop.settings).
    settings = (tmp_path / "html" / "settings.html").read_text(encoding="utf-8")
    assert "gain_scatter_scale" in settings and "&lt;= 0.5" in settings and "tmcmc_samples" in settings


def test_every_module_is_in_the_api_reference():
    # A module left out of docs/api.rst is left out of the reference without a warning: list them all.
    import pkgutil
    import re

    import hsiloop

    listed = set(re.findall(r"automodule:: (\S+)", (ROOT / "docs" / "api.rst").read_text(encoding="utf-8")))
    modules = {m.name for m in pkgutil.walk_packages(hsiloop.__path__, "hsiloop.") if not m.ispkg}
    assert not modules - listed, sorted(modules - listed)
