"""The command line: the demo writes real files, bad flags give exit 2 and one line."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from urllib.parse import unquote

import pytest

from hsiloop.cli import main


@pytest.mark.slow
def test_demo_runs_both_example_studies(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "configuration A:" in printed and "configuration B:" in printed and str(out / "report.html") in printed
    summary = json.loads((out / "summary.json").read_text())
    a, b = summary["studies"]["configuration A"], summary["studies"]["configuration B"]
    assert set(a["models"]) == {"PID", "PI", "PD", "SDOF body", "2DOF body"}
    assert set(b["groups"]) == {"P1+P2", "P1+P3", "P2+P3"}
    # PD can only remove damping: it cannot follow the PI person's records, and says so.
    pd = a["models"]["PD"]
    assert pd["status"] == "failed" and "preliminary fit on D1 failed" in pd["reason"]
    assert any(w.startswith("PD: failed") for w in a["warnings"])
    # Issue 10: every calibrated model of both studies converged, the chains extended as needed, but the 2DOF
    # body: since its own starts (2026-12-20) its fit on the PI person's records frees the upper stage, and the
    # chains converge neither at the example studies' 48,000 cap nor at 96,000 (README, "Where the figures come
    # from"); it must say so.
    for study in (a, b):
        assert study["structure"]["diagnostics"]["converged"]
        for name, m in study["models"].items():
            if m["status"] == "failed" or m["diagnostics"]["converged"]:
                continue
            assert name == "2DOF body", (name, m["diagnostics"]["reasons"])
            assert any(w.startswith("2DOF body: NOT CONVERGED") for w in study["warnings"]), study["warnings"]
    # The report links the figure files (not embedded since issue 13's lean outputs): every link resolves.
    html = (out / "report.html").read_text()
    links = re.findall(r'<img alt="[^"]*" src="([^"]+)"', html)
    assert len(links) >= 20 and all((out / unquote(link)).is_file() for link in links)


def test_bad_flag_exits_2_with_one_line():
    proc = subprocess.run(
        [sys.executable, "-m", "hsiloop.cli", "demo", "--bogus"], check=False, capture_output=True, text=True
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--bogus" in lines[0] and "Traceback" not in proc.stderr


def test_help_explains_the_demo():
    proc = subprocess.run([sys.executable, "-m", "hsiloop.cli", "--help"], check=False, capture_output=True, text=True)
    assert proc.returncode == 0 and "hsiloop demo" in proc.stdout
