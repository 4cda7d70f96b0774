"""``hsiloop demo``: the thesis' configurations A and B, empty and occupied.

Until the study workflow lands, the demo shows what the model library can say
on its own: the natural frequency and damping ratio of each configuration,
empty and occupied by the thesis' fitted occupants, and their accelerances.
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
    logger.info("demo wrote %d files to %s", len(files), out)
    return text, files
