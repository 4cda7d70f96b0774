"""Evidence of calibrated models by both methods, and its sensitivity to the occupants' prior widths."""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence

import numpy as np

from ..errors import HsiloopError
from ..inference.distributions import Uniform
from ..inference.prior import JointPrior
from ..inference.prior_mass import log_prior_mass, log_prior_mass_parts
from ..inference.prior_scaling import evidence_ratio, scale_prior
from ..inference.target import Target
from ..inference.update import UpdateResult
from .estimate import EVIDENCE_METHODS, EvidenceEstimate, agreement
from .selection import bayes_factor_table
from .tmcmc_evidence import tmcmc_evidence
from .vegas_integration import vegas_evidence

__all__ = ["CONTROLLER_PARAMETERS", "model_evidence", "prior_sensitivity"]

logger = logging.getLogger(__name__)

#: The controllers' parameters, whose uniform boxes (Table 4.3) ``prior_sensitivity(scope="controllers")`` scales.
CONTROLLER_PARAMETERS = ("kp", "td", "ti")


def _target(result: UpdateResult, prior: JointPrior | None = None) -> Target:
    if result.likelihood is None:
        raise HsiloopError("model_evidence: the calibration result carries no likelihood")
    return Target(prior or result.prior, result.likelihood)


def _samples(result: UpdateResult, rng: np.random.Generator, n: int = 4000) -> np.ndarray:
    flat = result.samples()
    return flat[rng.choice(flat.shape[0], min(n, flat.shape[0]), replace=False)]


def _vegas(
    target: Target,
    samples: np.ndarray,
    seed: int,
    *,
    neval: int,
    normalisation: str,
    label: str,
    n_repeats: int = 20,
    prior_mass: tuple[float, float] | None = None,
) -> EvidenceEstimate:
    """Vegas, retried with twice the evaluations (and new random numbers) when its chi-square test fails.

    Q < 0.05 also happens to 5 % of sound runs; three failures in a row are an error.
    """
    for attempt in range(2):
        try:
            return vegas_evidence(
                target,
                samples,
                seed + attempt,
                neval=neval * 2**attempt,
                n_repeats=n_repeats,
                normalisation=normalisation,
                prior_mass=prior_mass,
            )
        except HsiloopError as exc:
            if "chi-square" not in str(exc):
                raise
            logger.info("%s: %s; retrying with %d evaluations per iteration", label, exc, neval * 2 ** (attempt + 1))
    return vegas_evidence(
        target,
        samples,
        seed + 2,
        neval=neval * 4,
        n_repeats=n_repeats,
        normalisation=normalisation,
        prior_mass=prior_mass,
    )


def model_evidence(
    result: UpdateResult,
    rng: int | np.random.Generator,
    *,
    normalisation: str = "thesis",
    neval: int = 20_000,
    n_repeats: int = 20,
    tmcmc_runs: int = 5,
    tmcmc_samples: int = 2000,
    methods: Sequence[str] = ("vegas", "tmcmc"),
) -> dict[str, EvidenceEstimate]:
    """Log Z of a calibrated model by Vegas and by transitional MCMC (D2, the calibration data).

    A disagreement larger than three combined errors is logged as a warning
    and flagged in both estimates' details (``"agree": False``). ``methods``
    may name just one of the two; no agreement is then checked.

    Parameters
    ----------
    result : UpdateResult
        A calibration (its prior, likelihood and posterior draws).
    rng : int or numpy.random.Generator
        Randomness of both methods and of the prior-mass estimate.
    normalisation : {"thesis", "renormalised"}
        The reading reported (the other is one subtraction away: ``log_prior_mass``).
    neval, n_repeats : int
        Vegas' evaluations per iteration and its frozen-grid iterations.
    tmcmc_runs, tmcmc_samples : int
        Transitional-MCMC runs and their population.
    methods : sequence of {"vegas", "tmcmc"}
        Which methods.

    Returns
    -------
    dict of str to EvidenceEstimate
        By method; each carries the prior's mass parts in ``details["prior_mass_parts"]``.
    """
    unknown = [m for m in methods if m not in EVIDENCE_METHODS]
    if unknown or not methods:
        raise HsiloopError(f"model_evidence: methods must be some of 'vegas', 'tmcmc', received {list(methods)!r}")
    rng = np.random.default_rng(rng)
    samples = _samples(result, rng)
    target = _target(result)
    vegas_seed, tmcmc_seed = (int(x) for x in rng.integers(2**31, size=2))
    # The prior's mass, once per model: each part alone (where the mass comes
    # from: stability, derived priors, constraints) and all together, shared
    # by both methods (it was estimated three times before).
    try:
        parts: dict[str, tuple[float, float]] | None = log_prior_mass_parts(
            result.prior, np.random.default_rng(int(rng.integers(2**31)))
        )
    except HsiloopError:
        if normalisation == "renormalised":
            raise
        parts = None  # the other reading is then not available
    prior_mass = parts["total"] if parts is not None else (float("nan"), float("nan"))
    out = {}
    if "vegas" in methods:
        out["vegas"] = _vegas(
            target,
            samples,
            vegas_seed,
            neval=neval,
            n_repeats=n_repeats,
            normalisation=normalisation,
            label=result.model.kind,
            prior_mass=prior_mass,
        )
    if "tmcmc" in methods:
        out["tmcmc"] = tmcmc_evidence(
            target,
            samples,
            tmcmc_seed,
            n_runs=tmcmc_runs,
            n_samples=tmcmc_samples,
            normalisation=normalisation,
            prior_mass=prior_mass,
        )
    if parts is not None:
        for estimate in out.values():
            estimate.details["prior_mass_parts"] = parts
    if len(out) < 2:
        return out
    vegas, tm = out["vegas"], out["tmcmc"]
    ok, z = agreement(vegas, tm)
    if not ok:
        logger.warning(
            "%s: Vegas and TMCMC log Z disagree by %.1f combined errors (%.3f vs %.3f)",
            result.model.kind,
            z,
            vegas.log_evidence,
            tm.log_evidence,
        )
    for estimate in (vegas, tm):
        estimate.details.update({"agree": ok, "disagreement_in_errors": z})
    return {"vegas": vegas, "tmcmc": tm}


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


def prior_sensitivity(
    results: Mapping[str, UpdateResult],
    rng: int | np.random.Generator,
    *,
    factors: Sequence[float] = (0.1, 10.0),
    normalisation: str = "thesis",
    neval: int = 20_000,
    scope: str = "occupants",
) -> dict:
    """How each 2 ln K moves when the occupants' prior widths are scaled.

    Every prior of an occupant is scaled (issue 11, section 5): a controller's boxes, a body's boxes and
    literature priors, a mass's prior, and the derived priors over them (a body's resonance and damping
    ratio), by the rules of :mod:`hsiloop.inference.prior_scaling`; the structure's prior (the empty
    structure's posterior, shared by every model) and the noise stay. ``scope="controllers"`` scales only
    Table 4.3's uniform controller boxes, as this function did before 2026-12-21.

    Each model's scaled evidence follows from its base evidence (Vegas) and its
    posterior's draws, without a new integration: ln Z_scaled - ln Z = ln E_post[pi_scaled
    / pi] by Pareto-smoothed importance sampling
    (:func:`hsiloop.inference.prior_scaling.evidence_ratio`; exact for a uniform box that
    still holds the draws, so the change of a 2 ln K is the prior's alone, with no Monte
    Carlo noise of two integrations; the renormalised reading also subtracts the change of
    the log prior mass). Where the draws cannot tell (a scaled box that cannot hold them, a
    widened box whose edge they lean on, or a Pareto k above
    :data:`~hsiloop.inference.prior_scaling.MAX_PARETO_K`: a wider prior on a parameter the
    data barely inform), the model is listed in ``cut``; its changes are None and the others
    go on.

    Parameters
    ----------
    results : mapping of str to UpdateResult
        The calibrated candidates of one condition.
    rng : int or numpy.random.Generator
        Randomness of the Vegas runs.
    factors : sequence of float
        Scalings of the prior widths (> 0).
    normalisation : {"thesis", "renormalised"}
        The reading.
    neval : int
        Vegas' evaluations per iteration.
    scope : {"occupants", "controllers"}
        Every prior of the occupants, or Table 4.3's controller boxes only.

    Returns
    -------
    dict
        ``{"base": table, factor: {"table", "change", "scaled", "cut", "cut_reasons", "pareto_k", "log_z_change",
        "scope"}}``: the Bayes-factor tables, the
        change of every 2 ln K from the base, what was scaled per model (parameters and derived priors by label),
        the models whose draws could not tell and why, each model's Pareto k and the change of its own ln Z (None where cut).
    """
    if scope not in ("occupants", "controllers"):
        raise HsiloopError(f"prior_sensitivity: scope must be 'occupants' or 'controllers', received {scope!r}")
    for factor in factors:
        if not isinstance(factor, (int, float)) or not np.isfinite(factor) or not factor > 0:
            raise HsiloopError(f"prior_sensitivity: factors must be finite numbers > 0, received {factor!r}")
    rng = np.random.default_rng(rng)
    draws = {name: (_samples(r, rng), int(rng.integers(2**31))) for name, r in results.items()}
    base = {
        name: _vegas(_target(r), *draws[name], neval=neval, normalisation=normalisation, label=name).log_evidence
        for name, r in results.items()
    }
    base_table = bayes_factor_table(base)
    base_mass: dict[str, float] = {}
    out: dict = {"base": base_table}
    for factor in factors:
        values, scaled, cut, pareto_k, reasons = {}, {}, [], {}, {}
        for name, r in results.items():
            samples, seed = draws[name]
            s = scale_prior(r.prior, factor, parameters=_scaled_parameters(r, scope), draws=samples)
            scaled[name] = list(s.scaled)
            if s.unscaled:
                logger.info("prior_sensitivity: %s's priors of %s have no width to scale", name, ", ".join(s.unscaled))
            ratio = evidence_ratio(r.prior, s, samples)
            pareto_k[name] = ratio.pareto_k
            if not ratio.reliable or s.prior is None:
                logger.info("prior_sensitivity: scaling by %g, %s's draws cannot tell: %s", factor, name, ratio.reason)
                cut.append(name)
                reasons[name] = ratio.reason
                continue
            delta = ratio.log_ratio
            if normalisation == "renormalised" and (s.prior.has_factors or r.prior.has_factors):
                if name not in base_mass:
                    base_mass[name] = log_prior_mass(r.prior, np.random.default_rng(seed))[0]
                delta -= log_prior_mass(s.prior, np.random.default_rng(seed))[0] - base_mass[name]
            values[name] = base[name] + delta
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
            "scaled": scaled,
            "cut": cut,
            "cut_reasons": reasons,
            "pareto_k": pareto_k,
            "log_z_change": {n: (values[n] - base[n] if n in values else None) for n in base},
            "scope": scope,
        }
    return out
