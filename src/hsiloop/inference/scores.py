"""Proper predictive scores of a posterior: the log score of held-out hits and PSIS-LOO on the calibration data.

The evidence ranks models by how well their *priors* predicted the data,
so it moves with prior widths; these scores rank them by how well their
*posteriors* predict, and barely depend on the priors once the data
dominate. Both are log scores (proper: a model cannot score better by
widening its band, unlike the coverage of a 95 % band), summed over
points, with the standard error of the sum over points (Vehtari, Gelman &
Gabry 2017, eq. 23). PSIS-LOO is ArviZ's (``arviz.loo``), with its
Pareto-k diagnostic.

Points and hits. With the between-hit gain model the points of one hit
are dependent (they share the hit's gain), and with correlated errors the
neighbouring lines are too. The per-point terms are then the chain-rule
factors of the hit's density, each point given the points of its hit
before it in the whitened order (:meth:`FRFLikelihood.pointwise`): for a
single draw they sum to the hit's log-likelihood exactly. Leave-one-out
then leaves out one such factor, an approximation that is exact for
independent errors; the held-out score of D3 also reports the joint log
predictive density of the held-out hits as a whole, which needs no
factorisation.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import logsumexp

from ..errors import HsiloopError
from .diagnostics import _arviz
from .likelihood import FRFLikelihood

__all__ = [
    "PARETO_K_BAD",
    "PredictiveScore",
    "ScoreTable",
    "compare_scores",
    "heldout_score",
    "loo_score",
    "score_difference",
]

#: Pareto-k above which a PSIS-LOO term is unreliable (Vehtari et al. 2024 for large samples).
PARETO_K_BAD = 0.7


@dataclass(frozen=True)
class PredictiveScore:
    """A log predictive score summed over points, with its standard error and per-point terms.

    Parameters
    ----------
    kind : {"heldout", "loo"}
        Held-out hits (D3) scored under the posterior, or PSIS leave-one-out
        on the calibration hits.
    elpd : float
        Sum over points of the log predictive density (nats; higher is better).
    se : float
        Standard error of ``elpd`` over points, sqrt(n var(pointwise)).
    pointwise : ndarray, shape (n_points,)
    n_draws : int
        Posterior draws the score averages over.
    joint : float or None
        Held-out only: log of the posterior mean of the held-out hits' joint
        density (no factorisation over points).
    p_eff : float or None
        LOO only: the effective number of parameters, p_loo.
    pareto_k : ndarray or None
        LOO only: the Pareto shape of every point's importance weights.
    """

    kind: str
    elpd: float
    se: float
    pointwise: NDArray[np.float64]
    n_draws: int
    joint: float | None = None
    p_eff: float | None = None
    pareto_k: NDArray[np.float64] | None = None

    @property
    def n_points(self) -> int:
        """Number of scored terms."""
        return int(self.pointwise.size)

    @property
    def max_pareto_k(self) -> float | None:
        """The largest Pareto k (LOO only)."""
        return None if self.pareto_k is None else float(np.max(self.pareto_k))

    @property
    def n_bad_pareto_k(self) -> int | None:
        """Points whose Pareto k exceeds :data:`PARETO_K_BAD` (LOO only)."""
        return None if self.pareto_k is None else int(np.sum(self.pareto_k > PARETO_K_BAD))

    def as_dict(self) -> dict:
        """JSON-ready numbers (without the per-point terms)."""
        out: dict = {"elpd": self.elpd, "se": self.se, "n_points": self.n_points, "n_draws": self.n_draws}
        if self.joint is not None:
            out["joint_log_predictive_density"] = self.joint
        if self.p_eff is not None:
            out["p_eff"] = self.p_eff
        if self.pareto_k is not None:
            out.update({"max_pareto_k": self.max_pareto_k, "n_pareto_k_above_0.7": self.n_bad_pareto_k})
        return out


def _checked(
    likelihood: FRFLikelihood, samples: NDArray, hit_scales: NDArray | None, where: str
) -> tuple[NDArray, NDArray | None]:
    samples = np.atleast_2d(np.asarray(samples, dtype=float))
    if samples.shape[1] != len(likelihood.names):
        raise HsiloopError(
            f"{where}: samples must have {len(likelihood.names)} columns ({', '.join(likelihood.names)}), "
            f"received shape {samples.shape}"
        )
    if samples.shape[0] < 10:
        raise HsiloopError(f"{where}: need at least 10 posterior draws, received {samples.shape[0]}")
    tau = None
    if likelihood.scatter:
        if hit_scales is None:
            raise HsiloopError(f"{where}: a likelihood with scatter between hits needs hit_scales, one row per draw")
        tau = np.asarray(hit_scales, dtype=float)
        tau = tau.reshape(-1, 1) if tau.ndim == 1 else tau
        if tau.shape != (samples.shape[0], len(likelihood.effects)):
            raise HsiloopError(
                f"{where}: hit_scales must hold one row of {len(likelihood.effects)} per draw "
                f"({samples.shape[0]}), received shape {np.shape(hit_scales)}"
            )
    return samples, tau


def heldout_score(likelihood: FRFLikelihood, samples: NDArray, *, hit_scales: NDArray | None = None) -> PredictiveScore:
    """The log predictive density of held-out hits under a posterior: log mean over draws of p(y | draw), per point.

    Parameters
    ----------
    likelihood : FRFLikelihood
        Of the held-out hits (D3). With scatter between hits, every held-out
        hit has effects of its own, integrated out at each draw's scales.
    samples : ndarray, shape (n, dim)
        Posterior draws (the model's parameters, then sigma).
    hit_scales : ndarray, shape (n, n_effects), optional
        Each draw's between-hit scales (needed when the likelihood models
        scatter between hits).

    Returns
    -------
    PredictiveScore
        The pointwise and summed log predictive density.
    """
    samples, tau = _checked(likelihood, samples, hit_scales, "heldout_score")
    terms = likelihood.pointwise(samples, tau)  # -inf rows for draws outside the model's domain: density zero
    log_n = np.log(samples.shape[0])
    pointwise = logsumexp(terms, axis=0) - log_n
    total = likelihood.conditional(samples, tau) if tau is not None else likelihood(samples)
    joint = float(logsumexp(total) - log_n)
    if not np.all(np.isfinite(pointwise)):
        raise HsiloopError("heldout_score: no posterior draw gives the held-out data a finite density")
    return PredictiveScore(
        "heldout",
        float(np.sum(pointwise)),
        float(np.sqrt(pointwise.size * np.var(pointwise))),
        pointwise,
        int(samples.shape[0]),
        joint=joint,
    )


def loo_score(pointwise_log_likelihood: NDArray) -> PredictiveScore:
    """PSIS leave-one-out (``arviz.loo``) from the calibration's pointwise log-likelihood, (n_chains, n_draws, n_points).

    Parameters
    ----------
    pointwise_log_likelihood : ndarray, shape (n_chains, n_draws, n_points)
        The calibration's pointwise log-likelihood.

    Returns
    -------
    PredictiveScore
        elpd_loo, its standard error, p_loo and the Pareto k of each point.
    """
    values = np.asarray(pointwise_log_likelihood, dtype=float)
    if values.ndim != 3 or values.shape[1] < 10:
        raise HsiloopError(
            "loo_score: expected a pointwise log-likelihood of shape (n_chains, n_draws >= 10, n_points), "
            f"received shape {values.shape}"
        )
    if not np.all(np.isfinite(values)):
        raise HsiloopError("loo_score: the pointwise log-likelihood holds non-finite values (draws outside the model)")
    az = _arviz()
    idata = az.from_dict(posterior={"draw_index": np.zeros(values.shape[:2])}, log_likelihood={"frf": values})
    with warnings.catch_warnings():
        # ArviZ warns about high Pareto k; they are reported (n_pareto_k_above_0.7) and judged by the verdict.
        warnings.simplefilter("ignore")
        loo = az.loo(idata, pointwise=True, reff=1.0)  # thinned draws, near independent
    pointwise = np.asarray(loo["loo_i"].values, dtype=float).reshape(-1)
    return PredictiveScore(
        "loo",
        float(loo["elpd_loo"]),
        float(loo["se"]),
        pointwise,
        int(values.shape[0] * values.shape[1]),
        p_eff=float(loo["p_loo"]),
        pareto_k=np.asarray(loo["pareto_k"].values, dtype=float).reshape(-1),
    )


def score_difference(a: PredictiveScore, b: PredictiveScore) -> tuple[float, float]:
    """elpd(a) - elpd(b) and its standard error, paired over points (as ``arviz.compare``'s dse).

    Parameters
    ----------
    a, b : PredictiveScore
        Scores of the same points.

    Returns
    -------
    difference : float
        elpd(a) - elpd(b).
    se : float
        Its standard error.
    """
    if a.kind != b.kind or a.n_points != b.n_points:
        raise HsiloopError(
            f"score_difference: the scores must be of the same kind and points, received {a.kind} with "
            f"{a.n_points} points and {b.kind} with {b.n_points}"
        )
    d = a.pointwise - b.pointwise
    return float(np.sum(d)), float(np.sqrt(d.size * np.var(d)))


@dataclass(frozen=True)
class ScoreTable:
    """Models ranked by one predictive score, each with its difference from the best (the layout of ``arviz.compare``).

    Parameters
    ----------
    kind : str
    models : tuple of str
        Highest score first.
    elpd, se : dict
        Each model's score and standard error.
    pairwise : dict
        ``pairwise[a][b]``: elpd(a) - elpd(b) and its paired standard error, for every pair of different models
        (a model can be clearly behind one that is not the best, when the best is uncertain itself).
    """

    kind: str
    models: tuple[str, ...]
    elpd: dict[str, float]
    se: dict[str, float]
    pairwise: dict[str, dict[str, tuple[float, float]]]

    @property
    def best(self) -> str:
        """The model with the highest score."""
        return self.models[0]

    @property
    def difference(self) -> dict[str, float]:
        """elpd(best) - elpd(model) per model (0 for the best), from :attr:`pairwise`."""
        return {m: self.pairwise[self.best][m][0] if m != self.best else 0.0 for m in self.models}

    @property
    def difference_se(self) -> dict[str, float]:
        """The paired standard error of :attr:`difference` per model (0 for the best)."""
        return {m: self.pairwise[self.best][m][1] if m != self.best else 0.0 for m in self.models}

    def tied_with_best(self, model: str, *, n_se: float = 2.0) -> bool:
        """Whether ``model`` scores within ``n_se`` paired standard errors of the best (the data cannot tell them apart)."""
        return self.difference[model] <= n_se * self.difference_se[model]

    def as_dict(self) -> dict:
        """JSON-ready: the order and, per model, elpd, se, the difference from the best and from each other model."""
        return {
            "kind": self.kind,
            "order": list(self.models),
            "models": {
                m: {
                    "elpd": self.elpd[m],
                    "se": self.se[m],
                    "difference_from_best": self.difference[m],
                    "difference_se": self.difference_se[m],
                    "differences": {o: {"difference": d, "se": e} for o, (d, e) in self.pairwise[m].items()},
                }
                for m in self.models
            },
        }


def compare_scores(scores: Mapping[str, PredictiveScore]) -> ScoreTable:
    """Rank models by a predictive score of the same points; differences paired over points.

    Parameters
    ----------
    scores : mapping of str to PredictiveScore
        Each model's score of the same points (same kind).

    Returns
    -------
    ScoreTable
        The models from best to worst, with differences from the best and their standard errors.
    """
    if len(scores) < 1:
        raise HsiloopError("compare_scores: need at least one model's score, received none")
    kinds = {(s.kind, s.n_points) for s in scores.values()}
    if len(kinds) > 1:
        raise HsiloopError(
            f"compare_scores: the scores must be of one kind on the same points, received {sorted(kinds)}"
        )
    order = tuple(sorted(scores, key=lambda m: -scores[m].elpd))
    pairwise = {a: {b: score_difference(scores[a], scores[b]) for b in order if b != a} for a in order}
    return ScoreTable(
        scores[order[0]].kind, order, {m: scores[m].elpd for m in order}, {m: scores[m].se for m in order}, pairwise
    )
