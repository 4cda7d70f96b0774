"""Convergence diagnostics and posterior summaries (thesis Appendix B, Tables 4.5–4.15).

Geweke's z-score compares the mean of an early segment of a chain (first
10 %) with that of a late one (last 50 %), each mean's variance taken from
the spectral density at frequency zero, here from an autoregressive fit
whose order is chosen by AIC (as coda's ``spectrum0.ar``). With many
parallel chains the score is taken on the chain-averaged trace: a stationary
series whose early and late means differ when the chains drift together from
their start, the signature of a run that is too short. One z per parameter
then follows N(0, 1) once converged, and the verdict uses the family-wise
5 % level over the parameters (Bonferroni). ArviZ no longer ships Geweke;
ESS (bulk and tail), R-hat and HDIs come from ArviZ.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import HsiloopError

__all__ = [
    "Convergence",
    "ParameterSummary",
    "geweke_curve",
    "geweke_z",
    "spectral_density_at_zero",
    "summarize",
]


def spectral_density_at_zero(x: NDArray, max_order: int | None = None) -> float:
    """Spectral density at frequency zero of a stationary series, by an AR(p) fit.

    For an AR(p) model with coefficients phi and innovation variance s2 the
    density is s2 / (1 - sum(phi))**2, i.e. n times the variance of the mean.

    Parameters
    ----------
    x : ndarray, shape (n_draws,)
        The series.
    max_order : int, optional
        Largest AR order tried (the order is chosen by AIC); default min(n // 10, 10 log10(n)).

    Returns
    -------
    float
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 10:
        raise HsiloopError(f"spectral_density_at_zero: need at least 10 values, received {n}")
    x = x - x.mean()
    max_order = max_order or int(min(n // 10, 10 * np.log10(n)))
    acov = np.array([x[: n - k] @ x[k:] / n for k in range(max_order + 1)])
    if acov[0] <= 0:
        return 0.0
    best_aic, best = n * np.log(acov[0]), acov[0]
    # Every order's Yule-Walker fit by one Levinson-Durbin recursion (the orders' solve_toeplitz calls,
    # each its own Levinson pass, cost max_order times as much).
    phi = np.zeros(0)
    s2 = float(acov[0])
    for p in range(1, max_order + 1):
        k = (acov[p] - phi @ acov[p - 1 : 0 : -1]) / s2
        if not abs(k) < 1.0:  # a singular Toeplitz system: no order beyond this one
            break
        phi = np.concatenate([phi - k * phi[::-1], [k]])
        s2 = s2 * (1.0 - k * k)
        if s2 <= 0:
            break
        aic = n * np.log(s2) + 2 * p
        if aic < best_aic:
            best_aic, best = aic, s2 / (1.0 - phi.sum()) ** 2
    return float(best)


def geweke_z(x: NDArray, first: float = 0.1, last: float = 0.5) -> float:
    """Geweke's z-score of one chain: (mean_first - mean_last) / sqrt(S_a / n_a + S_b / n_b).

    Parameters
    ----------
    x : ndarray, shape (n_draws,)
        One chain.
    first, last : float
        Fractions compared: the first ``first`` and the last ``last`` of the chain.

    Returns
    -------
    float
        The z-score; |z| near 2 or more says the chain's start still drifts.
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    if not (0 < first < 1 and 0 < last < 1 and first + last <= 1):
        raise HsiloopError(f"geweke_z: need 0 < first, last and first + last <= 1, received {first!r}, {last!r}")
    n = x.size
    a, b = x[: int(first * n)], x[int((1 - last) * n) :]
    var = spectral_density_at_zero(a) / a.size + spectral_density_at_zero(b) / b.size
    if var <= 0:
        return 0.0 if a.mean() == b.mean() else float(np.sign(a.mean() - b.mean()) * np.inf)
    return float((a.mean() - b.mean()) / np.sqrt(var))


def geweke_curve(x: NDArray, first: float = 0.1, last: float = 0.5, n_points: int = 20) -> tuple[NDArray, NDArray]:
    """z-scores after discarding growing parts of the chain's first half (the Appendix B plots).

    Returns the first kept iteration of each truncated chain and its z-score;
    the band +-2 marks convergence.

    Parameters
    ----------
    x : ndarray, shape (n_draws,)
        One chain (or the chain-averaged trace).
    first, last : float
        Fractions of the (truncated) chain compared: its first ``first`` and its last ``last``.
    n_points : int
        Number of truncation points over the first half.

    Returns
    -------
    start : ndarray of int
        The first kept iteration of each truncated chain.
    z : ndarray
        Its Geweke z-score.
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    starts = np.linspace(0, x.size // 2, n_points, endpoint=False).astype(int)
    return starts, np.array([geweke_z(x[s:], first, last) for s in starts])


@dataclass(frozen=True)
class ParameterSummary:
    """Moments and diagnostics of one parameter (the layout of Tables 4.5, 4.7, 4.9–4.10, 4.15).

    Parameters
    ----------
    name : str
        The parameter.
    mean, sd : float
        Posterior mean and standard deviation.
    hdi_95 : tuple of float
        The 95 % highest-density interval.
    ess_bulk, ess_tail : float
        Bulk and tail effective sample sizes (ArviZ).
    rhat : float
        Rank-normalised split R-hat (ArviZ).
    max_abs_geweke_z : float
        |Geweke z| of the chain-averaged trace.
    """

    name: str
    mean: float
    sd: float
    hdi_95: tuple[float, float]
    ess_bulk: float
    ess_tail: float
    rhat: float
    max_abs_geweke_z: float


@dataclass(frozen=True)
class Convergence:
    """Whether the chains have converged, and if not, why.

    Parameters
    ----------
    converged : bool
        Every parameter met every threshold.
    max_abs_geweke_z : float
        The largest |Geweke z| observed over the parameters.
    min_ess : float
        The smallest bulk or tail ESS observed.
    max_rhat : float
        The largest R-hat observed.
    reasons : tuple of str
        Each threshold missed, with the observed value (empty when converged).
    """

    converged: bool
    max_abs_geweke_z: float
    min_ess: float
    max_rhat: float
    reasons: tuple[str, ...]


def _arviz():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        import arviz

    return arviz


def _chain_spread(chains: NDArray, names: tuple[str, ...], summaries: list[ParameterSummary]) -> str:
    """Where the worst R-hat comes from: the range of that parameter's chain means, in within-chain sds.

    A spread of many within-chain standard deviations says the chains sit in different parts of the
    posterior (separate basins, or one the moves cross too slowly), not that they are merely short.
    """
    j = int(np.argmax([s.rhat for s in summaries]))
    means = chains[:, :, j].mean(axis=1)
    within = float(np.sqrt(np.mean(chains[:, :, j].var(axis=1, ddof=1))))
    lo, hi = float(means.min()), float(means.max())
    apart = f", {(hi - lo) / within:.1f} within-chain sd apart" if within > 0 else ""
    return f" ({names[j]}: chain means {lo:.4g} to {hi:.4g}{apart})"


def summarize(
    chains: NDArray,
    names: tuple[str, ...],
    *,
    hdi_prob: float = 0.95,
    geweke_bound: float | None = None,
    ess_bound: float = 400.0,
    rhat_bound: float = 1.01,
) -> tuple[list[ParameterSummary], Convergence, NDArray]:
    """Per-parameter summaries, the convergence verdict and the correlation matrix.

    Parameters
    ----------
    chains : ndarray, shape (n_chains, n_draws, dim)
    names : tuple of str
    geweke_bound, ess_bound, rhat_bound : float
        Thresholds of the verdict: |Geweke z| of the chain-averaged trace
        below the two-sided 5 % / dim Normal quantile (1.96 for one
        parameter, 2.64 for six; None picks it), bulk and tail ESS >= 400,
        R-hat <= 1.01.
    hdi_prob : float
        Probability of the highest-density interval.

    Returns
    -------
    summaries : list of ParameterSummary
        One per parameter, in the order of ``names``.
    convergence : Convergence
        The verdict against the thresholds.
    correlation : ndarray, shape (dim, dim)
        The posterior correlation matrix.
    """
    az = _arviz()
    chains = np.asarray(chains, dtype=float)
    if chains.ndim != 3 or chains.shape[2] != len(names):
        raise HsiloopError(
            f"summarize: expected chains of shape (n_chains, n_draws, {len(names)}), received {chains.shape}"
        )
    data = {n: chains[:, :, i] for i, n in enumerate(names)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dataset = az.convert_to_dataset(data)
        ess_bulk = az.ess(dataset, method="bulk")
        ess_tail = az.ess(dataset, method="tail")
        rhat = az.rhat(dataset)
        hdi = az.hdi(dataset, hdi_prob=hdi_prob)
    summaries = []
    for i, n in enumerate(names):
        flat = chains[:, :, i].reshape(-1)
        z = abs(geweke_z(chains[:, :, i].mean(axis=0))) if chains.shape[1] >= 100 else np.nan
        lo, hi = (float(v) for v in hdi[n].values)
        summaries.append(
            ParameterSummary(
                n,
                float(flat.mean()),
                float(flat.std(ddof=1)),
                (lo, hi),
                float(ess_bulk[n].values),
                float(ess_tail[n].values),
                float(rhat[n].values),
                float(z),
            )
        )
    if geweke_bound is None:
        from scipy.special import ndtri

        geweke_bound = float(ndtri(1 - 0.025 / len(names)))
    worst_z = float(np.nanmax([s.max_abs_geweke_z for s in summaries]))
    least_ess = float(min(min(s.ess_bulk, s.ess_tail) for s in summaries))
    worst_rhat = float(max(s.rhat for s in summaries))
    reasons = []
    if not worst_z <= geweke_bound:
        reasons.append(f"max |Geweke z| {worst_z:.2f} > {geweke_bound:g}")
    if not least_ess >= ess_bound:
        reasons.append(f"min ESS {least_ess:.0f} < {ess_bound:g}")
    if not worst_rhat <= rhat_bound:
        reasons.append(f"max R-hat {worst_rhat:.3f} > {rhat_bound:g}{_chain_spread(chains, names, summaries)}")
    flat_all = chains.reshape(-1, chains.shape[2])
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = np.corrcoef(flat_all, rowvar=False).reshape(len(names), len(names))
    return summaries, Convergence(not reasons, worst_z, least_ess, worst_rhat, tuple(reasons)), corr
