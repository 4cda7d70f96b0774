"""What a reader should doubt: warnings on the records, the priors and the results, each naming what it is about.

Two kinds: those the records and the study file show before anything runs
(:func:`input_doubts`, printed by ``hsiloop check`` and kept by
:func:`~hsiloop.study.prepare`), and those the results show
(:func:`result_doubts`). Both end in the summary's ``warnings``, the report's
"Read with care" and the command line's output.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from ..inference.distributions import Gamma
from ..inference.tables import PriorSpec
from ..measurements import Record
from ..measurements.checks import inspect_hit
from ..models.occupants import OCCUPANT_MODELS
from .summary_types import FailedModel, ModelSummary, Selection
from .verdict import TIE_N_SE

__all__ = [
    "MIN_PPC_COVERAGE",
    "NESTING_ALLOWANCE_NATS",
    "PEAK_DRIFT_LIMIT",
    "THESIS_BODY_FREQUENCY_PRIOR",
    "input_doubts",
    "nesting_doubts",
    "peak_drift",
    "result_doubts",
]

#: Below this fraction of held-out points inside the 95 % band, a model's predictions are doubtful.
MIN_PPC_COVERAGE = 0.8

#: Tables 4.6 and 4.8's prior on sqrt(k / m) as printed: Gamma(alpha 8.143, beta 1.429 per rad/s).
THESIS_BODY_FREQUENCY_PRIOR = (8.143, 1.429)

# A response whose last 5 % still holds more than this fraction of its peak amplitude was cut while ringing.
_RINGING_FRACTION = 0.01

#: Relative standard deviation of the hits' peak frequencies above which they drift between hits: on
#: virtual-lab records without drift the peaks agree to 0.01-0.07 per mille (noise), with the measured-like
#: preset's 0.2 % drift they spread by 0.7-3 per mille (configuration A, empty and occupied, 10 seeds each).
PEAK_DRIFT_LIMIT = 3e-4


def _peak_rad_s(omega: np.ndarray, values: np.ndarray) -> float:
    """The peak of |H| over the selected lines, refined by a parabola through the largest line and its neighbours."""
    m = np.abs(values)
    i = min(max(int(np.argmax(m)), 1), m.size - 2)
    y0, y1, y2 = m[i - 1 : i + 2]
    curvature = y0 - 2.0 * y1 + y2
    shift = 0.5 * (y0 - y2) / curvature if curvature < 0 else 0.0
    return float(omega[i] + np.clip(shift, -1.0, 1.0) * (omega[i + 1] - omega[i]))


def peak_drift(observations) -> float | None:
    """Relative standard deviation of the peak frequency between a condition's hits (None with fewer than 3).

    Parameters
    ----------
    observations : sequence of Observation
        A condition's hits.

    Returns
    -------
    float or None
    """
    usable = [o for o in observations if o.values.size >= 3]
    if len(usable) < 3:
        return None
    peaks = np.array([_peak_rad_s(o.omega_rad_s, o.values) for o in usable])
    return float(np.std(peaks, ddof=1) / np.mean(peaks))


def _uses_thesis_gamma(prior: PriorSpec) -> list[tuple[str, str]]:
    """The thesis' Gamma priors on a body frequency read in rad/s (as printed), each with the table read in Hz."""
    out = []
    for d in prior.derived:
        dist = d.distribution
        in_hz = d.label.endswith("/ (2 pi)")
        if isinstance(dist, Gamma) and np.allclose((dist.alpha, dist.beta), THESIS_BODY_FREQUENCY_PRIOR) and not in_hz:
            two = any(p.endswith(".k1") for p in d.parameters)
            out.append((d.label, "table_4_8_hz" if two else "table_4_6_hz"))
    return out


def _record_doubts(record: Record, *, channel, pretrigger_s: float, windowed: bool) -> list[str]:
    """What one record shows (without saying which record: :func:`input_doubts` groups them)."""
    out = []
    if record.responses.shape[0] > 1:
        used = channel if isinstance(channel, str) else record.response_names[channel]
        out.append(
            f"{record.responses.shape[0]} response channels ({', '.join(record.response_names)}); only "
            f"'{used}' is used (frf.channel)"
        )
    report = inspect_hit(record)
    if report.trigger_time_s is not None:
        before = record.response(channel)[
            : max(int((report.trigger_time_s - 2 * pretrigger_s) * record.sampling_rate_hz), 0)
        ]
        if before.size >= 50 and not np.any(before):
            out.append(
                "exact zeros before the impact (pre-cleaned): no noise estimate; the error correlation between "
                "FRF lines assumes response noise alone, of unknown size (sigma)"
            )
        response = record.response(channel)[report.trigger_index :]
        nonzero = np.flatnonzero(response)
        if nonzero.size > 20 and not windowed:
            live = response[: nonzero[-1] + 1]
            tail = live[-max(len(live) // 20, 10) :]
            if np.sqrt(np.mean(tail**2)) > _RINGING_FRACTION * np.max(np.abs(live)):
                out.append(
                    "the response still rings when the record ends (or is cut to zeros), and no exponential "
                    "window is set: leakage distorts the FRF; set frf.exponential_tau_s"
                )
    return out


def _records_label(labels: list[str]) -> str:
    if len(labels) <= 4:
        return "record" + ("s " if len(labels) > 1 else " ") + ", ".join(labels)
    return f"{len(labels)} records ({', '.join(labels[:3])}, ...)"


def input_doubts(study, conditions: Mapping, model_priors: Mapping[str, PriorSpec]) -> tuple[str, ...]:
    """Doubts the records and the study file raise before anything runs.

    Parameters
    ----------
    study : Study
        The study.
    conditions : mapping
        The prepared conditions by name.
    model_priors : mapping of str to PriorSpec
        Each candidate's occupant priors.

    Returns
    -------
    tuple of str
        Each doubt, in words.
    """
    out: list[str] = []
    by_doubt: dict[str, list[str]] = {}
    for name, cond in conditions.items():
        s = cond.settings
        for role, record in zip(cond.roles, cond.records):
            for doubt in _record_doubts(
                record, channel=s.channel, pretrigger_s=s.pretrigger_s, windowed=s.exponential_tau_s is not None
            ):
                by_doubt.setdefault(doubt, []).append(f"{name} {role}")
    out += [f"{_records_label(labels)}: {doubt}" for doubt, labels in by_doubt.items()]
    if study.sampler.between_hits != "gain_and_drift":
        for name, cond in conditions.items():
            drift = peak_drift(cond.observations)
            if drift is not None and drift > PEAK_DRIFT_LIMIT:
                out.append(
                    f"condition {name}: the hits' peak frequencies spread by {1e3 * drift:.1f} per mille (more than "
                    f"noise gives, {1e3 * PEAK_DRIFT_LIMIT:.1f}): the structure drifts between hits, which "
                    f'between_hits = "{study.sampler.between_hits}" does not model; predictions of a new hit and '
                    'the held-out scores will be too confident; set sampler.between_hits = "gain_and_drift"'
                )
    for group in study.groups:
        n = len(conditions[group.condition].records)
        if n < 2:
            out.append(
                f"group {group.name}: its condition '{group.condition}' has {n} record; a band checked against one "
                "hit says little"
            )
    for model, prior in model_priors.items():
        for label, table in _uses_thesis_gamma(prior):
            out.append(
                f"{model}: uses Tables 4.6/4.8's prior {label} ~ Gamma(8.143, 1.429), mean 5.7 rad/s (0.91 Hz) as "
                "the thesis' own posterior reads it, while standing bodies resonate near 5 Hz (31 rad/s): it can "
                f"decide the ranking; the same Gamma read in Hz (Griffin's 5.74 Hz body) is table '{table}', "
                "priors grounded in the literature are 'body_sdof_literature' and 'body_2dof_literature'"
            )
    return tuple(out)


def _bound_doubts(name: str, result) -> list[str]:
    out = []
    supports = {}
    for key, dist in result.prior.blocks.items():
        keys = (key,) if isinstance(key, str) else key
        lo, hi = dist.support
        for i, k in enumerate(keys):
            supports[k] = (float(lo[i]), float(hi[i]))
    for s in result.summaries:
        if s.name not in supports:
            continue
        lo, hi = supports[s.name]
        width = s.hdi_95[1] - s.hdi_95[0]
        if not width > 0:
            continue
        for bound, end, side in ((lo, s.hdi_95[0], "lower"), (hi, s.hdi_95[1], "upper")):
            if np.isfinite(bound) and abs(end - bound) < 0.02 * width:
                out.append(
                    f"{name}: the posterior of {s.name} is piled against its prior's {side} bound {bound:g}: the "
                    "prior, not the data, sets that end"
                )
    return out


def _evidence_doubts(evidence: Mapping[str, Mapping]) -> list[str]:
    """Models whose Vegas map is centred outside the prior's support (see ``vegas_evidence``)."""
    out = []
    for name, by_method in evidence.items():
        vegas = by_method.get("vegas")
        if vegas is None or vegas.details.get("centre_in_support", True):
            continue
        check = by_method.get("tmcmc")
        compared = (
            "TMCMC's ln Z was not computed to check it"
            if check is None
            else f"TMCMC's ln Z {'agrees' if vegas.details.get('agree') else 'disagrees'} ({check.log_evidence:.2f} "
            f"+- {check.error:.2f} against {vegas.log_evidence:.2f} +- {vegas.error:.2f})"
        )
        out.append(
            f"{name}: the mean of its posterior draws lies outside the prior's support (draws in several modes, or "
            f"curved around an excluded region), where Vegas converges slowly and its error may not hold the miss; "
            f"{compared}"
        )
    return out


def result_doubts(
    structure,
    models: Mapping,
    groups: Mapping,
    failures: Mapping[str, str],
    evidence: Mapping[str, Mapping] | None = None,
) -> tuple[str, ...]:
    """Doubts the results raise: not converged, poor predictive coverage, posteriors against bounds, Vegas off-centre.

    Parameters
    ----------
    structure : UpdateResult
        The empty structure's calibration.
    models : mapping
        Each candidate's calibration by name.
    groups : mapping
        Each group's prediction by name.
    failures : mapping of str to str
        Stages that failed, with the reason.
    evidence : mapping, optional
        Each model's evidence estimates by method.

    Returns
    -------
    tuple of str
        Each doubt, in words.
    """
    out: list[str] = []
    labelled: Iterable = [("empty structure", structure), *models.items()]
    for name, r in labelled:
        c = r.convergence
        if not c.converged:
            out.append(
                f"{name}: NOT CONVERGED after {r.mcmc.n_iterations} iterations per chain (sampler.max_iterations): "
                f"{'; '.join(c.reasons)}"
            )
        if r.predictive.coverage < MIN_PPC_COVERAGE:
            out.append(
                f"{name}: only {100 * r.predictive.coverage:.0f} % of the held-out D3 points lie inside its 95 % "
                "band: the model, or its error model, does not describe a new hit"
            )
        out += _bound_doubts(name, r)
    for name, g in groups.items():
        if g.check.coverage < MIN_PPC_COVERAGE:
            out.append(
                f"group {name}: only {100 * g.check.coverage:.0f} % of its records' points inside the predicted band"
            )
    out += _evidence_doubts(evidence or {})
    for stage, reason in failures.items():
        if not reason.startswith("needs "):  # a stage that needs a failed model: the model's own line says why
            out.append(f"{stage}: failed: {reason}")
    return tuple(out)


#: Nats of predictive score a nesting model may lose per extra parameter before it is doubted: an extra
#: parameter the data determine costs about half a nat of log score (k / 2 over the points, the asymptotic
#: excess risk behind AIC), so a loss of twice that is more than the parameter's own price.
NESTING_ALLOWANCE_NATS = 1.0

_SCORE_WORDS = {"heldout_d3": "log score of the held-out hits D3", "loo": "PSIS-LOO on the calibration hits"}


def nesting_doubts(
    models: Mapping[str, ModelSummary | FailedModel], selection: Mapping[str, Selection]
) -> tuple[str, ...]:
    """Candidates that predict clearly worse than a candidate they contain as a limit of their parameters.

    A model that nests another (a PID is a PI as td -> 0, :attr:`~hsiloop.models.base.Occupant.nests`) can
    fit at least as well wherever its prior reaches that limit; its extra parameters only spread its
    predictions a little (:data:`NESTING_ALLOWANCE_NATS` per parameter). Scoring below the nested model by
    more than that and by two paired standard errors means its chains, or its prior, miss the simpler
    model's fit, and its evidence and scores describe that miss rather than the model's form.

    Parameters
    ----------
    models : mapping of str to ModelSummary or FailedModel
        The study's candidates by name.
    selection : mapping of str to Selection
        Each condition's model selection, with its predictive rankings.

    Returns
    -------
    tuple of str
        One doubt per nesting model, condition and score.
    """
    out = []
    for condition, sel in selection.items():
        for kind, ranking in (sel.prediction or {}).items():
            for outer in ranking.order:
                m_outer = models.get(outer)
                if not isinstance(m_outer, ModelSummary) or m_outer.occupant not in OCCUPANT_MODELS:
                    continue
                occupant = OCCUPANT_MODELS[m_outer.occupant]()
                nests = occupant.nests
                for inner, pair in ranking.models[outer].differences.items():
                    m_inner = models.get(inner)
                    if not isinstance(m_inner, ModelSummary) or m_inner.occupant not in nests:
                        continue
                    extra = occupant.n_params - OCCUPANT_MODELS[m_inner.occupant]().n_params
                    loss = -pair.difference
                    if loss >= TIE_N_SE * pair.se and loss > NESTING_ALLOWANCE_NATS * extra:
                        out.append(
                            f"{outer} (condition {condition}): its {_SCORE_WORDS.get(kind, kind)} is "
                            f"{loss:.1f} ± {pair.se:.1f} nats below that of {inner}, which it contains as "
                            f"{nests[m_inner.occupant]}: its chains, or its prior, miss the simpler model's fit"
                        )
    return tuple(out)
