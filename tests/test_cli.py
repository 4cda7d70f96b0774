"""The command line: the demo writes real files, bad flags give exit 2 and one line."""

from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np

from hsiloop.cli import main


def test_demo_writes_tables_and_figures(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "natural_frequency_hz" in printed and str(out) in printed
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(
        ["modal_properties.csv", "frf_configuration_a.csv", "frf_configuration_a.png", "frf_configuration_b.csv",
         "frf_configuration_b.png", "virtual_lab_configuration_a.png", "virtual_lab_frf_configuration_a_empty.csv",
         "virtual_lab_frf_configuration_a_occupied.csv"]
    )
    assert "max |H1| error vs model" in printed
    rows = list(csv.DictReader((out / "modal_properties.csv").open()))
    empty = next(r for r in rows if r["configuration"] == "A" and r["condition"] == "empty")
    pi = next(r for r in rows if r["configuration"] == "A" and r["condition"].startswith("PI"))
    assert abs(float(empty["natural_frequency_hz"]) - 5.26) < 0.005
    assert abs(float(pi["damping_ratio_percent"]) - 4.0) < 0.05
    assert (out / "frf_configuration_a.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    frf = np.loadtxt(out / "frf_configuration_a.csv", delimiter=",", skiprows=1)
    assert frf.shape[0] == 2001 and np.all(np.isfinite(frf))


def test_bad_flag_exits_2_with_one_line():
    proc = subprocess.run([sys.executable, "-m", "hsiloop.cli", "demo", "--bogus"], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--bogus" in lines[0] and "Traceback" not in proc.stderr


def test_help_explains_the_demo():
    proc = subprocess.run([sys.executable, "-m", "hsiloop.cli", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "hsiloop demo" in proc.stdout
