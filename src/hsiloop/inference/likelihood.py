"""Gaussian likelihood of FRF points, vectorised over parameter draws (thesis chapter 3.3)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_triangular

from ..errors import HsiloopError
from ..measurements.frf import Observation
from ..models import TransferModel
from .distributions import Distribution

__all__ = ["FRFLikelihood", "ErrorForm"]

ErrorForm = Literal["magnitude", "log_magnitude", "complex"]

_LOG_2PI = np.log(2.0 * np.pi)


class FRFLikelihood:
    """Gaussian errors on the selected FRF points of one or more records (hits), with optional scatter between hits.

    The residual is ``|H_obs| - |H_model(s)|`` (``"magnitude"``, the thesis'
    choice), ``log|H_obs| - log|H_model(s)|`` (``"log_magnitude"``), or the
    real and imaginary parts of ``H_obs - H_model(s)`` (``"complex"``, two
    residuals per point). The model is evaluated at each observation's ``s``,
    which is ``i omega + 1/tau`` for an exponentially windowed FRF. The error
    standard deviation ``sigma`` is the last parameter.

    Parameters
    ----------
    model : TransferModel
        The structure or closed loop (its parameters come first in ``theta``).
    observations : sequence of Observation
        One per record (D2's hits, say); all enter one likelihood.
    error : {"magnitude", "log_magnitude", "complex"}
    require_stable : bool
        Give -inf to draws whose model is unstable (an FRF measured on a
        structure is that of a stable system).
    correlated : bool or None
        Use the error correlation between neighbouring lines that the
        observations carry (:attr:`Observation.noise_covariance`, from the
        windows and force spectra): the errors are then N(0, sigma**2 R) per
        record, R normalised to a unit mean diagonal, so sigma stays the
        typical error size. False gives the thesis' independent errors. None
        (default) uses the correlation when every observation carries it.
    gain_scatter : Distribution, optional
        Model the variability between hits: hit h's FRF is g_h H_model(s)
        with an unknown gain g_h ~ Normal(1, tau**2), independent between
        hits, and tau (the gain scatter, a fraction) drawn from this prior
        (e.g. half-normal, ``TruncatedNormal(0, 0.1, 0, 0.5)``). The gains are
        integrated out exactly: the errors of hit h are then
        N(0, sigma**2 R_h + tau**2 c_h c_h^T), with c_h the model's values
        (|H| for magnitude errors, [Re H, Im H] for complex errors, ones for
        log-magnitude errors, where a gain is an offset); tau is integrated
        out by quadrature on ``n_scatter_nodes`` quantiles of its prior. A
        posterior on several hits then describes the structure's typical
        (population) value, and a held-out hit is predicted with a gain of its
        own. None (the thesis): every hit is the same structure.
    n_scatter_nodes : int
        Quadrature nodes of the gain scatter's prior.

    Notes
    -----
    Given tau, the log-likelihood of one hit is, whitened by R_h's Cholesky
    factor L (w = L^-1 r, v = L^-1 c, m points),
    -1/2 [m log(2 pi sigma^2) + 2 log|L| + log(1 + tau^2 |v|^2 / sigma^2)
    + (|w|^2 - tau^2 (w.v)^2 / (sigma^2 + tau^2 |v|^2)) / sigma^2]
    (matrix determinant lemma and Sherman-Morrison): the model and the
    whitening are computed once per draw, every node costs a few scalars.
    Integrating tau out here, rather than sampling it, keeps the posterior of
    the model's parameters free of the funnel that a scale parameter and the
    common gain it governs form (random-walk chains crawl in it).
    """

    def __init__(
        self,
        model: TransferModel,
        observations: Sequence[Observation] | Observation,
        error: ErrorForm = "magnitude",
        require_stable: bool = True,
        correlated: bool | None = None,
        gain_scatter: Distribution | None = None,
        n_scatter_nodes: int = 64,
    ) -> None:
        obs = [observations] if isinstance(observations, Observation) else list(observations)
        if not obs:
            raise HsiloopError("FRFLikelihood: expected at least one observation, received none")
        for i, o in enumerate(obs):
            if not isinstance(o, Observation):
                raise HsiloopError(f"FRFLikelihood: observation {i} must be an Observation, received {type(o).__name__}")
            if o.values.size == 0:
                raise HsiloopError(f"FRFLikelihood: observation {i} has no points selected")
            if not np.all(np.isfinite(o.values)):
                raise HsiloopError(f"FRFLikelihood: observation {i} holds non-finite FRF values")
        if error not in ("magnitude", "log_magnitude", "complex"):
            raise HsiloopError(
                f"FRFLikelihood: error must be 'magnitude', 'log_magnitude' or 'complex', received {error!r}"
            )
        self.model = model
        self.observations = obs
        self.error = error
        self.require_stable = require_stable
        self.gain_scatter = gain_scatter
        self.scatter = gain_scatter is not None
        if self.scatter:
            if not (isinstance(n_scatter_nodes, int) and n_scatter_nodes >= 2):
                raise HsiloopError(f"FRFLikelihood: n_scatter_nodes must be an integer >= 2, received {n_scatter_nodes!r}")
            lo, hi = gain_scatter.support
            if gain_scatter.dim != 1 or lo[0] < 0:
                raise HsiloopError("FRFLikelihood: the gain scatter's prior must be one-dimensional on tau >= 0")
            #: Quantile cells of the prior, equal mass each: node g is the cell's median.
            self._cells = np.linspace(0.0, 1.0, n_scatter_nodes + 1)
            self._nodes = np.asarray(gain_scatter.ppf(0.5 * (self._cells[:-1] + self._cells[1:])), dtype=float)
        self._s = np.concatenate([o.s for o in obs])
        values = np.concatenate([o.values for o in obs])
        if error == "log_magnitude" and np.any(values == 0):
            raise HsiloopError("FRFLikelihood: log-magnitude errors need non-zero FRF values")
        self._observed = self._transform(values[None, :])[0]
        have = all(o.noise_covariance is not None for o in obs)
        if correlated and not have:
            raise HsiloopError("FRFLikelihood: correlated=True needs observations that carry a noise covariance")
        self.correlated = bool(have if correlated is None else correlated)
        self._blocks: list[tuple[slice, NDArray, NDArray]] = []
        if self.correlated:
            self._blocks = self._whitening_blocks()
        width = 2 if error == "complex" else 1
        edges = np.cumsum([0] + [width * o.values.size for o in obs])
        #: Each hit's residual columns in the whitened layout (complex: per-hit [re, im] blocks).
        self._hits = [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]

    def _whitening_blocks(self) -> list[tuple[slice, NDArray, NDArray]]:
        """Cholesky factors of each record's error correlation, in the error form's residuals."""
        blocks = []
        start = 0
        raw = []
        for o in self.observations:
            c = o.noise_covariance
            if self.error == "complex":
                r = 0.5 * np.block([[c.real, -c.imag], [c.imag, c.real]])
            else:
                phase = np.exp(-1j * np.angle(o.values))
                r = 0.5 * np.real(c * phase[:, None] * np.conj(phase)[None, :])
                if self.error == "log_magnitude":
                    mag = np.abs(o.values)
                    r = r / (mag[:, None] * mag[None, :])
            raw.append(r)
        scale = np.mean(np.concatenate([np.diag(r) for r in raw]))
        for r in raw:
            m = r.shape[0]
            r = 0.5 * (r + r.T) / scale
            chol = np.linalg.cholesky(r + 1e-10 * np.eye(m))
            # The inverse factor once, so that whitening a batch is one matmul
            # (a triangular solve per call costs ~100x more for these sizes).
            inverse = solve_triangular(chol, np.eye(m), lower=True)
            blocks.append((slice(start, start + m), chol, np.ascontiguousarray(inverse.T)))
            start += m
        return blocks

    def whiten(self, r: NDArray) -> tuple[NDArray, float]:
        """Residuals (n, n_points) -> whitened residuals and the log-determinant term sum(log diag L)."""
        if not self.correlated:
            return r, 0.0
        r = self._layout(r)
        out = np.empty_like(r)
        logdet = 0.0
        for block, chol, inverse_t in self._blocks:
            out[:, block] = r[:, block] @ inverse_t
            logdet += float(np.sum(np.log(np.diag(chol))))
        return out, logdet

    def _layout(self, r: NDArray) -> NDArray:
        """Reorder complex residuals [re..., im...] to per-record [re, im] blocks."""
        if self.error != "complex":
            return r
        half = r.shape[1] // 2
        parts, start = [], 0
        for o in self.observations:
            m = o.values.size
            parts += [r[:, start : start + m], r[:, half + start : half + start + m]]
            start += m
        return np.concatenate(parts, axis=1)

    def correlated_noise(self, rng: np.random.Generator, sigma: NDArray) -> NDArray:
        """Draws of the error model, (n, n_points), in the residuals' layout."""
        z = rng.standard_normal((sigma.size, self.n_points))
        if not self.correlated:
            return sigma[:, None] * z
        out = np.empty_like(z)
        for block, chol, _ in self._blocks:
            out[:, block] = z[:, block] @ chol.T
        if self.error == "complex":  # back from per-record blocks to [re..., im...]
            start, res, ims = 0, [], []
            for o in self.observations:
                m = o.values.size
                res.append(out[:, 2 * start : 2 * start + m])
                ims.append(out[:, 2 * start + m : 2 * start + 2 * m])
                start += m
            out = np.concatenate(res + ims, axis=1)
        return sigma[:, None] * out

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names: the model's, then ``"sigma"`` (the gain scatter is integrated out, not a parameter)."""
        return (*self.model.parameter_names, "sigma")

    @property
    def observation_s(self) -> NDArray:
        """The Laplace variable of every observation point, i omega + 1/tau, (n_points,) (complex)."""
        return self._s

    @property
    def observed(self) -> NDArray:
        """The observed values in the error form's transform (|H| for magnitude errors), (n_points,)."""
        return self._observed

    def _scatter_columns(self, predicted: NDArray) -> NDArray:
        """c_h of every hit, (n, n_points): the direction in which a hit's gain moves the residuals."""
        if self.error == "log_magnitude":
            return np.ones_like(predicted)
        return predicted

    def gain_draws(self, rng: np.random.Generator, tau: NDArray) -> NDArray:
        """One gain per draw and hit, Normal(1, tau), expanded to the points, (n, n_points)."""
        gains = 1.0 + tau[:, None] * rng.standard_normal((tau.size, len(self.observations)))
        sizes = [o.values.size for o in self.observations]
        per_point = np.repeat(gains, sizes, axis=1)
        return np.concatenate([per_point, per_point], axis=1) if self.error == "complex" else per_point

    def predictive_draws(self, rng: np.random.Generator, theta: NDArray, gain_scatter: NDArray | None = None) -> NDArray:
        """Replicated data at the observation points, (n, n_points): the model, each hit's gain, the noise.

        ``gain_scatter`` (n,) gives each draw's tau (e.g. from
        :meth:`scatter_draws` of the calibration's likelihood); without it,
        tau is drawn from its prior.
        """
        theta_model, sigma = self._split(theta)
        predicted = self.predict(theta_model)
        if self.scatter:
            tau = gain_scatter if gain_scatter is not None else self.gain_scatter.sample(rng, sigma.size)[:, 0]
            gains = self.gain_draws(rng, np.asarray(tau, dtype=float).reshape(-1))
            predicted = predicted + (gains - 1.0) if self.error == "log_magnitude" else predicted * gains
        return predicted + self.correlated_noise(rng, sigma)

    @property
    def n_points(self) -> int:
        """Number of residuals (two per point for complex errors)."""
        return self._observed.size

    def _transform(self, values: NDArray) -> NDArray:
        if self.error == "magnitude":
            return np.abs(values)
        if self.error == "log_magnitude":
            with np.errstate(divide="ignore"):
                return np.log(np.abs(values))
        return np.concatenate([values.real, values.imag], axis=-1)

    def predict(self, theta_model: NDArray) -> NDArray:
        """The transformed model values at the observation points, (n, n_points)."""
        return self._transform(self.model.evaluate(self._s, theta_model, check=False))

    def residuals(self, theta_model: NDArray) -> NDArray:
        """Observed minus predicted, (n, n_points); rows of invalid draws are nan."""
        theta_model = np.atleast_2d(np.asarray(theta_model, dtype=float))
        valid = self.valid(theta_model)
        out = np.full((theta_model.shape[0], self.n_points), np.nan)
        if np.any(valid):
            out[valid] = self._observed - self.predict(theta_model[valid])
        return out

    def valid(self, theta_model: NDArray) -> NDArray[np.bool_]:
        """Draws inside the model's domain (and stable, if required)."""
        ok = self.model.in_domain(theta_model)
        if self.require_stable and np.any(ok):
            stable = np.zeros(ok.size, dtype=bool)
            stable[ok] = self.model.stability(theta_model[ok], check=False) == 0
            ok = stable
        return ok

    def _split(self, theta: NDArray) -> tuple[NDArray, NDArray]:
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        if theta.shape[1] != self.model.n_params + 1:
            raise HsiloopError(
                f"FRFLikelihood: expected {self.model.n_params + 1} parameter column(s) ({', '.join(self.names)}), "
                f"received shape {theta.shape}"
            )
        return theta[:, :-1], theta[:, -1]

    def _whitened(self, theta: NDArray) -> tuple[NDArray, NDArray | None, float, NDArray]:
        """Whitened residuals w, whitened scatter columns v (None without scatter), log|L| and sigma."""
        theta_model, sigma = self._split(theta)
        residuals = self.residuals(theta_model)
        w, logdet = self.whiten(residuals)
        v = None
        if self.scatter:
            columns = np.full_like(residuals, np.nan)
            ok = np.isfinite(residuals).all(axis=1)
            if np.any(ok):
                columns[ok] = self._scatter_columns(self._observed - residuals[ok])
            v, _ = self.whiten(columns)
            if not self.correlated:  # hits as contiguous blocks, as the whitened layout has them
                w, v = self._layout(w), self._layout(v)
        return w, v, logdet, sigma

    def _hit_sums(self, w: NDArray, v: NDArray) -> tuple[NDArray, NDArray]:
        """|v|^2 and w.v per draw and hit, (n, n_hits) each."""
        vv = np.stack([np.sum(v[:, h] ** 2, axis=1) for h in self._hits], axis=1)
        vw = np.stack([np.sum(v[:, h] * w[:, h], axis=1) for h in self._hits], axis=1)
        return vv, vw

    @staticmethod
    def _scatter_terms(vv: NDArray, vw: NDArray, sigma: NDArray, t2: NDArray) -> NDArray:
        """What the hits' gains add to the log-likelihood; ``t2`` (n, G) squared gain scatters -> (n, G).

        Per hit, with a = |v|^2 / sigma^2 and b = (w.v)^2 / sigma^4:
        -1/2 log(1 + tau^2 a) + 1/2 tau^2 b / (1 + tau^2 a).
        """
        s2 = (sigma**2)[:, None]
        a, b = (vv / s2)[:, None, :], (vw**2 / s2**2)[:, None, :]
        x = t2[:, :, None] * a
        return np.sum(0.5 * t2[:, :, None] * b / (1.0 + x) - 0.5 * np.log1p(x), axis=2)

    def _on_nodes(self, vv: NDArray, vw: NDArray, sigma: NDArray) -> NDArray:
        """The scatter terms at every quadrature node, (n, G)."""
        return self._scatter_terms(vv, vw, sigma, np.broadcast_to(self._nodes**2, (sigma.size, self._nodes.size)))

    def _base(self, w: NDArray, logdet: float, sigma: NDArray) -> NDArray:
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return -0.5 * np.sum(w * w, axis=1) / sigma**2 - self.n_points * (np.log(sigma) + 0.5 * _LOG_2PI) - logdet

    def _node_posterior(self, w: NDArray, v: NDArray, sigma: NDArray) -> NDArray:
        """p(tau node | theta, data) per row, (n, G), rows summing to one (uniform where no node is finite)."""
        log_w = np.nan_to_num(self._on_nodes(*self._hit_sums(w, v), sigma), nan=-np.inf)
        with np.errstate(invalid="ignore"):
            p = np.exp(log_w - np.max(log_w, axis=1, keepdims=True))
        p = np.where(np.isfinite(p), p, 0.0)
        total = p.sum(axis=1, keepdims=True)
        return np.where(total > 0, p / np.where(total > 0, total, 1.0), 1.0 / p.shape[1])

    def scatter_draws(self, rng: np.random.Generator, theta: NDArray) -> NDArray:
        """One draw of the gain scatter tau per row of ``theta``, from p(tau | theta, data), (n,).

        The node is drawn with its posterior weight, then tau uniformly in
        probability within the node's quantile cell of the prior.
        """
        if not self.scatter:
            raise HsiloopError("FRFLikelihood.scatter_draws: this likelihood has no gain scatter")
        w, v, _, sigma = self._whitened(theta)
        p = self._node_posterior(w, v, sigma)
        u = rng.uniform(size=(p.shape[0], 1))
        node = np.minimum(np.sum(np.cumsum(p, axis=1) < u, axis=1), p.shape[1] - 1)
        inside = self._cells[node] + rng.uniform(size=node.size) * (self._cells[node + 1] - self._cells[node])
        return np.asarray(self.gain_scatter.ppf(inside), dtype=float)

    def scatter_mean(self, theta: NDArray) -> NDArray:
        """E[tau | theta, data] per row, (n,)."""
        w, v, _, sigma = self._whitened(theta)
        return self._node_posterior(w, v, sigma) @ self._nodes

    def conditional(self, theta: NDArray, gain_scatter: NDArray) -> NDArray:
        """Total log-likelihood per draw with the gain scatter fixed at ``gain_scatter`` (n,)."""
        w, v, logdet, sigma = self._whitened(theta)
        out = self._base(w, logdet, sigma)
        if self.scatter:
            tau = np.asarray(gain_scatter, dtype=float).reshape(-1)
            out = out + self._scatter_terms(*self._hit_sums(w, v), sigma, (tau**2)[:, None])[:, 0]
        return np.where(np.isfinite(out) & (sigma > 0), out, -np.inf)

    def pointwise(self, theta: NDArray, gain_scatter: NDArray | None = None) -> NDArray:
        """Log-likelihood of each residual, (n, n_points); -inf rows for invalid draws.

        With scatter, point k's term is its density given the points of its
        hit before it (whitened order) at the gain scatter ``gain_scatter``
        (default: its posterior mean given the draw), so the terms sum to
        :meth:`conditional` at that tau.
        """
        w, v, logdet, sigma = self._whitened(theta)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            var = np.broadcast_to((sigma**2)[:, None], w.shape).copy()
            mean = np.zeros_like(w)
            if v is not None:
                # Default: E[tau | theta, data], from the whitened residuals already at hand.
                tau = (self._node_posterior(w, v, sigma) @ self._nodes if gain_scatter is None
                       else np.asarray(gain_scatter, dtype=float).reshape(-1))
                t2 = (tau**2)[:, None]
                for hit in self._hits:
                    vv, vw = v[:, hit] ** 2 / var[:, hit], v[:, hit] * w[:, hit] / var[:, hit]
                    a = np.cumsum(vv, axis=1) - vv  # information about the hit's gain from the points before
                    b = np.cumsum(vw, axis=1) - vw
                    mean[:, hit] = v[:, hit] * t2 * b / (1.0 + t2 * a)
                    var[:, hit] = var[:, hit] + v[:, hit] ** 2 * t2 / (1.0 + t2 * a)
            out = -0.5 * (w - mean) ** 2 / var - 0.5 * np.log(var) - 0.5 * _LOG_2PI - logdet / self.n_points
        bad = ~np.isfinite(out).all(axis=1) | ~(sigma > 0)
        out[bad] = -np.inf
        return out

    def __call__(self, theta: NDArray) -> NDArray:
        """Total log-likelihood per draw, (n,); -inf (never nan, never an exception) for invalid draws.

        With scatter, the gains and the gain scatter are integrated out.
        """
        w, v, logdet, sigma = self._whitened(theta)
        out = self._base(w, logdet, sigma)
        if v is not None:
            nodes = np.nan_to_num(self._on_nodes(*self._hit_sums(w, v), sigma), nan=-np.inf)
            with np.errstate(invalid="ignore"):
                top = np.max(nodes, axis=1)
                out = out + top + np.log(np.mean(np.exp(nodes - top[:, None]), axis=1))
        return np.where(np.isfinite(out) & (sigma > 0), out, -np.inf)
