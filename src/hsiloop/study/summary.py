"""The numbers of a study as typed summary objects (:mod:`.summary_types`; ``summary.json``, README "Outputs")."""

from __future__ import annotations

import platform
import warnings
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import HsiloopError
from ..evidence import bayes_factor_table, kass_raftery
from ..inference import UpdateResult
from ..inference.diagnostics import _arviz
from ..inference.scores import compare_scores
from ..inference.tables import distribution_parameters
from ..models import ClosedLoop, TransferModel
from .doubts import nesting_doubts, result_doubts
from .pipeline import StudyResult
from .summary_types import (
    BestOverNext,
    Calibration,
    ConditionSummary,
    CrowdBand,
    CrowdEmptyMode,
    CrowdFRF,
    CrowdMode,
    CrowdSize,
    CrowdSummary,
    Diagnostics,
    EvidenceEntry,
    Exceedance,
    FailedModel,
    GroupSummary,
    HistoryBandEntry,
    Interpretation,
    ModelSummary,
    ModeSummary,
    Moment,
    OtherNormalisation,
    ParameterSummary,
    PersonSummary,
    PredictiveScores,
    PreliminaryFit,
    PriorEntry,
    PriorsFromRecords,
    RecordMode,
    RunSummary,
    Score,
    ScoreRanking,
    Selection,
    SensitivityEntry,
    ServiceabilityCase,
    ServiceabilityModel,
    StructureSummary,
    StudySummary,
    TransientHistory,
    ValueWithError,
)
from .verdict import condition_verdict

__all__ = [
    "SCHEMA_VERSION",
    "between_hits_note",
    "crowd_summary",
    "mode_summary",
    "occupied_modes",
    "prediction_ranking",
    "serviceability_summary",
    "software_versions",
    "study_summary",
    "update_summary",
    "validate_summary",
]

#: Version of the layout of summary.json; bumped when a key changes meaning, goes away or joins.
#: 2: per model ``predictive_scores`` (held-out D3 log score, PSIS-LOO), per condition ``prediction`` and ``verdict``.
#: 4: per study ``serviceability`` (the ``[[serviceability]]`` load cases), when the study has any.
#: 5: written from the typed summary (:mod:`.summary_types`); a selection's ``other_normalisation`` is left out,
#: not null, where a prior mass is unknown. 6: each crowd mode's ``mixed_share``. 7: serviceability's response factor.
#: 8: each predictive ranking's row holds ``differences``, its score minus every other candidate's, paired; a
#: verdict names ``evidence_best_beaten_by`` when a candidate's held-out score rejects the evidence winner.
#: 9: ``prior_sensitivity`` scales every prior of the occupants (bodies, masses, derived priors), not only the
#: controllers' boxes; each factor's entry names its ``scope``, each model's importance-weight ``pareto_k`` and
#: the change of its own ln Z, ``change_log_z``, and why a model's draws cannot tell, ``cut_reasons``.
#: 10: each model's ``change_log_z_error`` and ``method`` ("importance", or "tempered": new draws by
#: transitional MCMC where the posterior's draws cannot tell); ``posterior_cut`` holds only what neither told.
#: 11: a verdict names ``evidence_best_beaten_by_loo`` when a candidate's PSIS-LOO rejects the evidence winner
#: (evidence and prediction then disagree, as with the held-out score).
SCHEMA_VERSION = 11


def _hdi(x: NDArray, prob: float = 0.95) -> tuple[float, float]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lo, hi = _arviz().hdi(np.asarray(x, dtype=float), hdi_prob=prob)
    return float(lo), float(hi)


def _score(score) -> Score | None:
    return None if score is None else Score(**{k: _number(v) for k, v in score.as_dict().items()})


def _number(v):
    return v.item() if isinstance(v, np.generic) else v


def update_summary(result: UpdateResult) -> Calibration:
    """Parameters (mean, sd, 95 % HPD), diagnostics and predictive coverage of one calibration.

    Parameters
    ----------
    result : UpdateResult
        One calibration.

    Returns
    -------
    Calibration
    """
    c = result.convergence
    return Calibration(
        parameters={
            s.name: ParameterSummary(
                mean=s.mean,
                sd=s.sd,
                hdi_95=s.hdi_95,
                ess_bulk=s.ess_bulk,
                rhat=s.rhat,
                geweke_z=s.max_abs_geweke_z,
            )
            for s in result.summaries
        },
        diagnostics=Diagnostics(
            max_abs_geweke_z=c.max_abs_geweke_z,
            min_ess=c.min_ess,
            max_rhat=c.max_rhat,
            converged=bool(c.converged),
            reasons=tuple(c.reasons),
        ),
        ppc_coverage=float(result.predictive.coverage),
        preliminary_fit=PreliminaryFit(
            rmse=float(result.fit.rmse), theta=dict(zip(result.fit.names, map(float, result.fit.theta)))
        ),
        n_draws=int(result.samples().shape[0]),
        predictive_scores=PredictiveScores(heldout_d3=_score(result.heldout), loo=_score(result.loo)),
    )


def prediction_ranking(results: dict[str, UpdateResult]) -> dict[str, ScoreRanking]:
    """The candidates of one condition ranked by each predictive score (held-out D3, PSIS-LOO), where all have it.

    Parameters
    ----------
    results : dict of str to UpdateResult
        The candidates of one condition.

    Returns
    -------
    dict of str to ScoreRanking
        Per score (``heldout_d3``, ``loo``), the order, each model's elpd and its difference from the best.
    """
    out = {}
    for key, attribute in (("heldout_d3", "heldout"), ("loo", "loo")):
        scores = {name: getattr(r, attribute) for name, r in results.items()}
        if scores and all(v is not None for v in scores.values()):
            out[key] = ScoreRanking.model_validate(compare_scores(scores).as_dict())
    return out


def occupied_modes(
    model: TransferModel, samples: NDArray, *, rng: int | np.random.Generator = 0, n_draws: int = 2000
) -> tuple[list[dict[str, NDArray]], list[dict[str, NDArray]]]:
    """Per structural mode, the natural frequency [Hz] and damping ratio of each draw; and the occupants' own modes.

    A closed loop's structural modes are followed from the empty structure's
    by continuation (:func:`~hsiloop.models.tracking.track_modes`), so mode j
    is the empty mode j moved by the occupants, each reported once; the
    other pole pairs are the occupants' own modes. The empty structure's
    modes are its pole pairs sorted by frequency.

    Parameters
    ----------
    model : TransferModel
        The empty structure or a closed loop.
    samples : ndarray, shape (n, dim)
        Posterior draws (sampled parameters; the model's come first).
    rng : int or numpy.random.Generator
        Which draws are used.
    n_draws : int
        Draws used.

    Returns
    -------
    structural : list of dict
        Per structural mode, each draw's ``natural_frequency_hz`` and ``damping_ratio``.
    occupant : list of dict
        The same for the occupants' own modes.
    """
    from ..models.tracking import track_modes

    rng = np.random.default_rng(rng)
    theta = samples[rng.choice(samples.shape[0], min(n_draws, samples.shape[0]), replace=False), : model.n_params]
    if isinstance(model, ClosedLoop) and model.occupants:
        tracked = track_modes(model, theta, check=False)
        structural, own = tracked.occupied, tracked.occupant
    else:
        structural, own = model.modes(theta, check=False), None

    def columns(modes) -> list[dict[str, NDArray]]:
        out = []
        for j in range(modes.natural_frequency_hz.shape[1]):
            f, z = modes.natural_frequency_hz[:, j], modes.damping_ratio[:, j]
            ok = np.isfinite(f) & np.isfinite(z)
            if np.any(ok):
                out.append({"frequency_hz": f[ok], "damping_ratio": z[ok]})
        return out

    return columns(structural), (columns(own) if own is not None else [])


def _moment(v: NDArray) -> Moment:
    return Moment(mean=float(np.mean(v)), sd=float(np.std(v, ddof=1)), hdi_95=_hdi(v))


def mode_summary(draws: list[dict[str, NDArray]]) -> tuple[ModeSummary, ...]:
    """Mean and 95 % HPD of each mode's frequency and damping ratio.

    Parameters
    ----------
    draws : list of dict
        Per mode, ``frequency_hz`` and ``damping_ratio`` draws.

    Returns
    -------
    tuple of ModeSummary
        Per mode, each quantity's mean and 95 % HPD.
    """
    return tuple(
        ModeSummary(frequency_hz=_moment(mode["frequency_hz"]), damping_ratio=_moment(mode["damping_ratio"]))
        for mode in draws
    )


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _other_reading(e) -> float:
    """Log Z under the other normalisation: the renormalised value plus the log prior mass is the thesis' (and back)."""
    return e.log_evidence + e.log_prior_mass if e.normalisation == "renormalised" else e.log_evidence - e.log_prior_mass


def _evidence_entry(e) -> EvidenceEntry:
    out = {k: _number(v) for k, v in e.as_dict().items()}
    out["log_prior_mass"] = _finite(e.log_prior_mass)
    out["log_prior_mass_error"] = _finite(e.log_prior_mass_error)
    thesis = e.log_evidence if e.normalisation == "thesis" else _other_reading(e)
    renormalised = e.log_evidence if e.normalisation == "renormalised" else _other_reading(e)
    out["value_thesis_normalisation"] = _finite(thesis)
    out["value_renormalised"] = _finite(renormalised)
    parts = e.details.get("prior_mass_parts")
    if parts:
        out["log_prior_mass_parts"] = {
            k: ValueWithError(value=_finite(v[0]), error=_finite(v[1])) for k, v in parts.items()
        }
    return EvidenceEntry(**out)


def between_hits_note(mode: str) -> str:
    """The model of the variability between hits, as the report states it.

    Parameters
    ----------
    mode : {"gain", "gain_and_drift", "none"}
        The sampler's ``between_hits``.

    Returns
    -------
    str
    """
    if mode == "gain_and_drift":
        return (
            "each hit has a gain of its own, Normal(1, gain_scatter^2), its frequencies scaled by 1 + delta, "
            "delta ~ Normal(0, frequency_drift^2), and its decay rates scaled by 1 + epsilon, epsilon ~ "
            "Normal(0, decay_drift^2), independent between hits; the effects and their three scales (half-normal "
            "priors) are integrated out; D1's and D2's hits calibrate together, so the posterior "
            "describes the structure's typical (population) value and D3 is predicted as a new hit"
        )
    if mode == "gain":
        return (
            "each hit has a gain of its own, Normal(1, gain_scatter^2), independent between hits; the gains and "
            "gain_scatter (half-normal prior) are integrated out; D1's and D2's hits calibrate together, so the "
            "posterior describes the structure's typical (population) value and D3 is predicted as a new hit"
        )
    return (
        "the thesis' reading: every hit is the same structure; calibrated on D2 alone (over-confident when hits "
        "scatter)"
    )


def _band(values: NDArray) -> CrowdBand:
    lo, mid, hi = np.percentile(values, [2.5, 50, 97.5])
    return CrowdBand(median=float(mid), interval_95=(float(lo), float(hi)))


def crowd_summary(crowd, spec) -> CrowdSummary:
    """The crowd stage's predictions: per crowd size, each occupied mode's median and 95 % interval over draws.

    Parameters
    ----------
    crowd : CrowdResult
        The crowd stage's value.
    spec : CrowdSpec
        The ``[crowd]`` section.

    Returns
    -------
    CrowdSummary
    """
    frf = None
    if crowd.frf is not None:
        q = np.percentile(np.abs(crowd.frf), [2.5, 50, 97.5], axis=0)
        frf = CrowdFRF(
            output=spec.frf.output,
            input=spec.frf.input,
            frequency_hz=tuple(crowd.frequency_hz.tolist()),
            abs_lower_95=tuple(q[0].tolist()),
            abs_median=tuple(q[1].tolist()),
            abs_upper_95=tuple(q[2].tolist()),
            abs_empty=tuple(np.abs(crowd.empty_frf).tolist()),
        )
    return CrowdSummary(
        who=crowd.who,
        n_draws=int(crowd.natural_frequency_hz.shape[1]),
        empty_modes=tuple(
            CrowdEmptyMode(frequency_hz=float(f), damping_ratio=float(z))
            for f, z in zip(spec.natural_frequency_hz, spec.damping_ratio)
        ),
        sizes=tuple(
            CrowdSize(
                scale=float(k),
                n_people=int(n),
                modes=tuple(
                    CrowdMode(
                        frequency_hz=_band(crowd.natural_frequency_hz[j, :, r]),
                        damping_ratio=_band(crowd.damping_ratio[j, :, r]),
                        mixed_share=float(np.mean(crowd.overlap[j, :, r] > 0)),
                    )
                    for r in range(crowd.natural_frequency_hz.shape[2])
                ),
            )
            for j, (k, n) in enumerate(zip(crowd.scale, crowd.n_people))
        ),
        frf=frf,
    )


def _exceedance_entry(e) -> Exceedance:
    return Exceedance(
        median=float(e.median),
        interval_95=(float(e.lower), float(e.upper)),
        probability=float(e.probability),
        standard_error=float(e.standard_error),
        verdict=e.verdict,
    )


def _history_entry(check) -> TransientHistory | None:
    """A transient check's history bands as ``summary.json`` holds them (None for a periodic load)."""
    if check.history is None:
        return None

    def band(b) -> HistoryBandEntry:
        return HistoryBandEntry(lower=b.lower, median=b.median, upper=b.upper)

    return TransientHistory(
        time_s=check.history.time_s,
        occupied=band(check.history),
        mass_only=None if check.mass_only_history is None else band(check.mass_only_history),
    )


def serviceability_summary(result) -> ServiceabilityCase:
    """One load case as ``summary.json`` holds it: per model, the occupied and mass-only checks.

    Parameters
    ----------
    result : ServiceabilityResult
        The load case checked.

    Returns
    -------
    ServiceabilityCase
    """
    first = next(iter(result.checks.values()), None)
    return ServiceabilityCase(
        limit=float(result.limit),
        source=result.source,
        measure=None if first is None else first.measure,
        weighting=None if first is None else first.weighting,
        models={
            name: ServiceabilityModel(
                occupied=_exceedance_entry(c.occupied),
                mass_only=None if c.mass_only is None else _exceedance_entry(c.mass_only),
                text=c.text(),
                history=_history_entry(c),
            )
            for name, c in result.checks.items()
        },
        failures=dict(result.failures),
    )


def validate_summary(summary: dict | RunSummary) -> None:
    """Check a summary (as ``summary.json`` holds it) against the JSON Schema shipped with hsiloop.

    Parameters
    ----------
    summary : dict or RunSummary
        ``summary.json``'s content, or the typed summary it is written from.

    Raises
    ------
    HsiloopError
        Naming the first offending entry by its path, and what the schema expected.
    """
    import json
    from importlib import resources

    import jsonschema

    schema = json.loads(resources.files("hsiloop.data").joinpath("summary.schema.json").read_text(encoding="utf-8"))
    document = summary.to_json() if isinstance(summary, RunSummary) else json.loads(json.dumps(summary, default=_plain))
    errors = sorted(jsonschema.Draft202012Validator(schema).iter_errors(document), key=lambda e: list(e.path))
    if errors:
        first = errors[0]
        raise HsiloopError(
            f"summary.json: {'/'.join(map(str, first.path)) or '(top)'}: {first.message}"
            + (f" (and {len(errors) - 1} more)" if len(errors) > 1 else "")
        )


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def software_versions() -> dict[str, str]:
    """Versions of Python, hsiloop and the libraries the numbers depend on.

    Returns
    -------
    dict of str to str
    """
    from importlib import metadata

    out = {"python": platform.python_version()}
    for package in ("hsiloop", "numpy", "scipy", "arviz", "vegas", "matplotlib"):
        try:
            out[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            out[package] = "not installed"
    return out


def _structure_modes(result: StudyResult) -> list[dict[str, NDArray]]:
    s = result.structure
    return occupied_modes(s.model, s.samples(), rng=0)[0]


def _structure_summary(result: StudyResult) -> StructureSummary:
    study = result.prepared.study
    prior = result.prepared.structure_prior
    rp = result.prepared.record_priors
    from_records = None
    if rp is not None:
        from_records = PriorsFromRecords(
            hits=tuple(rp.hits),
            notes=tuple(rp.notes),
            modes=tuple(
                RecordMode(
                    kind=m.kind,
                    omega_rad_s=m.omega_rad_s,
                    omega_hits_rad_s=tuple(m.omega_hits_rad_s),
                    half_power_damping_ratio=m.damping_ratio,
                    apparent_damping_ratio=m.apparent_damping_ratio,
                    window_damping_ratio=m.window_damping_ratio,
                )
                for m in rp.modes
            ),
            free_decay_damping_ratios=tuple(tuple(d.damping_ratio for d in decays) for decays in rp.decays),
        )
    return StructureSummary(
        **dict(update_summary(result.structure)),
        model=study.structure.kind,
        condition=study.structure.condition,
        modes=mode_summary(_structure_modes(result)),
        priors={
            key.removeprefix("structure."): PriorEntry(
                distribution=type(dist).__name__, source=prior.sources.get(key, ""), **distribution_parameters(dist)
            )
            for key, dist in prior.blocks.items()
        },
        priors_from_records=from_records,
    )


def _model_summaries(result: StudyResult) -> dict[str, ModelSummary | FailedModel]:
    models: dict[str, ModelSummary | FailedModel] = {}
    for spec in result.prepared.study.models:
        name = spec.name
        if name in result.failures:
            models[name] = FailedModel(
                occupant=spec.occupant,
                occupant_name=spec.occupant_name,
                condition=spec.condition,
                reason=result.failures[name],
            )
            continue
        r = result.models[name]
        evidence = result.evidence.get(name, {})
        structural, own = occupied_modes(r.model, r.samples(), rng=1)
        models[name] = ModelSummary(
            **dict(update_summary(r)),
            occupant=spec.occupant,
            occupant_name=spec.occupant_name,
            condition=spec.condition,
            log_evidence={method: _evidence_entry(e) for method, e in evidence.items()},
            evidence_methods_agree=(
                bool(next(iter(evidence.values())).details.get("agree", True)) if len(evidence) == 2 else None
            ),
            occupied_modes=mode_summary(structural),
            occupant_modes=mode_summary(own),
        )
    return models


def _best_over_next(table) -> BestOverNext:
    value = table.two_ln_k[table.models[0]][table.models[1]]
    return BestOverNext(two_ln_k=value, label=kass_raftery(value))


def _selection(result: StudyResult, condition: str, matrix: dict) -> Selection | None:
    """One condition's ranking by evidence (both readings), by prediction, and its prior sensitivity."""
    study = result.prepared.study
    method = study.evidence.methods[0]
    values = {
        m.name: result.evidence[m.name][method].log_evidence
        for m in study.models
        if m.condition == condition and m.name in result.evidence
    }
    if not values:
        return None
    if len(values) == 1:
        only = next(iter(values))
        matrix[only] = {only: 0.0}
        return Selection(order=(only,), posterior_probability={only: 1.0}, method=method)
    table = bayes_factor_table(values)
    # The other reading of the stability constraint, from the same runs (None where a prior mass is unknown).
    other_name: Literal["thesis", "renormalised"] = (
        "thesis" if study.evidence.normalisation == "renormalised" else "renormalised"
    )
    other_values = {m: _other_reading(result.evidence[m][method]) for m in values}
    other_table = bayes_factor_table(other_values) if all(np.isfinite(v) for v in other_values.values()) else None
    for row in table.models:
        matrix[row] = dict(table.two_ln_k[row])
    sensitivity = result.sensitivity.get(condition)
    return Selection(
        order=tuple(table.models),
        posterior_probability=table.posterior_probability,
        method=method,
        prediction=prediction_ranking({m: result.models[m] for m in values}),
        interpretation=tuple(
            Interpretation(numerator=a, denominator=b, two_ln_k=v, label=lab) for a, b, v, lab in table.upper_triangle()
        ),
        best=table.models[0],
        best_over_next=_best_over_next(table),
        other_normalisation=None
        if other_table is None
        else OtherNormalisation(
            normalisation=other_name,
            order=tuple(other_table.models),
            bayes_factors_2lnK=other_table.two_ln_k,
            best_over_next=_best_over_next(other_table),
        ),
        prior_sensitivity=None
        if sensitivity is None
        else {
            f"{factor:g}": SensitivityEntry(
                change_2lnK=entry["change"],
                scaled_parameters={k: tuple(v) for k, v in entry["scaled"].items()},
                posterior_cut=tuple(entry["cut"]),
                cut_reasons=entry["cut_reasons"],
                pareto_k={k: (float(v) if np.isfinite(v) else None) for k, v in entry["pareto_k"].items()},
                change_log_z=entry["log_z_change"],
                change_log_z_error=entry["log_z_change_error"],
                method=entry["method"],
                scope=entry["scope"],
            )
            for factor, entry in sensitivity.items()
            if factor != "base"
        },
    )


def study_summary(result: StudyResult) -> StudySummary:
    """The summary of one study: structure, candidate models, Bayes factors, groups, timings.

    Parameters
    ----------
    result : StudyResult
        The study's results.

    Returns
    -------
    StudySummary
        ``summary.json``'s content for the study (schema :data:`SCHEMA_VERSION`).
    """
    study = result.prepared.study
    conditions = sorted({m.condition for m in study.models}, key=[m.condition for m in study.models].index)
    matrix: dict = {}
    selection = {c: s for c in conditions if (s := _selection(result, c, matrix)) is not None}
    models = _model_summaries(result)
    observations = {
        c: ConditionSummary(
            n_points=int(cond.observations[0].values.size),
            band_rad_s=(float(cond.observations[0].omega_rad_s.min()), float(cond.observations[0].omega_rad_s.max())),
            exponential_tau_s=cond.settings.exponential_tau_s,
            roles=tuple(cond.roles),
            sources=tuple(r.source for r in cond.records),
        )
        for c, cond in result.prepared.conditions.items()
    }
    summary = StudySummary(
        description=study.description,
        source=study.source,
        seed=study.seed,
        error_form=study.error,
        evidence_normalisation=study.evidence.normalisation,
        evidence_normalisation_note=(
            "prior renormalised over the stable region (its mass estimated and reported as log_prior_mass)"
            if study.evidence.normalisation == "renormalised"
            else "thesis reading: prior density zero where unstable, not renormalised"
        ),
        conditions=observations,
        structure=_structure_summary(result),
        models=models,
        bayes_factors_2lnK=matrix,
        model_selection=selection,
        groups={
            name: GroupSummary(
                members=tuple(g.members),
                ppc_coverage=float(g.check.coverage),
                n_points=int(g.check.inside.size),
                n_draws=g.n_draws,
            )
            for name, g in result.groups.items()
        },
        people={p.name: PersonSummary(mass_kg=dict(p.mass_kg), height_m=p.height_m) for p in study.people.values()},
        crowd=crowd_summary(result.crowd, study.crowd) if result.crowd is not None else None,
        serviceability=(
            {n: serviceability_summary(s) for n, s in result.serviceability.items()} if result.serviceability else None
        ),
        failures=dict(result.failures),
        between_hits=between_hits_note(study.sampler.between_hits),
        warnings=(
            *result.prepared.warnings,
            *result_doubts(result.structure, result.models, result.groups, result.failures, result.evidence),
            *nesting_doubts(models, selection),
        ),
        run_times_s={k: float(v) for k, v in result.seconds.items()},
    )
    verdicts = {}
    for condition, sel in selection.items():
        verdict = condition_verdict(summary, condition)
        if verdict is not None:
            verdicts[condition] = sel.model_copy(update={"verdict": verdict.summary()})
    return summary.model_copy(update={"model_selection": {**selection, **verdicts}})
