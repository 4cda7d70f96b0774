"""``hsiloop demo``: the thesis end to end on its embedded example studies (configurations A and B)."""

from __future__ import annotations

import logging
import os
import textwrap
from importlib import resources

from .study import Study, parse_study, run_studies
from .study.summary_types import ModelSummary, RunSummary
from .study.verdict import condition_verdict

__all__ = ["EXAMPLES", "demo_text", "example_study", "run_demo"]

logger = logging.getLogger(__name__)

#: The shipped example studies (also in the repository's ``examples/``).
EXAMPLES = ("configuration_a.toml", "configuration_b.toml")


def example_study(name: str) -> Study:
    """One of the shipped example studies, parsed (``"configuration_a.toml"`` or ``"configuration_b.toml"``).

    Parameters
    ----------
    name : str
        The example's file name.

    Returns
    -------
    Study
    """
    text = resources.files("hsiloop.data").joinpath("examples", name).read_text(encoding="utf-8")
    return parse_study(text, f"examples/{name}")


def run_demo(
    out_dir: str | os.PathLike, *, resume: bool = False, progress: bool = True, workers: int | None = None
) -> RunSummary:
    """Run both example studies into ``out_dir``; returns the summary (``summary.json`` is its ``to_json()``).

    Parameters
    ----------
    out_dir : str or os.PathLike
        The output folder (created; one sub-folder per study).
    resume : bool
        Reuse the checkpoints of an earlier run in ``out_dir``.
    progress : bool
        Show progress (stderr).
    workers : int, optional
        Worker processes (default: one per core, at most the independent stages).

    Returns
    -------
    RunSummary
        The typed summary of both studies.
    """
    return run_studies([example_study(n) for n in EXAMPLES], out_dir, resume=resume, progress=progress, workers=workers)


def demo_text(summary: RunSummary) -> str:
    """A few lines per study: the winner and how strongly, the occupied modes, the groups, what to doubt.

    Parameters
    ----------
    summary : RunSummary
        A run's summary (as :func:`run_demo` returns it).

    Returns
    -------
    str
    """
    lines = []
    for name, s in summary.studies.items():
        lines.append(f"{name}:")
        lines.append(
            "  empty structure: "
            + ", ".join(f"{m.frequency_hz.mean:.3f} Hz / {100 * m.damping_ratio.mean:.2f} %" for m in s.structure.modes)
        )
        for condition in s.model_selection:
            verdict = condition_verdict(s, condition)
            if verdict is not None:
                lines.append("  " + textwrap.fill(verdict.text(), width=110, subsequent_indent="    "))
                lines.append(
                    f"    order by evidence {' > '.join(verdict.evidence_order)}"
                    + (f"; by prediction {' > '.join(verdict.prediction_order)}" if verdict.prediction_order else "")
                )
        for model, m in s.models.items():
            if not isinstance(m, ModelSummary):
                lines.append(f"  {model}: failed ({m.reason})")
                continue
            modes = ", ".join(
                f"{x.frequency_hz.mean:.3f} Hz / {100 * x.damping_ratio.mean:.2f} %" for x in m.occupied_modes
            )
            note = "" if m.diagnostics.converged else "  [NOT CONVERGED]"
            score = m.predictive_scores.heldout_d3
            scored = f"; D3 log score {score.elpd:.1f} ± {score.se:.1f}" if score else ""
            lines.append(
                f"  {model:<10} occupied: {modes}; {100 * m.ppc_coverage:.0f} % of D3 inside the 95 % band"
                f"{scored}{note}"
            )
        for group, g in s.groups.items():
            lines.append(f"  group {group}: {100 * g.ppc_coverage:.0f} % of its records inside the predicted 95 % band")
        for warning in s.warnings:
            lines.append(f"  warning: {warning}")
    lines.append(f"total {summary.total_run_time_s:.0f} s")
    return "\n".join(lines)
