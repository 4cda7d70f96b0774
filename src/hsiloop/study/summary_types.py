"""The typed, frozen summary of a run: what ``summary.json`` holds, as objects the report, tables and CLI read.

:func:`~hsiloop.study.summary.study_summary` builds a :class:`StudySummary` from a
study's results; the run's :class:`RunSummary` holds them all. ``summary.json`` is
:meth:`RunSummary.to_json` (the one serializer), checked against the JSON Schema
shipped with hsiloop; :meth:`RunSummary.from_json` reads such a file back into the
same objects. The classes are pydantic models (frozen, unknown keys refused), so a
summary built with a wrong type fails where it is built, not in the report. Keys
that a study may not have (a crowd, a verdict) are left out of the file when
absent, as in schema version 4; keys whose absence means something (no held-out
score) are written as null.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "BestOverNext",
    "Calibration",
    "ConditionSummary",
    "CrowdBand",
    "CrowdEmptyMode",
    "CrowdFRF",
    "CrowdMode",
    "CrowdSize",
    "CrowdSummary",
    "Diagnostics",
    "EvidenceEntry",
    "Exceedance",
    "FailedModel",
    "GroupSummary",
    "HistoryBandEntry",
    "Interpretation",
    "ModeSummary",
    "ModelSummary",
    "Moment",
    "OtherNormalisation",
    "PairDifference",
    "ParameterSummary",
    "PersonSummary",
    "PredictiveScores",
    "PreliminaryFit",
    "PriorEntry",
    "PriorsFromRecords",
    "RecordMode",
    "RunSummary",
    "Score",
    "ScoreRanking",
    "ScoreRow",
    "Selection",
    "SensitivityEntry",
    "ServiceabilityCase",
    "ServiceabilityModel",
    "StructureSummary",
    "StudyFilesEntry",
    "StudySummary",
    "TransientHistory",
    "ValueWithError",
    "VerdictSummary",
]

Interval = tuple[float, float]


def _absent(value: Any) -> bool:
    return value is None


def _optional(**kwargs: Any) -> Any:
    """A field left out of the file when None (a key the study does not have)."""
    return Field(default=None, exclude_if=_absent, **kwargs)


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", populate_by_name=True)


class Moment(_Frozen):
    """Mean, standard deviation and 95 % HPD interval of draws.

    Parameters
    ----------
    mean : float
        Mean.
    sd : float
        Standard deviation.
    hdi_95 : tuple of float
        The 95 % highest-density interval.
    """

    mean: float
    sd: float
    hdi_95: Interval


class ParameterSummary(Moment):
    """A sampled parameter's moments and its chain diagnostics.

    Parameters
    ----------
    mean : float
        Posterior mean.
    sd : float
        Posterior standard deviation.
    hdi_95 : tuple of float
        The 95 % highest-density interval.
    ess_bulk : float or None
        Bulk effective sample size.
    rhat : float or None
        Rank-normalised split R-hat.
    geweke_z : float or None
        The largest |Geweke z| over chains.
    """

    ess_bulk: float | None
    rhat: float | None
    geweke_z: float | None


class Diagnostics(_Frozen):
    """The observed convergence diagnostics of a calibration's chains, and the verdict.

    Parameters
    ----------
    max_abs_geweke_z : float or None
        The largest |Geweke z| over parameters and chains.
    min_ess : float or None
        The smallest effective sample size (bulk or tail) observed.
    max_rhat : float or None
        The largest R-hat observed.
    converged : bool
        Whether every diagnostic met its threshold.
    reasons : tuple of str
        Why not, where not.
    """

    max_abs_geweke_z: float | None
    min_ess: float | None
    max_rhat: float | None
    converged: bool
    reasons: tuple[str, ...]


class Score(_Frozen):
    """A predictive score of one model: expected log predictive density and its standard error.

    Parameters
    ----------
    elpd : float
        Expected log pointwise predictive density [nats].
    se : float
        Its standard error.
    n_points : int
        Points scored.
    n_draws : int
        Posterior draws used.
    joint_log_predictive_density : float, optional
        The held-out hits' joint log predictive density (held-out score only).
    p_eff : float, optional
        PSIS-LOO's effective number of parameters.
    max_pareto_k : float, optional
        PSIS-LOO's largest Pareto k.
    n_pareto_k_above_0_7 : int, optional
        PSIS-LOO's terms with k above 0.7 (key ``n_pareto_k_above_0.7``).
    """

    elpd: float
    se: float
    n_points: int
    n_draws: int
    joint_log_predictive_density: float | None = _optional()
    p_eff: float | None = _optional()
    max_pareto_k: float | None = _optional()
    n_pareto_k_above_0_7: int | None = _optional(alias="n_pareto_k_above_0.7")


class PredictiveScores(_Frozen):
    """A calibration's predictive scores (None where not computed).

    Parameters
    ----------
    heldout_d3 : Score or None
        Log score of the held-out hits D3.
    loo : Score or None
        PSIS-LOO on the calibration hits.
    """

    heldout_d3: Score | None
    loo: Score | None


class PreliminaryFit(_Frozen):
    """The least-squares fit to D1 that starts the chains and sets the noise prior.

    Parameters
    ----------
    rmse : float
        Root-mean-square misfit.
    theta : dict of str to float
        The fitted parameters.
    """

    rmse: float
    theta: dict[str, float]


class Calibration(_Frozen):
    """One calibration: parameters, diagnostics, predictive coverage and scores.

    Parameters
    ----------
    parameters : dict of str to ParameterSummary
        Each sampled parameter.
    diagnostics : Diagnostics
        The chains' diagnostics.
    ppc_coverage : float
        Share of the held-out points inside the 95 % predictive band.
    preliminary_fit : PreliminaryFit
        The fit to D1.
    n_draws : int
        Posterior draws.
    predictive_scores : PredictiveScores
        Held-out and PSIS-LOO scores.
    """

    parameters: dict[str, ParameterSummary]
    diagnostics: Diagnostics
    ppc_coverage: float
    preliminary_fit: PreliminaryFit
    n_draws: int
    predictive_scores: PredictiveScores


class ModeSummary(_Frozen):
    """One mode's natural frequency [Hz] and damping ratio over posterior draws.

    Parameters
    ----------
    frequency_hz : Moment
        Natural frequency [Hz].
    damping_ratio : Moment
        Damping ratio (fraction of critical).
    """

    frequency_hz: Moment
    damping_ratio: Moment


class PriorEntry(_Frozen):
    """A prior block: its distribution, its parameters (keys of their own in the file) and where it came from.

    Parameters
    ----------
    distribution : str
        The distribution's class name.
    source : str
        Where its values came from.
    **extra_data : float
        The distribution's parameters, each a key of the entry.
    """

    model_config = ConfigDict(frozen=True, extra="allow")

    distribution: str
    source: str

    @property
    def parameters(self) -> dict[str, float]:
        """The distribution's parameters."""
        return dict(self.model_extra or {})


class RecordMode(_Frozen):
    """A pole or zero picked from the records to set the structure's priors.

    Parameters
    ----------
    kind : {"pole", "zero"}
        Pole (peak) or zero (trough).
    omega_rad_s : float
        Its frequency over the hits [rad/s].
    omega_hits_rad_s : tuple of float
        Its frequency in each hit [rad/s].
    half_power_damping_ratio : float or None
        Half-power damping ratio.
    apparent_damping_ratio : float or None
        The damping ratio the window and resolution leave apparent.
    window_damping_ratio : float
        The damping the exponential window adds.
    """

    kind: str
    omega_rad_s: float
    omega_hits_rad_s: tuple[float, ...]
    half_power_damping_ratio: float | None
    apparent_damping_ratio: float | None
    window_damping_ratio: float


class PriorsFromRecords(_Frozen):
    """The structure's priors read from its records.

    Parameters
    ----------
    hits : tuple of str
        The records read.
    notes : tuple of str
        What was decided and why.
    modes : tuple of RecordMode
        The poles and zeros picked.
    free_decay_damping_ratios : tuple of tuple of float
        Per mode, the damping ratio of each hit's free decay.
    """

    hits: tuple[str, ...]
    notes: tuple[str, ...]
    modes: tuple[RecordMode, ...]
    free_decay_damping_ratios: tuple[tuple[float, ...], ...]


class StructureSummary(Calibration):
    """The empty structure's calibration, modes and priors.

    Parameters
    ----------
    parameters : dict of str to ParameterSummary
        Each sampled parameter.
    diagnostics : Diagnostics
        The chains' diagnostics.
    ppc_coverage : float
        Share of the held-out points inside the 95 % predictive band.
    preliminary_fit : PreliminaryFit
        The fit to D1.
    n_draws : int
        Posterior draws.
    predictive_scores : PredictiveScores
        Held-out and PSIS-LOO scores.
    model : {"SDOF", "PolesZeros"}
        The structure's model.
    condition : str
        The empty condition.
    modes : tuple of ModeSummary
        Its modes, by frequency.
    priors : dict of str to PriorEntry
        Its priors.
    priors_from_records : PriorsFromRecords, optional
        How the priors were read from the records, where they were.
    """

    model: str
    condition: str
    modes: tuple[ModeSummary, ...]
    priors: dict[str, PriorEntry]
    priors_from_records: PriorsFromRecords | None = _optional()


class ValueWithError(_Frozen):
    """A log prior mass part and its error (None where not estimated).

    Parameters
    ----------
    value : float or None
        The value.
    error : float or None
        Its standard error.
    """

    value: float | None
    error: float | None


class EvidenceEntry(_Frozen):
    """One method's log-evidence of one model, under both readings of the stability constraint.

    Method-specific details (e.g. Vegas' chi-square) are kept as keys of their own.

    Parameters
    ----------
    value : float
        ln Z under the study's normalisation.
    error : float
        Its standard error.
    normalisation : {"thesis", "renormalised"}
        The study's normalisation.
    log_prior_mass : float or None
        Log of the prior's mass inside the stable and constrained region.
    n_evaluations : int
        Likelihood evaluations.
    log_prior_mass_error : float or None
        Its standard error.
    value_thesis_normalisation : float or None
        ln Z under the thesis' reading.
    value_renormalised : float or None
        ln Z with the prior renormalised.
    log_prior_mass_parts : dict of str to ValueWithError, optional
        The mass's parts, each alone (stability, derived priors, constraints).
    **extra_data : bool, int, float or str
        The method's details, each a key of the entry.
    """

    model_config = ConfigDict(frozen=True, extra="allow")

    value: float
    error: float
    normalisation: Literal["thesis", "renormalised"]
    log_prior_mass: float | None
    n_evaluations: int
    log_prior_mass_error: float | None
    value_thesis_normalisation: float | None
    value_renormalised: float | None
    log_prior_mass_parts: dict[str, ValueWithError] | None = _optional()


class FailedModel(_Frozen):
    """A candidate whose calibration failed.

    Parameters
    ----------
    occupant : str
        Its occupant kind.
    occupant_name : str
        The person's name.
    condition : str
        The occupied condition.
    status : {"failed"}
        Always ``"failed"``.
    reason : str
        Why.
    """

    occupant: str
    occupant_name: str
    condition: str
    status: Literal["failed"] = "failed"
    reason: str


class ModelSummary(Calibration):
    """A calibrated candidate occupant model.

    Parameters
    ----------
    parameters : dict of str to ParameterSummary
        Each sampled parameter.
    diagnostics : Diagnostics
        The chains' diagnostics.
    ppc_coverage : float
        Share of the held-out points inside the 95 % predictive band.
    preliminary_fit : PreliminaryFit
        The fit to D1.
    n_draws : int
        Posterior draws.
    predictive_scores : PredictiveScores
        Held-out and PSIS-LOO scores.
    occupant : str
        Its occupant kind.
    occupant_name : str
        The person's name.
    condition : str
        The occupied condition.
    status : {"ok"}
        Always ``"ok"``.
    log_evidence : dict of str to EvidenceEntry
        Per evidence method.
    evidence_methods_agree : bool, optional
        With two methods, whether they agree.
    occupied_modes : tuple of ModeSummary
        The occupied structure's modes, one-to-one with the empty modes.
    occupant_modes : tuple of ModeSummary
        The occupants' own modes.
    """

    occupant: str
    occupant_name: str
    condition: str
    status: Literal["ok"] = "ok"
    log_evidence: dict[str, EvidenceEntry]
    evidence_methods_agree: bool | None = _optional()
    occupied_modes: tuple[ModeSummary, ...]
    occupant_modes: tuple[ModeSummary, ...]


class PairDifference(_Frozen):
    """One model's predictive score minus another's, paired over the scored points.

    Parameters
    ----------
    difference : float
        Its score minus the other's [nats].
    se : float
        The difference's paired standard error.
    """

    difference: float
    se: float = Field(ge=0)


class ScoreRow(_Frozen):
    """One model's row of a predictive ranking.

    Parameters
    ----------
    elpd : float
        Its score [nats].
    se : float
        Its standard error.
    difference_from_best : float
        The best's score minus its own.
    difference_se : float
        The difference's paired standard error.
    differences : dict of str to PairDifference
        Its score minus each other candidate's.
    """

    elpd: float
    se: float
    difference_from_best: float
    difference_se: float
    differences: dict[str, PairDifference]


class ScoreRanking(_Frozen):
    """The candidates of a condition ranked by one predictive score.

    Parameters
    ----------
    kind : str
        The score.
    order : tuple of str
        Best first.
    models : dict of str to ScoreRow
        Each model's row.
    """

    kind: str
    order: tuple[str, ...]
    models: dict[str, ScoreRow]


class Interpretation(_Frozen):
    """One pair's 2 ln K and its Kass–Raftery label (Table 4.13).

    Parameters
    ----------
    numerator : str
        The model in the numerator.
    denominator : str
        The model in the denominator.
    two_ln_k : float
        2 ln K.
    label : str
        Its Kass–Raftery reading.
    """

    numerator: str
    denominator: str
    two_ln_k: float
    label: str


class BestOverNext(_Frozen):
    """2 ln K of the leader over the runner-up, and its label.

    Parameters
    ----------
    two_ln_k : float
        2 ln K.
    label : str
        Its Kass–Raftery reading.
    """

    two_ln_k: float
    label: str


class OtherNormalisation(_Frozen):
    """The ranking under the other reading of the stability constraint, from the same runs.

    Parameters
    ----------
    normalisation : {"thesis", "renormalised"}
        The other reading.
    order : tuple of str
        Highest evidence first.
    bayes_factors_2lnK : dict of str to dict of str to float
        2 ln K of every row over every column.
    best_over_next : BestOverNext
        The leader over the runner-up.
    """

    normalisation: Literal["thesis", "renormalised"]
    order: tuple[str, ...]
    bayes_factors_2lnK: dict[str, dict[str, float]]
    best_over_next: BestOverNext


class SensitivityEntry(_Frozen):
    """How every 2 ln K moves when the occupants' prior widths are scaled by one factor.

    Parameters
    ----------
    change_2lnK : dict of str to dict of str to float or None
        Change of each row's 2 ln K over each column (None where a model's scaled evidence cannot be told).
    scaled_parameters : dict of str to tuple of str
        Per model, the parameters and derived priors (by label) whose widths were scaled.
    posterior_cut : tuple of str
        Models whose scaled evidence cannot be told: a scaled box cannot hold their draws, or the draws cannot
        tell (a widened box's edge at them, or the importance weights' Pareto k above 0.5,
        :data:`hsiloop.inference.prior_scaling.MAX_PARETO_K`) and no new draws were made or they failed.
    cut_reasons : dict of str to str
        Per model in ``posterior_cut``, why.
    pareto_k : dict of str to float or None
        Per model, the Pareto tail index of the importance weights pi_scaled / pi over its draws; None where the
        weights are all equal (exact: boxes that still hold the draws) or were not computed (``posterior_cut``).
    change_log_z : dict of str to float or None
        Per model, the change of its own ln Z (None where ``posterior_cut``): where a 2 ln K's change comes from.
    change_log_z_error : dict of str to float or None
        Per model, the standard error of ``change_log_z`` (0 where exact; None where ``posterior_cut``).
    method : dict of str to {"importance", "tempered"} or None
        Per model, how ``change_log_z`` was computed: the importance ratio over the posterior's draws, or new
        draws by transitional MCMC where those cannot tell (None where ``posterior_cut``).
    scope : {"occupants", "controllers"}
        What was scaled: every prior of the occupants, or Table 4.3's controller boxes only.
    """

    change_2lnK: dict[str, dict[str, float | None]]
    scaled_parameters: dict[str, tuple[str, ...]]
    posterior_cut: tuple[str, ...]
    cut_reasons: dict[str, str]
    pareto_k: dict[str, float | None]
    change_log_z: dict[str, float | None]
    change_log_z_error: dict[str, float | None]
    method: dict[str, Literal["importance", "tempered"] | None]
    scope: Literal["occupants", "controllers"]


class VerdictSummary(_Frozen):
    """A condition's verdict, as text and as its parts.

    Parameters
    ----------
    text : str
        The verdict as a paragraph.
    evidence_best : str
        The evidence winner.
    prediction_best : str or None
        The held-out winner.
    evidence_tied : bool
        Whether the evidence cannot tell the leaders apart.
    prediction_tied : bool
        Whether the held-out scores cannot.
    provisional : tuple of str
        Why the verdict is provisional.
    evidence_best_beaten_by : str, optional
        The best candidate whose held-out score beats the evidence winner's by two paired standard errors
        (left out when none does).
    evidence_best_beaten_by_loo : str, optional
        The same by PSIS-LOO on the calibration hits (left out when none does). Evidence and prediction
        disagree when either is given.
    """

    text: str = Field(min_length=1)
    evidence_best: str
    prediction_best: str | None
    evidence_tied: bool
    prediction_tied: bool
    provisional: tuple[str, ...]
    evidence_best_beaten_by: str | None = _optional()
    evidence_best_beaten_by_loo: str | None = _optional()


class Selection(_Frozen):
    """One occupied condition's model selection.

    Parameters
    ----------
    order : tuple of str
        Highest evidence first.
    posterior_probability : dict of str to float
        Each model's posterior probability with equal prior probabilities.
    method : str
        The evidence method ranked by.
    prediction : dict of str to ScoreRanking, optional
        Per predictive score (``heldout_d3``, ``loo``), the ranking (two or more models).
    interpretation : tuple of Interpretation, optional
        Every pair's 2 ln K and label.
    best : str, optional
        The evidence winner.
    best_over_next : BestOverNext, optional
        The winner over the runner-up.
    other_normalisation : OtherNormalisation, optional
        The other reading's ranking, where every prior mass is known.
    prior_sensitivity : dict of str to SensitivityEntry, optional
        Per scaling factor of the prior widths.
    verdict : VerdictSummary, optional
        The verdict (two or more models).
    """

    order: tuple[str, ...] = Field(min_length=1)
    posterior_probability: dict[str, float]
    method: str
    prediction: dict[str, ScoreRanking] | None = _optional()
    interpretation: tuple[Interpretation, ...] | None = _optional()
    best: str | None = _optional()
    best_over_next: BestOverNext | None = _optional()
    other_normalisation: OtherNormalisation | None = _optional()
    prior_sensitivity: dict[str, SensitivityEntry] | None = _optional()
    verdict: VerdictSummary | None = _optional()


class ConditionSummary(_Frozen):
    """What was measured in one condition.

    Parameters
    ----------
    n_points : int
        FRF points per record.
    band_rad_s : tuple of float
        The band used [rad/s].
    exponential_tau_s : float or None
        The exponential window's time constant [s].
    roles : tuple of str
        The roles its records hold (D1, D2, D3).
    sources : tuple of str
        Where each record came from.
    """

    n_points: int
    band_rad_s: Interval
    exponential_tau_s: float | None
    roles: tuple[str, ...]
    sources: tuple[str, ...]


class GroupSummary(_Frozen):
    """A group predicted from its members' posteriors (eq. 4.2) against its records.

    Parameters
    ----------
    members : tuple of str
        The members' models.
    ppc_coverage : float
        Share of the group's points inside the predicted 95 % band.
    n_points : int
        Points compared.
    n_draws : int
        Draws used.
    """

    members: tuple[str, ...]
    ppc_coverage: float
    n_points: int
    n_draws: int


class PersonSummary(_Frozen):
    """A person of the study.

    Parameters
    ----------
    mass_kg : dict of str to float
        Mass measured per condition [kg].
    height_m : float or None
        Height [m].
    """

    mass_kg: dict[str, float]
    height_m: float | None


class CrowdBand(_Frozen):
    """Median and 95 % interval over draws.

    Parameters
    ----------
    median : float
        The median.
    interval_95 : tuple of float
        The central 95 % interval.
    """

    median: float
    interval_95: Interval


class CrowdMode(_Frozen):
    """One occupied mode of a crowd, over draws.

    Parameters
    ----------
    frequency_hz : CrowdBand
        Natural frequency [Hz].
    damping_ratio : CrowdBand
        Damping ratio.
    mixed_share : float
        Share of the draws in which people's own poles lie within the mode's half-power band: there the
        mode is mixed with theirs, and its frequency and damping ratio depend on the path that followed it
        (read the FRF).
    """

    frequency_hz: CrowdBand
    damping_ratio: CrowdBand
    mixed_share: Annotated[float, Field(ge=0, le=1)]


class CrowdSize(_Frozen):
    """One crowd size's occupied modes.

    Parameters
    ----------
    scale : float
        The crowd's scale (share of the full crowd).
    n_people : int
        People in it.
    modes : tuple of CrowdMode
        Each occupied mode, one-to-one with the empty modes.
    """

    scale: float
    n_people: int
    modes: tuple[CrowdMode, ...]


class CrowdEmptyMode(_Frozen):
    """An empty structural mode of the crowd's modal structure.

    Parameters
    ----------
    frequency_hz : float
        Natural frequency [Hz].
    damping_ratio : float
        Damping ratio.
    """

    frequency_hz: float
    damping_ratio: float


class CrowdFRF(_Frozen):
    """The largest crowd's FRF magnitude with its 95 % band, beside the empty structure's.

    Parameters
    ----------
    output : str
        Response point.
    input : str
        Excitation point.
    frequency_hz : tuple of float
        Frequencies [Hz].
    abs_lower_95 : tuple of float
        Lower edge of the 95 % band of |H|.
    abs_median : tuple of float
        Median |H|.
    abs_upper_95 : tuple of float
        Upper edge.
    abs_empty : tuple of float
        The empty structure's |H|.
    """

    output: str
    input: str
    frequency_hz: tuple[float, ...]
    abs_lower_95: tuple[float, ...]
    abs_median: tuple[float, ...]
    abs_upper_95: tuple[float, ...]
    abs_empty: tuple[float, ...]


class CrowdSummary(_Frozen):
    """The crowd stage's predictions.

    Parameters
    ----------
    who : str
        Who the crowd is.
    n_draws : int
        Draws.
    empty_modes : tuple of CrowdEmptyMode
        The empty modes.
    sizes : tuple of CrowdSize
        Per crowd size.
    frf : CrowdFRF, optional
        The largest crowd's FRF, where asked for.
    """

    who: str
    n_draws: int
    empty_modes: tuple[CrowdEmptyMode, ...]
    sizes: tuple[CrowdSize, ...]
    frf: CrowdFRF | None = _optional()


class Exceedance(_Frozen):
    """A measure over draws against its limit.

    Parameters
    ----------
    median : float
        Median of the measure.
    interval_95 : tuple of float
        Its central 95 % interval.
    probability : float
        Share of draws above the limit.
    standard_error : float
        Its Monte Carlo error.
    verdict : {"meets", "exceeds", "cannot tell"}
        The verdict.
    """

    median: float
    interval_95: Interval
    probability: float
    standard_error: float
    verdict: Literal["meets", "exceeds", "cannot tell"]


class HistoryBandEntry(_Frozen):
    """A time history's median and 95 % band over posterior draws.

    Parameters
    ----------
    lower, median, upper : tuple of float
        The draws' 2.5 %, 50 % and 97.5 % quantiles at each time [m/s^2].
    """

    lower: tuple[float, ...]
    median: tuple[float, ...]
    upper: tuple[float, ...]


class TransientHistory(_Frozen):
    """A transient load case's (weighted) acceleration over the draws, occupied and as mass only.

    Parameters
    ----------
    time_s : tuple of float
        Times from the force's start [s].
    occupied : HistoryBandEntry
        The occupied structure's band.
    mass_only : HistoryBandEntry or None
        The occupant as its mass (None where no mass is known).
    """

    time_s: tuple[float, ...]
    occupied: HistoryBandEntry
    mass_only: HistoryBandEntry | None


class ServiceabilityModel(_Frozen):
    """One model's check of a load case, occupied and with the occupant as mass only.

    Parameters
    ----------
    occupied : Exceedance
        The occupied structure.
    mass_only : Exceedance or None
        The occupant as its mass (None where no mass is known).
    text : str
        The check as a sentence.
    history : TransientHistory or None
        A transient load's acceleration band over time (None for a periodic load).
    """

    occupied: Exceedance
    mass_only: Exceedance | None
    text: str
    history: TransientHistory | None = _optional()


class ServiceabilityCase(_Frozen):
    """One ``[[serviceability]]`` load case.

    Parameters
    ----------
    limit : float
        The limit.
    source : str
        Where the limit came from.
    measure : str or None
        The measure (peak, rms, weighted_rms, mtvv, vdv, response_factor).
    weighting : str or None
        The ISO 2631-1 weighting.
    models : dict of str to ServiceabilityModel
        Per model checked.
    failures : dict of str to str
        Models not checked, and why.
    """

    limit: float
    source: str
    measure: str | None
    weighting: str | None
    models: dict[str, ServiceabilityModel]
    failures: dict[str, str]


class StudyFilesEntry(_Frozen):
    """The files a study wrote, relative to the output folder.

    Parameters
    ----------
    tables : tuple of str
        Table files.
    figures : dict of str to str
        Figure files by key.
    posteriors : dict of str to str
        netCDF posteriors by model.
    """

    tables: tuple[str, ...]
    figures: dict[str, str]
    posteriors: dict[str, str]


class StudySummary(_Frozen):
    """The summary of one study.

    Parameters
    ----------
    description : str
        The study's description.
    source : str
        Its file.
    seed : int
        Its seed.
    error_form : str
        The likelihood's error form.
    evidence_normalisation : {"thesis", "renormalised"}
        Its reading of the stability constraint.
    evidence_normalisation_note : str
        That reading, in words.
    conditions : dict of str to ConditionSummary
        What was measured.
    structure : StructureSummary
        The empty structure.
    models : dict of str to ModelSummary or FailedModel
        The candidates.
    bayes_factors_2lnK : dict of str to dict of str to float or None
        2 ln K of every row over every column of the same condition.
    model_selection : dict of str to Selection
        Per occupied condition.
    groups : dict of str to GroupSummary
        The groups.
    people : dict of str to PersonSummary
        The people.
    failures : dict of str to str
        Stages that failed, and why.
    between_hits : str
        The model of the variability between hits, in words.
    warnings : tuple of str
        What to doubt.
    run_times_s : dict of str to float
        Each stage's time [s].
    crowd : CrowdSummary, optional
        The crowd stage's predictions.
    serviceability : dict of str to ServiceabilityCase, optional
        The load cases.
    files : StudyFilesEntry, optional
        The files written (set once they are).
    """

    description: str
    source: str
    seed: int
    error_form: str
    evidence_normalisation: Literal["thesis", "renormalised"]
    evidence_normalisation_note: str
    conditions: dict[str, ConditionSummary]
    structure: StructureSummary
    models: dict[str, Annotated[ModelSummary | FailedModel, Field(discriminator="status")]]
    bayes_factors_2lnK: dict[str, dict[str, float | None]]
    model_selection: dict[str, Selection]
    groups: dict[str, GroupSummary]
    people: dict[str, PersonSummary]
    crowd: CrowdSummary | None = _optional()
    serviceability: dict[str, ServiceabilityCase] | None = _optional()
    failures: dict[str, str]
    between_hits: str
    warnings: tuple[str, ...]
    run_times_s: dict[str, float]
    files: StudyFilesEntry | None = _optional()

    def calibrated(self) -> dict[str, ModelSummary]:
        """The candidates whose calibration succeeded.

        Returns
        -------
        dict of str to ModelSummary
        """
        return {name: m for name, m in self.models.items() if isinstance(m, ModelSummary)}

    def model_label(self, model: str) -> str:
        """A model's name as a verdict line shows it: marked where its chains did not converge.

        Parameters
        ----------
        model : str
            A candidate's name.

        Returns
        -------
        str
        """
        m = self.models.get(model)
        return f"{model} [NOT CONVERGED]" if isinstance(m, ModelSummary) and not m.diagnostics.converged else model


class RunSummary(_Frozen):
    """The summary of a run of one or more studies: ``summary.json``.

    Parameters
    ----------
    schema_version : int
        The layout's version.
    studies : dict of str to StudySummary
        Each study.
    software : dict of str to str
        Versions of Python, hsiloop and the libraries.
    phase_times_s : dict of str to float
        Time of each phase of the run [s].
    workers : int
        Worker processes.
    total_run_time_s : float
        Wall time [s].
    """

    schema_version: int
    studies: dict[str, StudySummary]
    software: dict[str, str]
    phase_times_s: dict[str, float]
    workers: int = Field(ge=1)
    total_run_time_s: float = Field(ge=0)

    def to_json(self) -> dict[str, Any]:
        """The summary as ``summary.json`` holds it (the one serializer).

        Returns
        -------
        dict
            Plain JSON types only.
        """
        return self.model_dump(mode="json", by_alias=True)

    @classmethod
    def from_json(cls, document: dict[str, Any]) -> RunSummary:
        """Read a ``summary.json`` document back (its schema version must be this hsiloop's).

        Parameters
        ----------
        document : dict
            The file's content.

        Returns
        -------
        RunSummary

        Raises
        ------
        HsiloopError
            Naming the first offending key path, what was expected and what was received.
        """
        from pydantic import ValidationError

        from ..errors import HsiloopError
        from .summary import SCHEMA_VERSION

        version = document.get("schema_version") if isinstance(document, dict) else None
        if version != SCHEMA_VERSION:
            raise HsiloopError(f"summary.json: schema_version: expected {SCHEMA_VERSION}, received {version!r}")
        try:
            return cls.model_validate(document)
        except ValidationError as exc:
            first = exc.errors()[0]
            loc = list(first["loc"])
            # pydantic names the model's status (the union's tag) in the path: models.PI.ok.n_draws.
            loc = [x for i, x in enumerate(loc) if not (i >= 2 and loc[i - 2] == "models" and x in ("ok", "failed"))]
            where = ".".join(map(str, loc)) or "(top)"
            raise HsiloopError(
                f"summary.json: {where}: {first['msg']}, received {first.get('input')!r}"[:500]
            ) from None
