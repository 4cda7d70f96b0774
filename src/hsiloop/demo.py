"""``hsiloop demo``: the thesis' configurations A and B, empty and occupied.

Until the study workflow lands, the demo shows what the model library and the
measurements can say on their own: the natural frequency and damping ratio of
each configuration, empty and occupied by the thesis' fitted occupants, their
accelerances, and H1 estimates from simulated impact tests against the model.
"""

from __future__ import annotations

import csv
import io
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .configurations import configuration_a, configuration_b
from .io import atomic_write_bytes, atomic_write_text
from .measurements import estimate_frf, simulate_hits, write_frf_csv
from .models import PD, PID, ClosedLoop, Mass, SDOFBody

__all__ = ["DemoCase", "demo_cases", "run_demo"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class DemoCase:
    """One condition of a configuration: a label and its closed loop."""

    configuration: str
    condition: str
    model: ClosedLoop


def demo_cases() -> list[DemoCase]:
    """The conditions the demo reports, with the thesis' parameter values."""
    cases = [
        DemoCase("A", "empty", configuration_a(None)),
        DemoCase("A", "PI (Table 4.5, model 2)", configuration_a()),
        DemoCase("A", "PID (Table 4.5, model 1)", configuration_a(PID(kp=35.1, td=0.015, ti=0.025))),
        DemoCase("A", "PD (Table 4.5, model 3)", configuration_a(PD(kp=37.1, td=0.0004))),
        DemoCase("A", "SDOF body 72 kg, 5 Hz, 40 %", configuration_a(SDOFBody.from_modal(72.0, 5.0, 0.4))),
        DemoCase("A", "72 kg mass only", configuration_a(Mass(m=72.0))),
        DemoCase("B", "empty", configuration_b()),
    ]
    for persons in (("P1",), ("P2",), ("P3",), ("P1", "P2"), ("P1", "P3"), ("P2", "P3")):
        cases.append(DemoCase("B", "+".join(persons) + " (PI, Table 4.15)", configuration_b(persons)))
    return cases


def _table(cases: list[DemoCase]) -> tuple[str, list[list[str]]]:
    rows = []
    for case in cases:
        modes = case.model.modes()
        for i, (f, z) in enumerate(zip(modes.natural_frequency_hz, modes.damping_ratio)):
            rows.append([case.configuration, case.condition, str(i + 1), f"{f:.3f}", f"{100 * z:.3f}"])
    header = ["configuration", "condition", "mode", "natural_frequency_hz", "damping_ratio_percent"]
    widths = [max(len(r[j]) for r in rows + [header]) for j in range(len(header))]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(lines), [header, *rows]


def _frf_csv(omega: np.ndarray, cases: list[DemoCase]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf)
    header = ["omega_rad_s", "frequency_hz"]
    columns = []
    for case in cases:
        label = f"{case.configuration}: {case.condition}"
        header += [f"{label} re [1/kg]", f"{label} im [1/kg]"]
        columns.append(case.model.frequency_response(omega))
    writer.writerow(header)
    for j, w in enumerate(omega):
        row = [f"{w:.6g}", f"{w / (2 * np.pi):.6g}"]
        for values in columns:
            row += [f"{values[j].real:.9g}", f"{values[j].imag:.9g}"]
        writer.writerow(row)
    return buf.getvalue()


def _figure(omega: np.ndarray, cases: list[DemoCase], title: str) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.5), dpi=110)
    for case in cases:
        ax.semilogy(omega, np.abs(case.model.frequency_response(omega)), label=case.condition,
                    lw=2.0 if case.condition == "empty" else 1.3)
    return _finish_accelerance_figure(fig, ax, title)


def _finish_accelerance_figure(fig, ax, title: str) -> bytes:
    """Axis labels, grid, legend; the figure as PNG bytes (and closed)."""
    import matplotlib.pyplot as plt

    ax.set_xlabel("angular frequency ω [rad/s]")
    ax.set_ylabel("|accelerance| [1/kg]")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def _virtual_lab(out: Path) -> tuple[str, list[Path]]:
    """Simulated impact tests of configuration A, empty and occupied, and their H1 against the model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = ["Virtual laboratory, configuration A (3 hits each, 1652 Hz -> 150 Hz, 28-38 rad/s):"]
    files: list[Path] = []
    fig, ax = plt.subplots(figsize=(7.5, 4.5), dpi=110)
    for label, model, tau, seed in (("empty", configuration_a(None), 2.0, 1), ("occupied, PI", configuration_a(), None, 2)):
        frf = estimate_frf(simulate_hits(model, seed=seed, label=f"configuration A {label}"), exponential_tau_s=tau,
                           force_window_s=0.2)
        obs = frf.select_band(28.0, 38.0)
        exact = model.evaluate(obs.s)
        error = float(np.max(np.abs(np.abs(obs.values) - np.abs(exact)) / np.abs(exact)))
        window = "no exponential window" if tau is None else (
            f"exponential window tau = {tau:g} s (adds {100 * frf.added_damping_ratio(5.26):.2f} % damping; model at s = i omega + 1/tau)")
        lines.append(f"  {label:<13} {obs.values.size} points, max |H1| error vs model {100 * error:.2f} %, {window}")
        omega = np.linspace(28.0, 38.0, 400)
        shift = 0.0 if tau is None else 1.0 / tau
        line, = ax.semilogy(omega, np.abs(model.evaluate(1j * omega + shift)), label=f"{label}: model")
        ax.semilogy(obs.omega_rad_s, np.abs(obs.values), "o", ms=3.5, color=line.get_color(), label=f"{label}: H1 of simulated hits")
        files.append(write_frf_csv(frf, out / f"virtual_lab_frf_configuration_a_{label.split(',')[0]}.csv"))
    png = _finish_accelerance_figure(fig, ax, "Configuration A: virtual-lab H1 against the generating model")
    files.append(atomic_write_bytes(out / "virtual_lab_configuration_a.png", png))
    return "\n".join(lines), files


def run_demo(out_dir: str | Path) -> tuple[str, list[Path]]:
    """Compute the demo, write its files into ``out_dir`` and return (table text, files)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cases = demo_cases()
    text, rows = _table(cases)
    buf = io.StringIO()
    csv.writer(buf).writerows(rows)
    files = [atomic_write_text(out / "modal_properties.csv", buf.getvalue())]
    for config, band in (("A", (20.0, 45.0)), ("B", (15.0, 32.0))):
        subset = [c for c in cases if c.configuration == config]
        omega = np.linspace(*band, 2001)
        files.append(atomic_write_text(out / f"frf_configuration_{config.lower()}.csv", _frf_csv(omega, subset)))
        files.append(
            atomic_write_bytes(
                out / f"frf_configuration_{config.lower()}.png",
                _figure(omega, subset, f"Configuration {config}: empty and occupied accelerance"),
            )
        )
    lab_text, lab_files = _virtual_lab(out)
    files += lab_files
    logger.info("demo wrote %d files to %s", len(files), out)
    return text + "\n\n" + lab_text, files
