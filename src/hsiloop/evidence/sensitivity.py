"""How a model's evidence, and every 2 ln K, move when the occupants' prior widths are scaled (issue 11, section 5).

Every prior of an occupant is scaled: a controller's boxes, a body's boxes and literature priors, a mass's
prior, and the derived priors over them (a body's resonance and damping ratio), by the rules of
:mod:`hsiloop.inference.prior_scaling`. The structure's prior (the empty structure's posterior, shared by
every model) and the noise stay.

A model's scaled evidence follows from its base evidence and its posterior's draws, without a new
integration: ln Z_scaled - ln Z = ln E_post[pi_scaled / pi], by Pareto-smoothed importance sampling
(:func:`hsiloop.inference.prior_scaling.evidence_ratio`). That is exact for a uniform box that still holds
the draws, so the change of a 2 ln K is then the prior's alone, with no Monte Carlo noise of two
integrations. Where the draws cannot tell (a scaled box that cannot hold them, a widened box whose edge
they lean on, or a Pareto k above :data:`~hsiloop.inference.prior_scaling.MAX_PARETO_K`: a wider prior on a
parameter the data barely inform), the change is not given.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import HsiloopError
from ..inference.distributions import Uniform
from ..inference.prior_mass import log_prior_mass
from ..inference.prior_scaling import EvidenceRatio, evidence_ratio, scale_prior
from ..inference.update import UpdateResult
from .models import _samples, _target, _vegas
from .selection import bayes_factor_table

__all__ = ["CONTROLLER_PARAMETERS", "SCOPES", "WidthChange", "prior_sensitivity", "width_changes"]

logger = logging.getLogger(__name__)

#: The controllers' parameters, whose uniform boxes (Table 4.3) ``scope="controllers"`` scales.
CONTROLLER_PARAMETERS = ("kp", "td", "ti")

#: What a sensitivity scales: every prior of the occupants, or Table 4.3's controller boxes only.
SCOPES = ("occupants", "controllers")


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
        change of the log prior mass); None where the draws cannot tell (see ``reason``).
    """

    factor: float
    scaled: tuple[str, ...]
    unscaled: tuple[str, ...]
    ratio: EvidenceRatio
    log_z_change: float | None

    @property
    def reason(self) -> str | None:
        """Why the draws cannot tell this change (None when they can)."""
        return None if self.log_z_change is not None else self.ratio.reason


def _check(factors: Sequence[float], scope: str, normalisation: str, caller: str) -> None:
    if scope not in SCOPES:
        raise HsiloopError(f"{caller}: scope must be 'occupants' or 'controllers', received {scope!r}")
    if normalisation not in ("thesis", "renormalised"):
        raise HsiloopError(f"{caller}: normalisation must be 'thesis' or 'renormalised', received {normalisation!r}")
    for factor in factors:
        if isinstance(factor, bool) or not isinstance(factor, (int, float)) or not np.isfinite(factor) or factor <= 0:
            raise HsiloopError(f"{caller}: factors must be finite numbers > 0, received {factor!r}")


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


def _changes(
    result: UpdateResult, samples: np.ndarray, seed: int, factors: Sequence[float], normalisation: str, scope: str
) -> tuple[WidthChange, ...]:
    """:func:`width_changes` on given draws; ``seed`` is that of the prior-mass estimates (renormalised)."""
    names = _scaled_parameters(result, scope)
    base_mass: float | None = None
    out = []
    for factor in factors:
        s = scale_prior(result.prior, float(factor), parameters=names, draws=samples)
        ratio = evidence_ratio(result.prior, s, samples)
        delta: float | None = None
        if ratio.reliable and s.prior is not None:
            delta = ratio.log_ratio
            if normalisation == "renormalised" and (s.prior.has_factors or result.prior.has_factors):
                if base_mass is None:
                    base_mass = log_prior_mass(result.prior, np.random.default_rng(seed))[0]
                delta -= log_prior_mass(s.prior, np.random.default_rng(seed))[0] - base_mass
        out.append(WidthChange(float(factor), tuple(s.scaled), tuple(s.unscaled), ratio, delta))
    return tuple(out)


def width_changes(
    result: UpdateResult,
    rng: int | np.random.Generator,
    *,
    factors: Sequence[float] = (0.1, 10.0),
    normalisation: str = "thesis",
    scope: str = "occupants",
    n_draws: int = 4000,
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
    return _changes(result, samples, int(rng.integers(2**31)), factors, normalisation, scope)


def prior_sensitivity(
    results: Mapping[str, UpdateResult],
    rng: int | np.random.Generator,
    *,
    factors: Sequence[float] = (0.1, 10.0),
    normalisation: str = "thesis",
    neval: int = 20_000,
    scope: str = "occupants",
    base_log_z: Mapping[str, float] | None = None,
) -> dict:
    """How each 2 ln K moves when the occupants' prior widths are scaled (see the module's text).

    ``scope="controllers"`` scales only Table 4.3's uniform controller boxes, as this function did before
    2026-12-21. A model whose draws cannot tell at a factor is listed in that factor's ``cut``; its changes
    are None and the others go on.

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

    Returns
    -------
    dict
        ``{"base": table, factor: {"table", "change", "scaled", "cut", "cut_reasons", "pareto_k", "log_z_change",
        "scope"}}``: the Bayes-factor tables, the change of every 2 ln K from the base, what was scaled per
        model (parameters and derived priors by label), the models whose draws could not tell and why, each
        model's Pareto k and the change of its own ln Z (None where cut).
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
    changes = {name: _changes(r, *draws[name], factors, normalisation, scope) for name, r in results.items()}
    base_table = bayes_factor_table(base)
    out: dict = {"base": base_table}
    for i, factor in enumerate(factors):
        at = {name: c[i] for name, c in changes.items()}
        for name, c in at.items():
            if c.unscaled:
                logger.info("prior_sensitivity: %s's priors of %s have no width to scale", name, ", ".join(c.unscaled))
            if c.log_z_change is None:
                logger.info("prior_sensitivity: scaling by %g, %s's draws cannot tell: %s", factor, name, c.reason)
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
            "scope": scope,
        }
    return out
