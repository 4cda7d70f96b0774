"""How a model's evidence, and every 2 ln K, move when the occupants' prior widths are scaled (issue 11, section 5).

Every prior of an occupant is scaled: a controller's boxes, a body's boxes and literature priors, a mass's
prior, and the derived priors over them (a body's resonance and damping ratio), by the rules of
:mod:`hsiloop.inference.prior_scaling`. The structure's prior (the empty structure's posterior, shared by
every model) and the noise stay.

A model's scaled evidence follows from its base evidence and its posterior's draws, without a new
integration: ln Z_scaled - ln Z = ln E_post[pi_scaled / pi], by Pareto-smoothed importance sampling
(:func:`hsiloop.inference.prior_scaling.evidence_ratio`). That is exact for a uniform box that still holds
the draws, so the change of a 2 ln K is then the prior's alone, with no Monte Carlo noise of two
integrations. Where the draws cannot tell (a widened box whose edge they lean on, or a Pareto k above
:data:`~hsiloop.inference.prior_scaling.MAX_PARETO_K`: a narrower prior that conflicts with the data, or a
wider one on a parameter the data barely inform), new draws are made: transitional MCMC
(:func:`~hsiloop.evidence.tmcmc_evidence`) from a reference around the posterior's draws to the scaled
posterior, and from the same reference, with the same random numbers, to the base posterior; the change is
the difference of the two ln Z, its error that of both. Measured on the model-selection benchmark's PID
seed 100 (2026-12-21, 3 runs of 1000): for PI's boxes, where the ratio is exact, the tempered change was
within 0.09 nats (1.4 reported errors) of it at every factor; for the SDOF body at x0.5 (Pareto k 0.37)
-12.44 +- 0.11 against the ratio's -12.45 +- 0.04; at x0.1, where the ratio cannot tell (k 13.9),
-376.7 +- 0.07. Where a scaled box cannot hold the draws (narrower than their range), no change is given.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from ..errors import HsiloopError
from ..inference.distributions import Uniform
from ..inference.prior_mass import log_prior_mass
from ..inference.prior_scaling import EvidenceRatio, check_width_factor, evidence_ratio, scale_prior
from ..inference.update import UpdateResult
from .estimate import NORMALISATIONS
from .models import _samples, _target, _vegas
from .selection import bayes_factor_table
from .tmcmc_evidence import tmcmc_evidence

__all__ = [
    "CONTROLLER_PARAMETERS",
    "SCOPES",
    "TEMPERED_RUNS",
    "TEMPERED_SAMPLES",
    "Scope",
    "WidthChange",
    "prior_sensitivity",
    "width_changes",
]

logger = logging.getLogger(__name__)

#: The controllers' parameters, whose uniform boxes (Table 4.3) ``scope="controllers"`` scales.
CONTROLLER_PARAMETERS = ("kp", "td", "ti")

#: What a sensitivity scales: every prior of the occupants, or Table 4.3's controller boxes only.
Scope = Literal["occupants", "controllers"]
SCOPES: tuple[str, ...] = get_args(Scope)

#: Transitional-MCMC runs and their population where the draws cannot tell a change: errors of 0.07-0.11
#: nats on the benchmark's PID seed 100 (module text), 25-60 s per factor and model on one core.
TEMPERED_RUNS, TEMPERED_SAMPLES = 3, 1000


@dataclass(frozen=True)
class WidthChange:
    """One model's evidence with its occupants' prior widths scaled by one factor.

    Parameters
    ----------
    factor : float
        The scaling of the widths.
    scaled : tuple of str
        What was scaled: parameters, and derived priors by label.
    unscaled : tuple of str
        Scaled parameters whose prior has no width defined (kept as they were).
    ratio : EvidenceRatio
        ln Z_scaled - ln Z by importance sampling over the posterior's draws, with its Pareto k.
    log_z_change : float or None
        The change of the model's ln Z in the reading asked for (the renormalised reading also subtracts the
        change of the log prior mass); None where neither method can tell it (see ``reason``).
    error : float
        The standard error of ``log_z_change`` (0 where exact, nan where None).
    method : {"importance", "tempered"} or None
        How it was computed: the importance ratio over the posterior's draws, or new draws by transitional MCMC
        where those cannot tell; None where neither could.
    reason : str or None
        Why ``log_z_change`` is None (None when it is given).
    """

    factor: float
    scaled: tuple[str, ...]
    unscaled: tuple[str, ...]
    ratio: EvidenceRatio
    log_z_change: float | None
    error: float
    method: str | None
    reason: str | None


def _check(factors: Sequence[float], scope: str, normalisation: str, caller: str) -> None:
    if scope not in SCOPES:
        raise HsiloopError(f"{caller}: scope must be 'occupants' or 'controllers', received {scope!r}")
    if normalisation not in NORMALISATIONS:
        raise HsiloopError(f"{caller}: normalisation must be 'thesis' or 'renormalised', received {normalisation!r}")
    for factor in factors:
        check_width_factor(factor, caller=caller, field="each of factors")


def _scaled_parameters(result: UpdateResult, scope: str) -> list[str]:
    """The parameters a sensitivity study scales in one model: its occupants' (all, or the controllers' only)."""
    model = result.model
    slices = getattr(model, "parameter_slices", ())[1:]  # a ClosedLoop: the structure's first, then each occupant's
    names = list(model.parameter_names)
    out = [n for sl in slices for n in names[sl]]
    if scope == "controllers":
        out = [
            n
            for n in out
            if n.split(".")[-1] in CONTROLLER_PARAMETERS and isinstance(result.prior.blocks.get(n), Uniform)
        ]
    return out


def _tempered(target, samples: np.ndarray, seed: int, normalisation: str):
    return tmcmc_evidence(
        target, samples, seed, n_runs=TEMPERED_RUNS, n_samples=TEMPERED_SAMPLES, normalisation=normalisation
    )


def _changes(
    result: UpdateResult,
    samples: np.ndarray,
    seed: int,
    factors: Sequence[float],
    normalisation: str,
    scope: str,
    tempered: bool,
) -> tuple[WidthChange, ...]:
    """:func:`width_changes` on given draws; ``seed`` is that of the prior-mass estimates and of the tempering."""
    names = _scaled_parameters(result, scope)
    base_mass: float | None = None
    base_tempered = None
    out = []
    for factor in factors:
        s = scale_prior(result.prior, float(factor), parameters=names, draws=samples)
        ratio = evidence_ratio(result.prior, s, samples)
        delta: float | None = None
        error, method, reason = float("nan"), None, ratio.reason or None
        if ratio.reliable and s.prior is not None:
            delta, error, method, reason = ratio.log_ratio, ratio.error, "importance", None
            if normalisation == "renormalised" and (s.prior.has_factors or result.prior.has_factors):
                if base_mass is None:
                    base_mass = log_prior_mass(result.prior, np.random.default_rng(seed))[0]
                delta -= log_prior_mass(s.prior, np.random.default_rng(seed))[0] - base_mass
        elif tempered and s.prior is not None and getattr(result, "likelihood", None) is not None:
            # New draws: both paths start from one reference with the same random numbers, so their errors
            # partly cancel in the difference.
            try:
                if base_tempered is None:
                    base_tempered = _tempered(_target(result), samples, seed, normalisation)
                scaled = _tempered(_target(result, s.prior), samples, seed, normalisation)
            except HsiloopError as exc:
                reason = f"{ratio.reason}; transitional MCMC could not tell either: {exc}"
            else:
                delta = scaled.log_evidence - base_tempered.log_evidence
                error = float(np.hypot(scaled.error, base_tempered.error))
                method, reason = "tempered", None
        out.append(WidthChange(float(factor), tuple(s.scaled), tuple(s.unscaled), ratio, delta, error, method, reason))
    return tuple(out)


def width_changes(
    result: UpdateResult,
    rng: int | np.random.Generator,
    *,
    factors: Sequence[float] = (0.1, 10.0),
    normalisation: str = "thesis",
    scope: Scope = "occupants",
    n_draws: int = 4000,
    tempered: bool = True,
) -> tuple[WidthChange, ...]:
    """How one calibrated model's ln Z moves when its occupants' prior widths are scaled.

    Parameters
    ----------
    result : UpdateResult
        A calibration (its prior and posterior draws).
    rng : int or numpy.random.Generator
        Which of the posterior's draws are used, and the prior-mass estimates (renormalised reading).
    factors : sequence of float
        Scalings of the prior widths (> 0).
    normalisation : {"thesis", "renormalised"}
        The reading.
    scope : {"occupants", "controllers"}
        Every prior of the occupants, or Table 4.3's controller boxes only.
    n_draws : int
        Posterior draws of the importance ratio (all of them where there are fewer).
    tempered : bool
        Where the draws cannot tell a change, make new ones by transitional MCMC (:data:`TEMPERED_RUNS` runs of
        :data:`TEMPERED_SAMPLES`; needs the result's likelihood); False leaves the change None.

    Returns
    -------
    tuple of WidthChange
        One per factor, in order.
    """
    _check(factors, scope, normalisation, "width_changes")
    if isinstance(n_draws, bool) or not isinstance(n_draws, int) or n_draws < 100:
        raise HsiloopError(f"width_changes: n_draws must be an integer >= 100, received {n_draws!r}")
    rng = np.random.default_rng(rng)
    samples = _samples(result, rng, n_draws)
    return _changes(result, samples, int(rng.integers(2**31)), factors, normalisation, scope, bool(tempered))


def prior_sensitivity(
    results: Mapping[str, UpdateResult],
    rng: int | np.random.Generator,
    *,
    factors: Sequence[float] = (0.1, 10.0),
    normalisation: str = "thesis",
    neval: int = 20_000,
    scope: Scope = "occupants",
    base_log_z: Mapping[str, float] | None = None,
    tempered: bool = True,
) -> dict:
    """How each 2 ln K moves when the occupants' prior widths are scaled (see the module's text).

    ``scope="controllers"`` scales only Table 4.3's uniform controller boxes, as this function did before
    2026-12-21. A model whose change neither method can tell at a factor is listed in that factor's ``cut``;
    its changes are None and the others go on.

    Parameters
    ----------
    results : mapping of str to UpdateResult
        The calibrated candidates of one condition.
    rng : int or numpy.random.Generator
        Randomness of the draws used and of the Vegas runs.
    factors : sequence of float
        Scalings of the prior widths (> 0).
    normalisation : {"thesis", "renormalised"}
        The reading.
    neval : int
        Vegas' evaluations per iteration, for a model without a base ln Z.
    scope : {"occupants", "controllers"}
        Every prior of the occupants, or Table 4.3's controller boxes only.
    base_log_z : mapping of str to float, optional
        Models' ln Z already estimated in this reading (the evidence stage's): their base, instead of a new
        Vegas run. Models not in it get one.
    tempered : bool
        Where a model's draws cannot tell its change, make new ones (see :func:`width_changes`).

    Returns
    -------
    dict
        ``{"base": table, factor: {"table", "change", "scaled", "cut", "cut_reasons", "pareto_k", "log_z_change",
        "log_z_change_error", "method", "scope"}}``: the Bayes-factor tables, the change of every 2 ln K from the
        base, what was scaled per model (parameters and derived priors by label), the models whose change
        could not be told and why, each model's Pareto k, the change of its own ln Z with its error and how it
        was computed (None where cut).
    """
    _check(factors, scope, normalisation, "prior_sensitivity")
    given = dict(base_log_z or {})
    if not all(isinstance(v, (int, float)) and np.isfinite(v) for v in given.values()):
        raise HsiloopError(f"prior_sensitivity: base_log_z must hold finite numbers, received {given!r}")
    rng = np.random.default_rng(rng)
    draws = {name: (_samples(r, rng), int(rng.integers(2**31))) for name, r in results.items()}
    base = {
        name: float(given[name])
        if name in given
        else _vegas(_target(r), *draws[name], neval=neval, normalisation=normalisation, label=name).log_evidence
        for name, r in results.items()
    }
    changes = {
        name: _changes(r, *draws[name], factors, normalisation, scope, bool(tempered)) for name, r in results.items()
    }
    base_table = bayes_factor_table(base)
    out: dict = {"base": base_table}
    for i, factor in enumerate(factors):
        at = {name: c[i] for name, c in changes.items()}
        for name, c in at.items():
            if c.unscaled:
                logger.info("prior_sensitivity: %s's priors of %s have no width to scale", name, ", ".join(c.unscaled))
            if c.log_z_change is None:
                logger.info("prior_sensitivity: scaling by %g, %s's change cannot be told: %s", factor, name, c.reason)
            elif c.method == "tempered":
                logger.info(
                    "prior_sensitivity: scaling by %g, %s's change by new draws: %s", factor, name, c.ratio.reason
                )
        values = {name: base[name] + c.log_z_change for name, c in at.items() if c.log_z_change is not None}
        table = bayes_factor_table(values) if len(values) >= 2 else None
        change = {
            a: {
                b: (
                    (table.two_ln_k[a][b] - base_table.two_ln_k[a][b])
                    if table is not None and a in values and b in values
                    else None
                )
                for b in base_table.models
            }
            for a in base_table.models
        }
        out[factor] = {
            "table": table,
            "change": change,
            "scaled": {name: list(c.scaled) for name, c in at.items()},
            "cut": [name for name, c in at.items() if c.log_z_change is None],
            "cut_reasons": {name: c.reason for name, c in at.items() if c.log_z_change is None},
            "pareto_k": {name: c.ratio.pareto_k for name, c in at.items()},
            "log_z_change": {name: c.log_z_change for name, c in at.items()},
            "log_z_change_error": {name: (c.error if c.log_z_change is not None else None) for name, c in at.items()},
            "method": {name: c.method for name, c in at.items()},
            "scope": scope,
        }
    return out
