"""``report.html``: one page per run of one or more studies, its figures linked from the run's folder."""

from __future__ import annotations

import html
from pathlib import Path
from urllib.parse import quote

from ..serviceability import measure_unit
from .outputs import StudyFiles, Table
from .summary_types import Exceedance, ModelSummary, RunSummary, ServiceabilityCase, StudySummary
from .verdict import condition_verdict

__all__ = ["render_report"]

_STYLE = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222;line-height:1.45}
h1{border-bottom:2px solid #2a6;padding-bottom:.2em}h2{margin-top:2em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:.6em 0 1.4em;font-size:.88em}th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right}
th{background:#f2f2f2}td.t{text-align:left}td:first-child,th:first-child{text-align:left}caption{text-align:left;font-weight:600;padding:.3em 0}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #ddd}figcaption{font-size:.85em;color:#555}
.verdict{background:#eef8f1;border-left:4px solid #2a6;padding:.6em 1em}.warn{background:#fff4e5;border-left:4px solid #e90;padding:.6em 1em}
code{background:#f4f4f4;padding:0 .2em}
"""


def _esc(x) -> str:
    return html.escape(str(x))


def _table(t: Table) -> str:
    from .outputs import _cell

    head = "".join(f"<th>{_esc(h)}</th>" for h in t.header)

    def cell(v) -> str:
        text = _cell(v)
        numeric = isinstance(v, (int, float)) or (
            isinstance(v, (list, tuple)) and all(isinstance(x, (int, float)) for x in v)
        )
        return f"<td>{_esc(text)}</td>" if numeric else f'<td class="t">{_esc(text)}</td>'

    body = "".join("<tr>" + "".join(cell(v) for v in row) + "</tr>" for row in t.rows)
    return f"<table><caption>{_esc(t.title)}</caption><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _serviceability_section(cases: dict[str, ServiceabilityCase], out_dir: Path, figures: dict) -> list[str]:
    """The load cases' table: each model's measure (median, 95 % interval), P(exceed) and verdict, beside mass only."""
    if not cases:
        return []

    def cells(e: Exceedance | None) -> str:
        if e is None:
            return "<td colspan='3'>no mass known</td>"
        lo, hi = e.interval_95
        return (
            f"<td>{e.median:.3g} [{lo:.3g}, {hi:.3g}]</td>"
            f"<td>{100 * e.probability:.1f} ± {100 * e.standard_error:.1f} %</td><td>{_esc(e.verdict)}</td>"
        )

    out = [
        "<h3>Serviceability</h3>",
        (
            "<p>Each load case on each model's occupied structure over its posterior draws, and on the same "
            "structure draws with the occupant as its mass only (the usual design assumption). P is the share of "
            "draws above the limit, with its Monte Carlo error; a case meets its limit when P is below the risk "
            "allowed by more than two errors, exceeds it when P is above one minus the risk by as much, and "
            "otherwise the verdict is 'cannot tell'. Limits and load factors are the study's, as cited.</p>"
        ),
    ]
    for name, case in cases.items():
        unit = measure_unit(case.measure or "")
        what = f"{case.weighting or ''} {case.measure or ''}".strip() + (f" [{unit}]" if unit else "")
        rows = "".join(
            f"<tr><td>{_esc(model)}</td>{cells(m.occupied)}{cells(m.mass_only)}</tr>"
            for model, m in case.models.items()
        )
        rows += "".join(
            f"<tr><td>{_esc(model)}</td><td colspan='6'>{_esc(reason)}</td></tr>"
            for model, reason in case.failures.items()
        )
        out += [
            (
                f"<table><caption>{_esc(name)}: {_esc(what)} against {case.limit:.3g}"
                f"{' (' + _esc(case.source) + ')' if case.source else ''}</caption><thead><tr><th>model</th>"
                "<th>occupied</th><th>P(exceed)</th><th>verdict</th><th>mass only</th><th>P(exceed)</th>"
                f"<th>verdict</th></tr></thead><tbody>{rows}</tbody></table>"
            ),
            _figure(out_dir, figures.get(f"serviceability_{name}"), f"{name}: the measure against its limit"),
            _figure(
                out_dir,
                figures.get(f"serviceability_history_{name}"),
                f"{name}: the acceleration over time, median and 95 % band over the draws",
            ),
        ]
    return out


def _fmt(value: float | None, spec: str) -> str:
    return "–" if value is None else format(value, spec)


def _figure(out_dir: Path, path: str | None, caption: str) -> str:
    # The figure files are shared, not embedded twice: the report links them relative to its folder (a
    # standalone copy needs the folder with it).
    if not path or not (out_dir / path).is_file():
        return ""
    return (
        f'<figure><img alt="{_esc(caption)}" src="{_esc(quote(Path(path).as_posix()))}">'
        f"<figcaption>{_esc(caption)} (file <code>{_esc(path)}</code>)</figcaption></figure>"
    )


def _verdict(summary: StudySummary) -> str:
    parts = []
    for condition, sel in summary.model_selection.items():
        verdict = condition_verdict(summary, condition)
        if verdict is None:
            continue
        best = verdict.evidence_best
        p = sel.posterior_probability[best]
        text = " ".join(_esc(x) for x in verdict.sentences())
        parts.append(
            f"On condition <b>{_esc(condition)}</b>: {text} Posterior probability of "
            f"{_esc(best)} {p:.3f} with equal prior probabilities ({_esc(sel.method)} evidence)."
        )
        other = sel.other_normalisation
        if other:
            ob = other.best_over_next
            reading = (
                "the thesis' reading of the stability constraint (prior not renormalised)"
                if other.normalisation == "thesis"
                else "the renormalised reading (prior renormalised over the stable and constrained region)"
            )
            parts.append(
                f"&nbsp;&nbsp;Under {reading} "
                f"the order is {_esc(' > '.join(other.order))}: {_esc(other.order[0])} by 2 ln K = "
                f"{ob.two_ln_k:.1f} (<i>{_esc(ob.label)}</i>). The two readings differ by each model's log "
                "prior mass: the share of its prior inside the stable region and inside its constraints and "
                "derived priors (table of evidences, column by column)."
            )
    if not parts:
        return ""
    return '<p class="verdict">' + "<br>".join(parts) + "</p>"


def _warnings(summary: StudySummary) -> str:
    items = [_esc(w) for w in summary.warnings]
    for name, m in summary.calibrated().items():
        if m.evidence_methods_agree is False:
            values = ", ".join(f"{k} {v.value:.2f} ± {v.error:.2g}" for k, v in m.log_evidence.items())
            items.append(f"{_esc(name)}: the two evidence methods disagree ({_esc(values)})")
    if not items:
        return ""
    return '<div class="warn"><b>Read with care:</b><ul>' + "".join(f"<li>{i}</li>" for i in items) + "</ul></div>"


def _study_section(out_dir: Path, name: str, summary: StudySummary, files: StudyFiles) -> str:
    t, f = files.tables, files.figures
    conditions = "".join(
        f"<tr><td>{_esc(c)}</td><td>{v.n_points}</td><td>{v.band_rad_s[0]:.2f}–{v.band_rad_s[1]:.2f}</td>"
        f"<td>{_esc(v.exponential_tau_s if v.exponential_tau_s is not None else 'none')}</td>"
        f'<td class="t">{_esc("; ".join(v.sources))}</td></tr>'
        for c, v in summary.conditions.items()
    )
    out = [
        f"<h2>Study: {_esc(name)}</h2>",
        f"<p>{_esc(summary.description)}</p>" if summary.description else "",
        _verdict(summary),
        _warnings(summary),
        "<h3>What was measured</h3>",
        (
            "<p>Each condition has impact tests in three roles: D1 for the preliminary fit, D2 for the calibration, D3 held "
            "out for the predictive check; a role may hold several hits. The FRF points used are those in the band "
            f"below. Variability between hits: {_esc(summary.between_hits)}.</p>"
        ),
        (
            "<table><caption>Conditions</caption><thead><tr><th>condition</th><th>points per record</th><th>band [rad/s]</th>"
            f"<th>exponential window τ [s]</th><th>records</th></tr></thead><tbody>{conditions}</tbody></table>"
        ),
        _figure(out_dir, f.get("frf_empty_vs_occupied"), "Measured FRFs (D2) and the posterior-mean models"),
        "<h3>The empty structure</h3>",
        _table(t["structure_priors"]),
        _table(t["structure_posterior"]),
        _figure(out_dir, f.get("ppc_structure"), "Empty structure: predictive check on D3"),
        _figure(out_dir, f.get("pair_structure"), "Empty structure: posterior samples"),
        "<h3>Candidate occupant models</h3>",
        (
            "<p>Each candidate is calibrated with the empty structure's posterior as the prior of the structure's "
            f"parameters (eq. 2.11). Evidence normalisation: {_esc(summary.evidence_normalisation_note)}.</p>"
        ),
        _table(t["occupant_priors"]),
        _table(t["evidence"]),
    ]
    for key in t:
        if key.startswith(("bayes_factors_", "interpretation_", "prior_sensitivity_")):
            out.append(_table(t[key]))
    out.append(_figure(out_dir, f.get("bayes_factors"), "2 ln K of the best model over each candidate"))
    if "predictive_scores" in t:
        out += [
            (
                "<p>The evidence ranks the models by how well their priors predicted the calibration data, so it moves "
                "with prior widths; the log score of the held-out hits ranks their posteriors by how well they predict "
                "a new hit, and PSIS-LOO does the same on the calibration hits (a Pareto k above 0.7 marks an "
                "unreliable term). Both are proper scores: a model cannot score better by widening its band, which the "
                "coverage of the 95 % band rewards.</p>"
            ),
            _table(t["predictive_scores"]),
        ]
    for key in f:
        if key.startswith("apparent_mass_"):
            out.append(
                _figure(
                    out_dir,
                    f[key],
                    f"Apparent mass of each candidate over the fitted band, condition "
                    f"{key[len('apparent_mass_') :]}: models whose bands overlap the measured "
                    "points there cannot be told apart by these data",
                )
            )
    out += ["<h3>Occupied structure: natural frequency and damping</h3>", _table(t["modes"])]
    if "groups" in t:
        out += [
            "<h3>Groups of people</h3>",
            (
                "<p>Each group's FRF is predicted with the members' controllers in parallel (eq. 4.2), each from its "
                "own posterior, and compared with the group's three records, none of them used for fitting.</p>"
            ),
            _table(t["groups"]),
        ]
        out += [_figure(out_dir, f.get(f"group_{g}"), f"Group {g}: prediction and records") for g in summary.groups]
    if summary.crowd is not None:
        c = summary.crowd
        rows = "".join(
            f"<tr><td>{s.n_people}</td><td>{r + 1}</td><td>{m.frequency_hz.median:.3f} "
            f"[{m.frequency_hz.interval_95[0]:.3f}, {m.frequency_hz.interval_95[1]:.3f}]</td>"
            f"<td>{100 * m.damping_ratio.median:.2f} [{100 * m.damping_ratio.interval_95[0]:.2f}, "
            f"{100 * m.damping_ratio.interval_95[1]:.2f}]</td><td>{100 * m.mixed_share:.0f}</td></tr>"
            for s in c.sizes
            for r, m in enumerate(s.modes)
        )
        mixed = any(m.mixed_share > 0 for s in c.sizes for m in s.modes)
        out += [
            "<h3>The crowd</h3>",
            (
                f"<p>{_esc(c.who)}; {c.n_draws} draw(s). Each occupied mode is followed from its empty mode "
                "(one-to-one); medians and 95 % intervals over the draws. <em>Mixed</em> is the share of draws in "
                "which people's own poles lie within the mode's half-power band.</p>"
            ),
            (
                "<p><strong>Some modes are mixed with the people's own modes:</strong> there the structure and the "
                "bodies share the mode, and its frequency and damping ratio depend on how the root is followed "
                "(by up to a few per cent); read the FRF for those modes rather than the table.</p>"
                if mixed
                else ""
            ),
            (
                "<table><caption>Occupied modes by crowd size</caption><thead><tr><th>people</th><th>mode</th>"
                "<th>frequency [Hz]</th><th>damping ratio [%]</th><th>mixed [% of draws]</th></tr></thead>"
                f"<tbody>{rows}</tbody></table>"
            ),
            _figure(out_dir, f.get("crowd_modes"), "Occupied modes against crowd size"),
            _figure(out_dir, f.get("crowd_frf"), "The crowd's FRF"),
        ]
    out += _serviceability_section(summary.serviceability or {}, out_dir, f)
    out.append("<h3>Each model in detail</h3>")
    for model, m in summary.models.items():
        if not isinstance(m, ModelSummary):
            out.append(f"<h4>{_esc(model)}</h4><p>Calibration failed: {_esc(m.reason)}</p>")
            continue
        d = m.diagnostics
        out.append(
            f"<h4>{_esc(model)} ({_esc(m.occupant)} on condition {_esc(m.condition)})</h4>"
            f"<p>max |Geweke z| {_fmt(d.max_abs_geweke_z, '.2f')}, min ESS {_fmt(d.min_ess, '.0f')}, max R-hat "
            f"{_fmt(d.max_rhat, '.3f')}: {'converged' if d.converged else 'not converged'}; "
            f"{100 * m.ppc_coverage:.0f} % of the held-out points inside the 95 % predictive band.</p>"
        )
        out.append(_table(t[f"posterior_{model}"]))
        out += [
            _figure(out_dir, f.get(f"ppc_{model}"), f"{model}: predictive check on D3"),
            _figure(out_dir, f.get(f"pair_{model}"), f"{model}: posterior samples"),
            _figure(out_dir, f.get(f"geweke_{model}"), f"{model}: Geweke z-scores"),
        ]
    out.append(_figure(out_dir, f.get("geweke_structure"), "Empty structure: Geweke z-scores"))
    return "\n".join(x for x in out if x)


def render_report(out_dir: Path, summary: RunSummary, files: dict[str, StudyFiles]) -> str:
    """The HTML text of the report of every study in ``summary``.

    Parameters
    ----------
    out_dir : pathlib.Path
        The output folder (the figures are linked relative to it).
    summary : RunSummary
        The run's summary.
    files : dict of str to StudyFiles
        Each study's files.

    Returns
    -------
    str
    """
    versions = ", ".join(f"{k} {v}" for k, v in summary.software.items())
    body = [
        (
            f"<h1>hsiloop report</h1><p>Standing people modelled as feedback controllers (PD, PI, PID) and as "
            f"mass–spring–damper bodies, updated from impact tests by Bayesian inference and ranked by their "
            f"evidence. Studies: {_esc(', '.join(summary.studies))}. Numbers in <code>summary.json</code> "
            f"(schema version {summary.schema_version}).</p>"
        )
    ]
    for name, s in summary.studies.items():
        body.append(_study_section(out_dir, name, s, files[name]))
    body.append(f"<h2>Software</h2><p>{_esc(versions)}. Total run time {summary.total_run_time_s:.0f} s.</p>")
    return (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>hsiloop report</title>'
        f'<meta name="viewport" content="width=device-width,initial-scale=1"><style>{_STYLE}</style></head>'
        f"<body>{''.join(body)}</body></html>"
    )
