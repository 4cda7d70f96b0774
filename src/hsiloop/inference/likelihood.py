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

__all__ = ["FRFLikelihood", "ErrorForm"]

ErrorForm = Literal["magnitude", "log_magnitude", "complex"]

_LOG_2PI = np.log(2.0 * np.pi)


class FRFLikelihood:
    """Independent Gaussian errors on the selected FRF points of one or more records.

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
    """

    def __init__(
        self,
        model: TransferModel,
        observations: Sequence[Observation] | Observation,
        error: ErrorForm = "magnitude",
        require_stable: bool = True,
        correlated: bool | None = None,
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
        """Parameter names: the model's, then ``"sigma"``."""
        return (*self.model.parameter_names, "sigma")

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

    def pointwise(self, theta: NDArray) -> NDArray:
        """Log-likelihood of each residual, (n, n_points); -inf rows for invalid draws."""
        theta_model, sigma = self._split(theta)
        r, logdet = self.whiten(self.residuals(theta_model))
        with np.errstate(divide="ignore", invalid="ignore"):
            out = -0.5 * (r / sigma[:, None]) ** 2 - np.log(sigma)[:, None] - 0.5 * _LOG_2PI - logdet / self.n_points
        bad = ~np.isfinite(out).all(axis=1) | ~(sigma > 0)
        out[bad] = -np.inf
        return out

    def __call__(self, theta: NDArray) -> NDArray:
        """Total log-likelihood per draw, (n,); -inf (never nan, never an exception) for invalid draws."""
        theta_model, sigma = self._split(theta)
        r, logdet = self.whiten(self.residuals(theta_model))
        with np.errstate(divide="ignore", invalid="ignore"):
            ss = np.sum(r * r, axis=1)
            out = -0.5 * ss / sigma**2 - self.n_points * (np.log(sigma) + 0.5 * _LOG_2PI) - logdet
        return np.where(np.isfinite(out) & (sigma > 0), out, -np.inf)
