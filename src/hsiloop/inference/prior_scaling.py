"""A prior made wider or narrower by a factor, for the evidence's sensitivity to how vague the priors were.

Issue 11, section 5: the sensitivity of 2 ln K to the prior widths must cover every prior of an
occupant, not only Table 4.3's controller boxes: a body's literature priors (an adult mass, a
resonance near 5 Hz, a damping ratio near 0.4) and its derived priors weigh its evidence as much as
a controller's boxes weigh the controller's. Each form has one natural width, scaled by the factor
about its centre:

* ``Uniform``: the width. The box keeps its centre unless the posterior's draws would fall outside
  (or a box of a non-negative parameter would cross zero); it is then moved, as little as possible,
  to hold them (narrowing Table 4.3's +-1e4 boxes keeps them centred at zero; narrowing an SDOF
  body's 1-1000 kN/m stiffness box holds its draws near 75 kN/m instead of cutting them);
* ``Normal``, ``LogNormal``, ``TruncatedNormal``: sigma (of log x for the log-normal); a truncated
  normal keeps its bounds (physical limits such as a damping ratio in [0.05, 1]);
* ``Gamma`` and ``InverseGamma``: the standard deviation, the mean kept (an inverse gamma needs
  alpha > 2, a finite variance, or it is left as it is);
* ``MultivariateNormal``: the covariance, by the factor squared.

Derived priors are scaled alike when every parameter they use is scaled. Constraints and the
stability condition are not widths and stay.

The evidence under the scaled prior follows from the posterior's draws without a new integration:
Z_scaled / Z = E_post[pi_scaled / pi], an importance-sampling identity (the unnormalised densities: the
thesis' reading; the renormalised one divides by each prior's mass). It is estimated with Pareto-smoothed
importance sampling (ArviZ ``psislw``), whose tail index k says whether the draws can tell: k above
:data:`MAX_PARETO_K` (0.5, below ArviZ's 0.7: see there) when the scaled posterior lies where the draws are not (a
wider prior on a parameter the data barely inform, whose scaled posterior is wider than the draws), and
no estimate either where a widened box's edge sits at the draws (the new prior mass beyond the old edge
is not seen by them). The scaling rules are hand-written: they are this tool's definition of a prior's
width, which no library defines for these forms.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from numbers import Real

import numpy as np
from numpy.typing import NDArray

from ..errors import HsiloopError
from .distributions import (
    Distribution,
    Gamma,
    InverseGamma,
    LogNormal,
    MultivariateNormal,
    Normal,
    TruncatedNormal,
    Uniform,
)
from .prior import DerivedPrior, JointPrior

__all__ = [
    "MAX_PARETO_K",
    "EvidenceRatio",
    "ScaledPrior",
    "check_width_factor",
    "evidence_ratio",
    "scale_prior",
    "widened",
]

#: The largest Pareto tail index of the importance weights at which the draws can tell the scaled prior's evidence.
#: Below 0.5 the weights' variance is finite. ArviZ warns above 0.7, but a ten times wider prior on a
#: prior-dominated parameter (conjugate normal, 40 seeds, 2026-12-21) gave k = 0.696 once, and an estimate
#: 2.5 nats (31 reported errors) off the closed form; every other seed was above 0.7. Where the draws cannot
#: tell, the sensitivity makes new draws (:func:`hsiloop.evidence.width_changes`).
MAX_PARETO_K = 0.5
# A widened box's edge "sits at the draws" when a draw is this close to it, in the box's width: the likelihood is
# then not negligible beyond the old edge, where the draws cannot see the new prior mass.
_EDGE = 1e-3


@dataclass(frozen=True)
class ScaledPrior:
    """A prior with its widths scaled and what was scaled.

    Parameters
    ----------
    prior : JointPrior or None
        The scaled prior; None when ``cut``.
    scaled : tuple of str
        The parameters and derived priors (by label) whose widths were scaled.
    unscaled : tuple of str
        Those asked for but left as they are (a form with no width defined here).
    cut : bool
        Whether a scaled box cannot hold the draws (narrower than their range).
    edge : bool
        Whether a widened box's edge sits at the draws (the posterior leans on a bound).
    """

    prior: JointPrior | None
    scaled: tuple[str, ...]
    unscaled: tuple[str, ...]
    cut: bool
    edge: bool


@dataclass(frozen=True)
class EvidenceRatio:
    """ln(Z_scaled / Z) from a posterior's draws, and whether they can tell it.

    Parameters
    ----------
    log_ratio : float
        ln E_post[pi_scaled / pi] (unnormalised densities); nan when not ``reliable``.
    error : float
        Its standard error from the smoothed weights, sqrt((n sum w^2 / (sum w)^2 - 1) / n) (the delta method; the
        draws taken as independent); 0 when exact.
    pareto_k : float
        The importance weights' Pareto tail index (-inf when the weights are equal: exact).
    reliable : bool
        Whether the draws can tell it: a scaled prior that holds them, no widened edge at them, and
        ``pareto_k`` at most :data:`MAX_PARETO_K`.
    reason : str
        Why not, when not reliable; empty otherwise.
    """

    log_ratio: float
    error: float
    pareto_k: float
    reliable: bool
    reason: str = ""


def check_width_factor(factor: object, *, caller: str, field: str = "factor") -> float:
    """``factor`` as a float if it is a finite number > 0 (a bool is not), else :class:`HsiloopError`.

    Parameters
    ----------
    factor : object
        A prior width's scaling as received.
    caller : str
        The entry point named in the message.
    field : str
        The field named in the message.

    Returns
    -------
    float
    """
    # numbers.Real holds numpy's scalars as well; bool is an int, and refused as a width.
    value = float(factor) if isinstance(factor, Real) and not isinstance(factor, (bool, np.bool_)) else np.nan
    if not (np.isfinite(value) and value > 0):
        raise HsiloopError(f"{caller}: {field} must be a finite number > 0, received {factor!r}")
    return value


def _box(dist: Uniform, factor: float, values: NDArray) -> Uniform | None:
    """The box ``factor`` times as wide, centred where it was unless the draws or the sign of the parameter forbid."""
    width = (dist.upper - dist.lower) * factor
    finite = values[np.isfinite(values)]
    low_draw, high_draw = (float(finite.min()), float(finite.max())) if finite.size else (np.inf, -np.inf)
    if finite.size and high_draw - low_draw > width:
        return None  # no placement holds them all
    lower = 0.5 * (dist.lower + dist.upper) - 0.5 * width
    if dist.lower >= 0.0:
        lower = max(lower, 0.0)  # a non-negative parameter (a stiffness, a mass) stays non-negative
    if finite.size:
        lower = min(max(lower, high_draw - width), low_draw)
    return Uniform(lower, lower + width)


def _at_a_widened_edge(old: Uniform, new: Uniform, values: NDArray) -> bool:
    """Whether draws sit at an edge of ``old`` that ``new`` moves outward."""
    near = _EDGE * (old.upper - old.lower)
    low = new.lower < old.lower and bool(np.any(values <= old.lower + near))
    high = new.upper > old.upper and bool(np.any(values >= old.upper - near))
    return low or high


def widened(dist: Distribution, factor: float, values: NDArray) -> Distribution | None:
    """One distribution with its width scaled by ``factor`` (see the module's rules).

    Parameters
    ----------
    dist : Distribution
        A block's or a derived prior's distribution.
    factor : float
        The scaling of the width (> 0).
    values : numpy.ndarray
        The posterior draws of the quantity, (n,) or (n, dim): where a box must still hold them.

    Returns
    -------
    Distribution or None
        The scaled distribution; None for a form with no width defined here, or a box that cannot hold the draws
        (:func:`scale_prior` tells the two apart).
    """
    factor = check_width_factor(factor, caller="widened")
    values = np.asarray(values, dtype=float)
    if isinstance(dist, Uniform):
        return _box(dist, factor, values.reshape(-1))
    if isinstance(dist, TruncatedNormal):
        return TruncatedNormal(dist.mu, dist.sigma * factor, dist.lower, dist.upper)
    if isinstance(dist, Normal):
        return Normal(dist.mu, dist.sigma * factor)
    if isinstance(dist, LogNormal):
        return LogNormal(dist.mu, dist.sigma * factor)
    if isinstance(dist, Gamma):  # mean alpha / beta kept, sd sqrt(alpha) / beta scaled
        return Gamma(dist.alpha / factor**2, dist.beta / factor**2)
    if isinstance(dist, InverseGamma) and dist.alpha > 2.0:  # mean beta / (alpha - 1) kept, sd scaled
        mean = dist.beta / (dist.alpha - 1.0)
        alpha = 2.0 + (dist.alpha - 2.0) / factor**2
        return InverseGamma(alpha, mean * (alpha - 1.0))
    if isinstance(dist, MultivariateNormal):
        return MultivariateNormal(dist.mean, dist.covariance * factor**2)
    return None


def _checked_draws(prior: JointPrior, draws: NDArray, owner: str) -> NDArray:
    draws = np.asarray(draws, dtype=float)
    if draws.ndim != 2 or draws.shape[1] != len(prior.names) or draws.shape[0] == 0:
        raise HsiloopError(
            f"{owner}: draws must be (n, {len(prior.names)}) with n > 0 (one column per parameter), "
            f"received shape {draws.shape}"
        )
    return draws


def scale_prior(prior: JointPrior, factor: float, *, parameters: Sequence[str], draws: NDArray) -> ScaledPrior:
    """The prior with the widths of ``parameters``' priors, and of the derived priors over them, scaled by ``factor``.

    Parameters
    ----------
    prior : JointPrior
        The prior a model was calibrated with.
    factor : float
        The scaling of every width (> 0): 10 is ten times vaguer, 0.1 ten times more confident.
    parameters : sequence of str
        The parameters whose priors are scaled (an occupant's; a block over several parameters is scaled when
        all of them are named).
    draws : numpy.ndarray, shape (n, len(prior.names))
        Posterior draws: where boxes must still hold them.

    Returns
    -------
    ScaledPrior
        The scaled prior and what was scaled.

    Raises
    ------
    HsiloopError
        When ``factor`` is not a finite number > 0, a parameter is not among the prior's, or the draws do not have
        one column per parameter.
    """
    factor = check_width_factor(factor, caller="scale_prior")
    wanted = set(parameters)
    unknown = sorted(wanted - set(prior.names))
    if unknown:
        raise HsiloopError(
            f"scale_prior: parameters must be among the prior's ({', '.join(prior.names)}), received {unknown}"
        )
    draws = _checked_draws(prior, draws, "scale_prior")
    column = {name: i for i, name in enumerate(prior.names)}
    named = {name: draws[:, i] for name, i in column.items()}
    scaled: list[str] = []
    unscaled: list[str] = []
    cut = edge = False

    def one(dist: Distribution, values: NDArray, label: str) -> Distribution:
        nonlocal cut, edge
        new = widened(dist, factor, values)
        if new is None and isinstance(dist, Uniform):
            cut = True
            return dist
        if new is None:
            unscaled.append(label)
            return dist
        if isinstance(dist, Uniform) and isinstance(new, Uniform):
            edge = edge or _at_a_widened_edge(dist, new, values.reshape(-1))
        scaled.append(label)
        return new

    blocks: dict[str | tuple[str, ...], Distribution] = {}
    for key, dist in prior.blocks.items():
        keys = (key,) if isinstance(key, str) else tuple(key)
        if set(keys) <= wanted:
            blocks[key] = one(dist, draws[:, [column[k] for k in keys]], ", ".join(keys))
        else:
            blocks[key] = dist
    derived: list[DerivedPrior] = []
    for d in prior.derived:
        if set(d.parameters) <= wanted:
            with np.errstate(invalid="ignore", divide="ignore"):
                values = np.asarray(d.function(named), dtype=float)
            d = DerivedPrior(d.label, d.parameters, d.function, one(d.distribution, values, d.label), d.key)
        derived.append(d)
    out = None if cut else JointPrior(prior.names, blocks, derived, prior.constraints, prior.stability_model)
    return ScaledPrior(out, tuple(scaled), tuple(unscaled), cut, edge)


def evidence_ratio(prior: JointPrior, scaled: ScaledPrior, draws: NDArray) -> EvidenceRatio:
    """ln(Z_scaled / Z) = ln E_post[pi_scaled / pi] from the posterior's draws, by Pareto-smoothed importance sampling.

    Both densities unnormalised (the thesis' reading); the renormalised reading subtracts the change of the
    log prior mass. Exact (k = -inf) when the weights are equal: a uniform box that still holds the draws.

    Parameters
    ----------
    prior : JointPrior
        The prior the draws' posterior was computed with.
    scaled : ScaledPrior
        Its scaling (:func:`scale_prior`).
    draws : numpy.ndarray, shape (n, len(prior.names))
        Posterior draws (n of a few thousand, thinned: the smoothing treats them as independent).

    Returns
    -------
    EvidenceRatio
    """
    import arviz as az

    draws = _checked_draws(prior, draws, "evidence_ratio")
    if scaled.prior is None or scaled.cut:
        return EvidenceRatio(
            float("nan"), float("nan"), float("nan"), False, "a scaled box cannot hold the posterior's draws"
        )
    if scaled.edge:
        return EvidenceRatio(
            float("nan"),
            float("nan"),
            float("nan"),
            False,
            "the posterior leans on a bound the scaled box moves outward",
        )
    with np.errstate(invalid="ignore"):
        log_w = scaled.prior.log_density(draws) - prior.log_density(draws)
    if not np.all(np.isfinite(log_w)):
        return EvidenceRatio(
            float("nan"), float("nan"), float("nan"), False, "the scaled prior excludes some of the draws"
        )
    n = log_w.size
    if np.ptp(log_w) < 1e-12 * max(1.0, float(np.max(np.abs(log_w)))):
        return EvidenceRatio(float(np.mean(log_w)), 0.0, float("-inf"), True)
    smoothed, k = az.psislw(log_w.copy())
    k = float(np.asarray(k))
    if not k <= MAX_PARETO_K:
        return EvidenceRatio(
            float("nan"), float("nan"), k, False, f"the importance weights' Pareto k is {k:.2f} > {MAX_PARETO_K}"
        )
    # psislw normalises the smoothed weights; the smallest weight lies in the untouched body and gives the constant.
    smoothed = np.asarray(smoothed, dtype=float)
    low = int(np.argmin(log_w))
    log_total = float(log_w[low] - smoothed[low])
    error = float(np.sqrt(max(n * np.sum(np.exp(2.0 * smoothed)) - 1.0, 0.0) / n))
    return EvidenceRatio(log_total - float(np.log(n)), error, k, True)
