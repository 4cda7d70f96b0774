"""Tables (CSV and Markdown), figures (PNG) and posteriors (netCDF) of one study, written atomically."""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..inference import save_netcdf
from ..inference.plots import geweke_plot, pair_plot, plain, png, predictive_plot, subplots
from ..inference.tables import distribution_parameters
from ..io import atomic_write_bytes, atomic_write_text
from ..models import ClosedLoop
from ..serviceability import measure_unit
from .config import POSTERIOR_FILE_DRAWS
from .pipeline import StudyResult
from .schema import file_name
from .summary_types import (
    CrowdSummary,
    ModelSummary,
    ModeSummary,
    ParameterSummary,
    ServiceabilityCase,
    StudySummary,
    ValueWithError,
)

__all__ = ["StudyFiles", "Table", "write_study_outputs"]


@dataclass(frozen=True)
class Table:
    """A titled table with a header row, written as CSV and as Markdown.

    Parameters
    ----------
    title : str
        Shown above the table.
    header : list of str
        The column names.
    rows : list of list
        The cells (numbers, strings, None).
    """

    title: str
    header: list[str]
    rows: list[list]

    def csv(self) -> str:
        """The table as CSV text (a header row, then the rows)."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(self.header)
        writer.writerows([[_cell(v) for v in row] for row in self.rows])
        return buf.getvalue()

    def markdown(self) -> str:
        """The table as a Markdown table under its bold title."""
        lines = [f"**{self.title}**", "", "| " + " | ".join(self.header) + " |", "|" + "---|" * len(self.header)]
        lines += ["| " + " | ".join(_cell(v) for v in row) + " |" for row in self.rows]
        return "\n".join(lines) + "\n"


def _cell(v) -> str:
    if v is None:  # not computable (a prior-sensitivity change whose posterior the box cuts)
        return "–"
    if isinstance(v, float):
        if not np.isfinite(v):
            return str(v)
        return f"{v:.4g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.3e}"
    if isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(x, float) for x in v):
        return f"({_cell(v[0])}, {_cell(v[1])})"
    return str(v)


@dataclass
class StudyFiles:
    """Paths (relative to the output folder) of what was written for one study, by kind.

    Parameters
    ----------
    tables : dict of str to Table
        The tables by file name.
    figures, posteriors : dict of str to str
        Figure and netCDF paths by name.
    written : list of str
        Every file written.
    """

    tables: dict[str, Table] = field(default_factory=dict)
    figures: dict[str, str] = field(default_factory=dict)
    posteriors: dict[str, str] = field(default_factory=dict)
    written: list[str] = field(default_factory=list)


def _parameter_table(title: str, parameters: dict[str, ParameterSummary]) -> Table:
    rows = [[name, p.mean, p.sd, list(p.hdi_95), p.ess_bulk, p.rhat, p.geweke_z] for name, p in parameters.items()]
    return Table(title, ["parameter", "mean", "sd", "95 % HPD", "ESS (bulk)", "R-hat", "|Geweke z|"], rows)


def _blank(value: float | None) -> float | str:
    return "" if value is None else value


def _part(parts: dict[str, ValueWithError], key: str) -> float | str:
    entry = parts.get(key)
    return "–" if entry is None or entry.value is None else entry.value


def _mode_rows(model: str, modes: Sequence[ModeSummary], label: str = "") -> list[list]:
    return [
        [
            model,
            f"{label}{i + 1}" if label else i + 1,
            mode.frequency_hz.mean,
            list(mode.frequency_hz.hdi_95),
            100 * mode.damping_ratio.mean,
            [100 * x for x in mode.damping_ratio.hdi_95],
        ]
        for i, mode in enumerate(modes)
    ]


def _tables(summary: StudySummary, result: StudyResult) -> dict[str, Table]:
    study = result.prepared.study
    tables: dict[str, Table] = {}
    prior_rows = []
    prior = result.prepared.structure_prior
    for key, dist in prior.blocks.items():
        prior_rows.append(
            [
                key,
                type(dist).__name__,
                ", ".join(f"{k}={v:g}" for k, v in distribution_parameters(dist).items()),
                prior.sources.get(key, ""),
            ]
        )
    tables["structure_priors"] = Table(
        "Priors of the empty structure (the layout of Table 3.1) and where each came from",
        ["parameter", "distribution", "values", "source"],
        prior_rows,
    )
    occupant_rows = []
    for name, pm in result.prepared.models.items():
        for key, dist in pm.occupant_prior.blocks.items():
            occupant_rows.append(
                [
                    name,
                    key,
                    type(dist).__name__,
                    ", ".join(f"{k}={v:g}" for k, v in distribution_parameters(dist).items()),
                    pm.occupant_prior.sources.get(key, ""),
                ]
            )
        for d in pm.occupant_prior.derived:
            occupant_rows.append(
                [
                    name,
                    d.label,
                    type(d.distribution).__name__,
                    ", ".join(f"{k}={v:g}" for k, v in distribution_parameters(d.distribution).items()),
                    f"derived prior ({pm.occupant_prior.description})",
                ]
            )
    tables["occupant_priors"] = Table(
        "Priors of the candidate occupant models and where each came from",
        ["model", "parameter", "distribution", "values", "source"],
        occupant_rows,
    )
    tables["structure_posterior"] = _parameter_table("Empty structure: posterior moments", summary.structure.parameters)
    calibrated = summary.calibrated()
    for name, m in calibrated.items():
        tables[f"posterior_{name}"] = _parameter_table(
            f"{name}: posterior moments (the layout of Tables 4.5, 4.7, 4.9-4.10, 4.15)", m.parameters
        )
    rows: list[list] = []
    for name, any_model in summary.models.items():
        if not isinstance(any_model, ModelSummary) or not any_model.log_evidence:
            rows.append([name, any_model.condition, "failed", "", "", "", "", "", "", "", ""])
            continue
        for method, e in any_model.log_evidence.items():
            parts = e.log_prior_mass_parts or {}
            rows.append(
                [
                    name,
                    any_model.condition,
                    method,
                    e.value,
                    e.error,
                    e.value_thesis_normalisation,
                    e.value_renormalised,
                    *(_part(parts, k) for k in ("stability", "derived", "constraints")),
                    e.log_prior_mass,
                    e.n_evaluations,
                ]
            )
    tables["evidence"] = Table(
        f"Log-evidence of each candidate (the layout of Table 4.11; the study reads it {summary.evidence_normalisation}). "
        "The two readings differ by the log prior mass; its parts, each alone: the stable share of the prior, the "
        "derived priors' normalising constant, the share inside the constraints' bounds (– where a model has none)",
        [
            "model",
            "condition",
            "method",
            "ln Z",
            "error",
            "ln Z, thesis' reading",
            "ln Z, renormalised",
            "ln mass: stability",
            "ln mass: derived priors",
            "ln mass: constraints",
            "ln mass: all together",
            "evaluations",
        ],
        rows,
    )
    for condition, sel in summary.model_selection.items():
        order = sel.order
        if len(order) < 2:
            continue
        matrix = summary.bayes_factors_2lnK
        tables[f"bayes_factors_{condition}"] = Table(
            f"2 ln K, condition {condition} (rows over columns; the layout of Table 4.12)",
            ["model (i) \\ model (j)", *order[1:]],
            [
                [row, *[(matrix[row][col] if j > i else "") for j, col in enumerate(order[1:], start=1)]]
                for i, row in enumerate(order[:-1])
            ],
        )
        tables[f"interpretation_{condition}"] = Table(
            f"Kass-Raftery reading, condition {condition} (the layout of Table 4.13)",
            ["numerator", "denominator", "2 ln K", "evidence against the denominator"],
            [[x.numerator, x.denominator, x.two_ln_k, x.label] for x in sel.interpretation or ()],
        )
    rows = []
    for condition, sel in summary.model_selection.items():
        ranking = sel.prediction or {}
        heldout, loo = ranking.get("heldout_d3"), ranking.get("loo")
        first = heldout or loo
        for name in first.order if first is not None else ():
            h = heldout.models[name] if heldout else None
            loo_score = calibrated[name].predictive_scores.loo
            rows.append(
                [
                    name,
                    condition,
                    *((h.elpd, h.se, h.difference_from_best, h.difference_se) if h else ("", "", "", "")),
                    *(
                        (loo_score.elpd, loo_score.se, _blank(loo_score.p_eff), _blank(loo_score.max_pareto_k))
                        if loo_score
                        else ("", "", "", "")
                    ),
                    calibrated[name].ppc_coverage,
                ]
            )
    if rows:
        tables["predictive_scores"] = Table(
            "Predictive scores (nats, higher is better): log score of the held-out hits D3 under each posterior, and "
            "PSIS-LOO on the calibration hits; differences from the condition's best, paired over points. The coverage "
            "of the 95 % band is a diagnostic, not a ranking",
            [
                "model",
                "condition",
                "D3 elpd",
                "se",
                "behind best",
                "se of difference",
                "LOO elpd",
                "LOO se",
                "p_loo",
                "max Pareto k",
                "D3 inside 95 % band",
            ],
            rows,
        )
    for condition, sel in summary.model_selection.items():
        sensitivity = sel.prior_sensitivity
        if not sensitivity:
            continue
        factors = list(sensitivity)
        scope = next(iter(sensitivity.values())).scope
        scaled = (
            "every prior width of the occupants (controllers' boxes, bodies' and masses' priors, derived priors)"
            if scope == "occupants"
            else "the controllers' uniform prior widths (Table 4.3)"
        )
        tables[f"prior_sensitivity_{condition}"] = Table(
            f"Change of 2 ln K when {scaled} are scaled, condition {condition} "
            "(– where a model's scaled evidence cannot be told: a box too narrow to hold its posterior draws, or "
            "neither those draws nor new ones could tell; summary.json gives each change's error and method)",
            ["numerator", "denominator", "2 ln K", *(f"change at x{f}" for f in factors)],
            [
                [
                    x.numerator,
                    x.denominator,
                    x.two_ln_k,
                    *(sensitivity[f].change_2lnK[x.numerator][x.denominator] for f in factors),
                ]
                for x in sel.interpretation or ()
            ],
        )
    rows = _mode_rows("empty", summary.structure.modes)
    for name, m in calibrated.items():
        rows += _mode_rows(name, m.occupied_modes) + _mode_rows(name, m.occupant_modes, "occupant ")
    tables["modes"] = Table(
        "Natural frequency and damping ratio, empty and occupied (cf. Table 1.1); structural modes "
        "followed from the empty ones by continuation, the occupants' own modes labelled 'occupant'",
        ["model", "mode", "frequency [Hz]", "95 % HPD [Hz]", "damping ratio [%]", "95 % HPD [%]"],
        rows,
    )
    if summary.groups:
        tables["groups"] = Table(
            "Groups predicted from individual posteriors (eq. 4.2)",
            ["group", "members", "points", "inside the 95 % band"],
            [[g, " + ".join(v.members), v.n_points, v.ppc_coverage] for g, v in summary.groups.items()],
        )
    del study
    return tables


def _frf_figure(result: StudyResult, best: dict[str, str]) -> bytes:
    """Measured |H1| of every condition (D2) with the posterior-mean model (Figure 4.1)."""
    fig, ax = subplots(figsize=(7.0, 4.2), dpi=100)
    prepared = result.prepared
    for i, (name, cond) in enumerate(prepared.conditions.items()):
        frf = cond.frfs[cond.first("D2")]
        obs = cond.observations[cond.first("D2")]
        lo, hi = obs.omega_rad_s.min(), obs.omega_rad_s.max()
        pad = 0.5 * (hi - lo)
        keep = (frf.omega_rad_s >= max(lo - pad, 0)) & (frf.omega_rad_s <= hi + pad)
        ax.plot(
            frf.omega_rad_s[keep],
            np.abs(frf.h1[keep]),
            ".",
            ms=3,
            color=f"C{i}",
            label=plain(f"{name}: measured H1 (D2)"),
        )
        fit = result.structure if name == prepared.study.structure.condition else result.models.get(best.get(name, ""))
        if fit is not None:
            theta = fit.model_means()
            s = frf.s[keep]
            ax.plot(
                frf.omega_rad_s[keep],
                np.abs(fit.model.evaluate(s, theta)),
                "-",
                lw=1,
                color=f"C{i}",
                label=plain(f"{name}: {'structure' if fit is result.structure else best[name]} (posterior mean)"),
            )
    ax.set_yscale("log")
    ax.set_xlabel("angular frequency ω [rad/s]")
    ax.set_ylabel("|accelerance| [1/kg]")
    ax.set_title("Empty and occupied FRFs (cf. Figure 4.1)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return png(fig)


def _apparent_mass_figure(result: StudyResult, condition: str) -> bytes | None:
    """Each candidate's apparent mass H(s) over the band, 95 % band of its posterior, and the measured one.

    Why two models can be hard to tell apart: where their apparent masses
    coincide over the fitted band, so do their FRFs (eq. 2.8). The measured
    apparent mass is 1 / TF - 1 / G from D2 with the empty structure's
    posterior mean in G.
    """
    names = [m.name for m in result.prepared.study.models if m.condition == condition and m.name in result.models]
    if len(names) < 2:
        return None
    cond = result.prepared.conditions[condition]
    obs = cond.observations[cond.first("D2")]
    omega = obs.omega_rad_s
    s = obs.s
    fig, (top, bottom) = subplots(2, 1, figsize=(7.0, 6.0), dpi=100, sharex=True)
    rng = np.random.default_rng(0)
    for i, name in enumerate(names):
        r = result.models[name]
        spec = result.prepared.models[name].spec
        if not isinstance(r.model, ClosedLoop):  # a condition's candidates are occupied structures
            continue
        occupant = r.model.occupants[spec.occupant_name]
        cols = [j for j, n in enumerate(r.names) if n.startswith(spec.occupant_name + ".")]
        draws = r.samples()[rng.choice(r.samples().shape[0], min(400, r.samples().shape[0]), replace=False)][:, cols]
        h = occupant.evaluate(s, draws, check=False)
        for ax, values in ((top, np.abs(h)), (bottom, np.degrees(np.angle(h)))):
            lo, mid, hi = np.quantile(values, [0.025, 0.5, 0.975], axis=0)
            ax.fill_between(omega, lo, hi, color=f"C{i}", alpha=0.25)
            ax.plot(omega, mid, color=f"C{i}", lw=1.2, label=plain(name))
    structure = result.structure
    theta = structure.model_means()
    g = structure.model.evaluate(s, theta)
    measured = 1.0 / obs.values - 1.0 / g
    top.plot(omega, np.abs(measured), "k.", ms=4, label="measured (D2): 1/TF - 1/G")
    bottom.plot(omega, np.degrees(np.angle(measured)), "k.", ms=4)
    # Axes around the measured apparent mass: a candidate that cannot reach it
    # (a PD, whose phase is that of a mass plus a damper of either sign) shows as
    # a band off the chart.
    magnitude, phase = np.abs(measured), np.degrees(np.angle(measured))
    top.set_yscale("log")
    top.set_ylim(0.3 * magnitude.min(), 3.0 * magnitude.max())
    bottom.set_ylim(phase.min() - 45.0, phase.max() + 45.0)
    top.set_ylabel("|H| [kg]")
    bottom.set_ylabel("phase of H [deg]")
    bottom.set_xlabel("s = iω (+ 1/τ); ω [rad/s]")
    top.set_title(plain(f"Apparent mass of each candidate (95 % band), {condition}"), fontsize=10)
    top.legend(fontsize=7)
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return png(fig)


def _crowd_modes_figure(crowd: CrowdSummary) -> bytes:
    """Each occupied mode's frequency and damping ratio against the number of people, with 95 % bands."""
    fig, (top, bottom) = subplots(2, 1, figsize=(7.0, 6.0), dpi=100, sharex=True)
    n = [s.n_people for s in crowd.sizes]
    for r, empty in enumerate(crowd.empty_modes):
        for ax, key, factor in ((top, "frequency_hz", 1.0), (bottom, "damping_ratio", 100.0)):
            bands = [getattr(s.modes[r], key) for s in crowd.sizes]
            mid = [factor * b.median for b in bands]
            lo = [factor * b.interval_95[0] for b in bands]
            hi = [factor * b.interval_95[1] for b in bands]
            start = factor * getattr(empty, key)
            ax.plot([0, *n], [start, *mid], "o-", color=f"C{r % 10}", ms=3, label=f"mode {r + 1}")
            ax.fill_between(n, lo, hi, color=f"C{r % 10}", alpha=0.2)
    top.set_ylabel("natural frequency [Hz]")
    bottom.set_ylabel("damping ratio [%]")
    bottom.set_xlabel("people in the crowd")
    top.set_title(plain(f"Occupied modes against crowd size: {crowd.who}"), fontsize=9)
    top.legend(fontsize=7)
    fig.tight_layout()
    return png(fig)


def _serviceability_history_figure(name: str, case: ServiceabilityCase) -> bytes | None:
    """A transient case's acceleration over time, each model's median and 95 % band, occupied and as mass only."""
    rows = [(model, c.history) for model, c in case.models.items() if c.history is not None]
    if not rows:
        return None
    fig, axes = subplots(len(rows), 1, figsize=(7.5, 2.2 * len(rows) + 0.6), dpi=100, squeeze=False, sharex=True)
    for ax, (model, h) in zip(axes[:, 0], rows):
        t = np.asarray(h.time_s)
        for band, color, label in ((h.mass_only, "C3", "mass only"), (h.occupied, "C0", "occupied")):
            if band is None:
                continue
            ax.fill_between(t, band.lower, band.upper, color=color, alpha=0.25, lw=0)
            ax.plot(t, band.median, color=color, lw=1, label=f"{label} (median, 95 % band)")
        ax.set_ylabel(plain(f"{case.weighting or ''} a [m/s^2]".strip()))
        ax.set_title(plain(f"{name}: {model}"), fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time from the force's start [s]")
    fig.tight_layout()
    return png(fig)


def _serviceability_figure(name: str, case: ServiceabilityCase) -> bytes | None:
    """Each model's measure (median and 95 % interval), occupied and as mass only, against the limit."""
    rows = list(case.models.items())
    if not rows:
        return None
    fig, ax = subplots(figsize=(7.0, 0.6 * len(rows) + 1.6), dpi=100)
    for i, (model, c) in enumerate(rows[::-1]):
        for offset, key, color, label in (
            (0.12, "occupied", "C0", "occupied"),
            (-0.12, "mass_only", "C3", "mass only"),
        ):
            e = getattr(c, key)
            if e is None:
                continue
            lo, hi = e.interval_95
            ax.plot([lo, hi], [i + offset, i + offset], color=color, lw=3, label=label if i == 0 else None)
            ax.plot([e.median], [i + offset], "o", color=color, ms=5)
    ax.axvline(case.limit, color="k", ls="--", lw=1, label="limit")
    ax.set_yticks(range(len(rows)), [plain(m) for m, _ in rows[::-1]])
    unit = measure_unit(case.measure or "")
    label = f"{case.weighting or ''} {case.measure}" + (f" [{unit}]" if unit else "")
    ax.set_xlabel(plain(label.strip()))
    ax.set_title(plain(f"{name}: median and 95 % interval over posterior draws"), fontsize=9)
    ax.grid(alpha=0.3, axis="x")
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return png(fig)


def _crowd_frf_figure(crowd: CrowdSummary) -> bytes | None:
    frf = crowd.frf
    if frf is None:
        return None
    fig, ax = subplots(figsize=(7.0, 4.2), dpi=100)
    f = frf.frequency_hz
    ax.semilogy(f, frf.abs_empty, color="k", lw=1, label="empty")
    ax.fill_between(f, frf.abs_lower_95, frf.abs_upper_95, color="C0", alpha=0.3, label="occupied, 95 % band")
    ax.semilogy(f, frf.abs_median, color="C0", lw=1, label="occupied, median")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(plain(f"|accelerance| {frf.output} / {frf.input} [1/kg]"))
    ax.set_title(plain(f"The largest crowd ({crowd.sizes[-1].n_people} people)"), fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return png(fig)


def _bayes_figure(summary: StudySummary) -> bytes | None:
    selections = [(c, s) for c, s in summary.model_selection.items() if len(s.order) > 1]
    if not selections:
        return None
    fig, axes = subplots(1, len(selections), figsize=(6.5 * len(selections), 3.8), dpi=100, squeeze=False)
    for ax, (condition, sel) in zip(axes[0], selections):
        best = sel.order[0]
        values = [summary.bayes_factors_2lnK[best][m] for m in sel.order]
        ax.barh([plain(m) for m in sel.order[::-1]], values[::-1], color="C0")
        for x, level in ((2, "positive"), (6, "strong"), (10, "very strong")):
            ax.axvline(x, color="k", lw=0.6, ls="--")
            ax.text(x, len(values) - 0.5, level, fontsize=7, rotation=90, va="top")
        ax.set_xscale("symlog", linthresh=10)
        ax.set_xlabel(plain(f"2 ln K of {best} over each model"))
        ax.set_title(plain(f"Model selection, condition {condition}"))
    fig.tight_layout()
    return png(fig)


def write_study_outputs(result: StudyResult, summary: StudySummary, folder: Path, relative_to: Path) -> StudyFiles:
    """Write the study's tables, figures and netCDF posteriors under ``folder``.

    Parameters
    ----------
    result : StudyResult
        The study's results.
    summary : StudySummary
        Its summary.
    folder : pathlib.Path
        The study's output folder.
    relative_to : pathlib.Path
        The paths in the returned StudyFiles are relative to this folder.

    Returns
    -------
    StudyFiles
    """
    files = StudyFiles()
    for sub in ("tables", "figures", "posteriors"):
        (folder / sub).mkdir(parents=True, exist_ok=True)

    def rel(path: Path) -> str:
        files.written.append(str(path.relative_to(relative_to)))
        return str(path.relative_to(relative_to))

    files.tables = _tables(summary, result)
    for key, table in files.tables.items():
        for suffix, text in (("csv", table.csv()), ("md", table.markdown())):
            path = folder / "tables" / f"{file_name(key)}.{suffix}"
            atomic_write_text(path, text)
            rel(path)
    best = {c: s.order[0] for c, s in summary.model_selection.items()}
    figures: dict[str, bytes | None] = {
        "frf_empty_vs_occupied": _frf_figure(result, best),
        "bayes_factors": _bayes_figure(summary),
    }
    for condition in summary.model_selection:
        figures[f"apparent_mass_{condition}"] = _apparent_mass_figure(result, condition)
    fits = {"structure": result.structure, **result.models}
    for name, r in fits.items():
        label = "empty structure" if name == "structure" else name
        # An occupied model's pairs: its occupant's parameters and the error model's; its structure's
        # parameters (priors from the empty structure) are in the tables. A 12-parameter model's full grid
        # was 144 panels, most of the time the outputs took.
        shown = [i for i, n in enumerate(r.names) if name == "structure" or not n.startswith("structure.")]
        what = "posterior samples" if name == "structure" else "posterior samples (occupant and error model)"
        figures[f"pair_{name}"] = pair_plot(
            r.samples()[:, shown], [r.names[i] for i in shown], title=f"{label}: {what}"
        )
        figures[f"geweke_{name}"] = geweke_plot(r.mcmc.samples, r.names, title=f"{label}: Geweke z-scores")
        figures[f"ppc_{name}"] = predictive_plot(
            r.predictive, title=f"{label}: predictive check on D3, {100 * r.predictive.coverage:.0f} % inside"
        )
    for name, g in result.groups.items():
        figures[f"group_{name}"] = predictive_plot(
            g.check,
            title=f"{name} predicted from {' + '.join(g.members)}: "
            f"{100 * g.check.coverage:.0f} % inside (cf. Figure 4.22)",
        )
    if summary.crowd is not None:
        figures["crowd_modes"] = _crowd_modes_figure(summary.crowd)
        figures["crowd_frf"] = _crowd_frf_figure(summary.crowd)
    for name, case in (summary.serviceability or {}).items():
        figures[f"serviceability_{name}"] = _serviceability_figure(name, case)
        figures[f"serviceability_history_{name}"] = _serviceability_history_figure(name, case)
    for key, data in figures.items():
        if data is None:
            continue
        path = folder / "figures" / f"{file_name(key)}.png"
        atomic_write_bytes(path, data)
        files.figures[key] = rel(path)
    max_draws = result.prepared.study.outputs.get("posterior_draws", POSTERIOR_FILE_DRAWS)
    for name, r in fits.items():
        path = folder / "posteriors" / f"{file_name(name)}.nc"
        # Thinned to what the diagnostics and the predictive scores need ([outputs] posterior_draws = "all": every
        # draw, in full precision); a thinned file keeps the pointwise log-likelihood (the bulk of it, for PSIS-LOO)
        # in single precision, 7 digits of terms of order 1-100.
        idata = r.inference_data(max_draws=max_draws)
        if max_draws is not None and "log_likelihood" in idata.groups():
            pointwise = idata["log_likelihood"]
            for variable in list(pointwise.data_vars):
                pointwise[variable] = pointwise[variable].astype(np.float32)
        save_netcdf(idata, path)
        files.posteriors[name] = rel(path)
    return files


def table_markdown(tables: Sequence[Table]) -> str:
    """Several tables as one Markdown document.

    Parameters
    ----------
    tables : sequence of Table
        The tables, in order.

    Returns
    -------
    str
    """
    return "\n".join(t.markdown() for t in tables)


__all__.append("table_markdown")
