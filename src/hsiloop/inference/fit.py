"""The preliminary fit on D1 (thesis chapter 3.3): least squares, then Nelder–Mead on the MAP objective."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares, minimize

from ..errors import HsiloopError
from .likelihood import FRFLikelihood

__all__ = ["PreliminaryFit", "preliminary_fit", "sigma_prior_scale"]


@dataclass(frozen=True)
class PreliminaryFit:
    """Best model parameters on D1 and the error level they leave.

    Parameters
    ----------
    names : tuple of str
        The model's parameters (sigma excluded).
    theta : ndarray
        The minimiser.
    mse : float
        Mean squared residual at the minimiser.
    rmse : float
    n_function_evaluations : int
    success : bool
    rmse : float
        Its square root, in the likelihood's error form.
    n_function_evaluations : int
        Model evaluations the fit used.
    success : bool
        Whether the optimiser reported convergence.
    """

    names: tuple[str, ...]
    theta: NDArray[np.float64]
    mse: float
    rmse: float
    n_function_evaluations: int
    success: bool

    def sigma_beta(self, alpha: float = 10.0) -> float:
        """Scale of sigma's Inverse-Gamma(alpha, beta) prior; see :func:`sigma_prior_scale`."""
        return sigma_prior_scale(self.rmse, alpha)


def sigma_prior_scale(rmse: float, alpha: float = 10.0) -> float:
    """Beta of sigma's Inverse-Gamma prior from the preliminary fit's root-mean-square error.

    The prior mean beta / (alpha - 1) is set to the RMSE left by the fit on
    D1, so beta = (alpha - 1) * RMSE; with the thesis' alpha = 10 the prior
    then has a coefficient of variation of 1 / sqrt(alpha - 2) = 35 %.

    Parameters
    ----------
    rmse : float
        The preliminary fit's RMSE.
    alpha : float
        The Inverse-Gamma's shape.

    Returns
    -------
    float
        beta = (alpha - 1) * rmse.
    """
    if not alpha > 1:
        raise HsiloopError(f"sigma_prior_scale: alpha must be > 1 for a finite prior mean, received {alpha!r}")
    if not (np.isfinite(rmse) and rmse > 0):
        raise HsiloopError(f"sigma_prior_scale: rmse must be a finite number > 0, received {rmse!r}")
    return (alpha - 1.0) * rmse


def preliminary_fit(
    likelihood: FRFLikelihood,
    start: NDArray,
    scale: NDArray | None = None,
    *,
    log_prior=None,
    max_evaluations: int = 20_000,
) -> PreliminaryFit:
    """Minimise the mean squared residual on the likelihood's data (D1): least squares, then Nelder–Mead.

    With ``log_prior`` the objective is the negative log posterior with sigma
    profiled out, ``n / 2 * log(MSE) - log prior(theta)``: a MAP-like point.
    It reduces to the plain MSE fit for flat priors and is needed when the
    data alone cannot separate parameters (an occupied FRF fixes the total
    damping; only the structure's prior from the empty test splits it between
    structure and occupant).

    Parameters
    ----------
    likelihood : FRFLikelihood
        Built on D1's observations; its error form defines the residual.
    start : ndarray
        Model parameters to start from (e.g. the prior means); inside the
        model's domain and stable.
    scale : ndarray, optional
        Typical size of each parameter (e.g. the prior standard deviations):
        the search runs in ``(theta - start) / scale``, so parameters of very
        different magnitudes (k ~ 4e5 N/m, ti ~ 0.04 s) move alike. Default:
        10 % of |start|, or 1 where start is 0. A (d, d) matrix A instead runs
        the search in z with theta = start + A z: with A a Cholesky factor of
        the prior's covariance (the empty structure's posterior, whose m and k
        are tied almost perfectly), a unit step in z is a step the prior
        allows, and the fit cannot move k by thousands of N/m with m held.
    log_prior : callable, optional
        log p(theta) for a batch (n, n_params); the objective is then MAP-like (above).
    max_evaluations : int
        Budget of model evaluations for the Nelder–Mead polish.

    Returns
    -------
    PreliminaryFit
    """
    names = likelihood.model.parameter_names
    x0 = np.asarray(start, dtype=float).reshape(-1)
    if x0.size != len(names):
        raise HsiloopError(
            f"preliminary_fit: start must have {len(names)} values ({', '.join(names)}), received {x0.size}"
        )
    if not likelihood.valid(x0[None, :])[0]:
        raise HsiloopError(
            f"preliminary_fit: the start {dict(zip(names, x0.tolist()))} is outside the model's domain or unstable"
        )
    s = np.where(x0 != 0, 0.1 * np.abs(x0), 1.0) if scale is None else np.asarray(scale, dtype=float)
    if s.ndim == 2:
        if s.shape != (x0.size, x0.size) or not np.all(np.isfinite(s)) or abs(np.linalg.det(s)) == 0:
            raise HsiloopError(
                f"preliminary_fit: a scale matrix must be a finite, invertible {x0.size} x {x0.size} "
                f"matrix, received shape {s.shape}"
            )
        transform = s
    else:
        s = s.reshape(-1)
        if s.size != x0.size or not np.all(np.isfinite(s) & (s > 0)):
            raise HsiloopError(f"preliminary_fit: scale must hold {x0.size} finite positive values, received {s!r}")
        transform = np.diag(s)

    n = likelihood.n_points

    def mse_of(theta: NDArray) -> float:
        r = likelihood.residuals(theta[None, :])[0]
        return float(np.mean(r * r)) if np.all(np.isfinite(r)) else np.inf

    def mse(z: NDArray) -> float:
        theta = x0 + transform @ z
        value = mse_of(theta)
        if log_prior is None or not np.isfinite(value):
            return value
        lp = float(log_prior(theta[None, :])[0])
        return 0.5 * n * np.log(max(value, 1e-300)) - lp if np.isfinite(lp) else np.inf

    # Levenberg-Marquardt-like steps first (trust-region least squares on the
    # residuals, with a weak pull to the start at the prior scales), then a short
    # Nelder-Mead polish of the MAP objective: Nelder-Mead alone needs tens of
    # thousands of evaluations in 7+ dimensions.
    z0 = np.zeros_like(x0)
    evaluations = 0
    for _ in range(2):
        z0, used = _least_squares(likelihood, x0, transform, z0, log_prior)
        evaluations += used
    with np.errstate(invalid="ignore"):  # inf - inf in the simplex test where it touches zero prior density
        best = minimize(
            mse,
            z0,
            method="Nelder-Mead",
            options={
                "maxfev": min(max_evaluations, 150 * x0.size),
                "xatol": 1e-9,
                "fatol": 1e-14,
                "adaptive": True,
                "initial_simplex": z0 + np.vstack([np.zeros(x0.size), 1e-3 * np.eye(x0.size)]),
            },
        )
    evaluations += int(best.nfev)
    if not best.fun <= mse(z0):  # keep the least-squares point if the polish found nothing better
        best.x = z0
    theta = x0 + transform @ best.x
    value = mse_of(theta)
    if not np.isfinite(value):
        raise HsiloopError("preliminary_fit: no finite mean squared error found from the start")
    return PreliminaryFit(tuple(names), theta, value, float(np.sqrt(value)), evaluations, bool(best.success))


def _least_squares(
    likelihood: FRFLikelihood, x0: NDArray, transform: NDArray, z0: NDArray, log_prior=None
) -> tuple[NDArray, int]:
    """Trust-region least squares in z, theta = x0 + transform @ z; batched central-difference Jacobian.

    Points of zero prior density (outside a support, a derived prior or a
    constraint) count as infinitely bad, so the step never leaves the prior.
    """
    d = x0.size
    start = likelihood.residuals((x0 + transform @ z0)[None, :])[0]
    if not np.all(np.isfinite(start)):
        return z0, 1
    # Data residuals in units of their current RMS; the pull keeps directions the
    # data do not inform near the start, as a Gaussian prior of the given scales.
    weight = 1.0 / max(float(np.sqrt(np.mean(start * start))), 1e-300)
    penalty = np.full(start.size + d, 1e6)

    def admissible(theta: NDArray) -> bool:
        return log_prior is None or bool(np.isfinite(log_prior(theta[None, :])[0]))

    def residuals(z: NDArray) -> NDArray:
        theta = x0 + transform @ z
        r = likelihood.residuals(theta[None, :])[0]
        return np.concatenate([weight * r, z]) if np.all(np.isfinite(r)) and admissible(theta) else penalty

    def jacobian(z: NDArray) -> NDArray:
        h = 1e-6 * np.maximum(1.0, np.abs(z))
        points = x0 + (z + np.concatenate([np.diag(h), -np.diag(h)])) @ transform.T
        r = likelihood.residuals(points)
        jac = (r[:d] - r[d:]).T * weight / (2 * h)
        if not np.all(np.isfinite(jac)):  # a perturbed point left the stable region
            jac = np.nan_to_num(jac, nan=0.0, posinf=0.0, neginf=0.0)
        return np.vstack([jac, np.eye(d)])

    if residuals(z0) is penalty:
        return z0, 1
    result = least_squares(residuals, z0, jac=jacobian, method="trf", x_scale=1.0, max_nfev=200)
    ok = residuals(result.x) is not penalty
    return (result.x if ok else z0), int(result.nfev) + int(result.njev or 0) * 2 * d


def gauss_newton_covariance(likelihood: FRFLikelihood, theta: NDArray, sigma: float, prior_scale: NDArray) -> NDArray:
    """Laplace-style covariance of the model parameters at a fit: (J^T J / sigma^2 + diag(1 / s^2))^-1.

    J is the Jacobian of the predicted values (central differences, all
    perturbed points in one batch); the diagonal term is a Gaussian prior of
    the given scales, which keeps directions the data do not inform (an
    integral time that only matters through kp / ti, say) at the prior's width
    instead of infinity.

    Parameters
    ----------
    likelihood : FRFLikelihood
        The likelihood whose observations and error form define the model values.
    theta : ndarray, shape (n_params,)
        The fit's model parameters.
    sigma : float
        The error level (the fit's RMSE).
    prior_scale : ndarray, shape (n_params,)
        The Gaussian prior's standard deviation per parameter.

    Returns
    -------
    ndarray, shape (n_params, n_params)
    """
    theta = np.asarray(theta, dtype=float).reshape(-1)
    s = np.asarray(prior_scale, dtype=float).reshape(-1)
    d = theta.size
    step = 1e-5 * np.where(theta != 0, np.abs(theta), s)
    points = np.concatenate([theta + np.diag(step), theta - np.diag(step)])
    pred = likelihood.predict(points)
    jac = (pred[:d] - pred[d:]).T / (2 * step)
    if not np.all(np.isfinite(jac)):
        return np.diag(s**2)
    info = jac.T @ jac / sigma**2 + np.diag(1.0 / s**2)
    cov = np.linalg.inv(info)
    return 0.5 * (cov + cov.T)


def gain_direction(likelihood: FRFLikelihood, theta: NDArray) -> NDArray:
    """The parameter change d that scales the model's FRF: H(theta + e d) ~ (1 + e) H(theta) for small e.

    Least squares on the Jacobian of the complex model values at the
    observation points (central differences, one batch). For an SDOF
    accelerance d = -theta: a gain is m, c and k scaled together.

    Parameters
    ----------
    likelihood : FRFLikelihood
        The likelihood whose observations and error form define the model values.
    theta : ndarray, shape (n_params,)
        The model parameters (sigma excluded).

    Returns
    -------
    ndarray, shape (n_params,)
        The direction d.
    """
    theta = np.asarray(theta, dtype=float).reshape(-1)
    d = theta.size
    step = 1e-5 * np.where(theta != 0, np.abs(theta), 1.0)
    points = np.concatenate([theta + np.diag(step), theta - np.diag(step), theta[None, :]])
    values = likelihood.model.evaluate(likelihood.observation_s, points, check=False)
    jac = (values[:d] - values[d : 2 * d]).T / (2 * step)
    a = np.vstack([jac.real, jac.imag])
    b = np.concatenate([values[-1].real, values[-1].imag])
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return np.zeros(d)
    return np.linalg.lstsq(a, b, rcond=None)[0]


def occupant_start(
    loop,
    observation,
    structure_theta: NDArray,
    candidates: NDArray,
    *,
    max_evaluations: int = 4000,
    admissible=None,
) -> NDArray:
    """A start for the occupants' parameters that reproduces the measured apparent mass.

    From eq. 2.8, sum_i H_i(s) = 1 / TF(s) - 1 / G(s): with the measured FRF
    for TF and the (empty) structure's parameters in G this is the apparent
    mass the occupants must supply at the observed points. The candidate
    occupant parameters (prior means and draws) are ranked by their relative
    misfit to it, unstable loops excluded, and the best few polished by
    Nelder–Mead.

    Parameters
    ----------
    loop : ClosedLoop
        The occupied structure.
    observation : Observation
        The measured occupied FRF (D1).
    structure_theta : ndarray
        The empty structure's parameters (its prior means).
    candidates : ndarray, shape (n, n_occupant_params)
        Occupant parameter vectors to rank.
    max_evaluations : int
        Nelder–Mead evaluations per polished candidate.
    admissible : callable, optional
        ``admissible(theta) -> bool array`` for a batch of full parameter
        vectors (structure then occupants): where the prior has density.
        Without it the polish may leave the prior's support, and a start
        there is no start at all (the caller drops it).

    Returns
    -------
    ndarray, shape (n_occupant_params,)
        The best occupant parameters found.
    """
    s_points = observation.s
    g = loop.structure.evaluate(s_points, structure_theta)
    with np.errstate(divide="ignore", invalid="ignore"):
        wanted = 1.0 / observation.values - 1.0 / g
    n_struct = loop.structure.n_params

    def misfit(occ: NDArray) -> NDArray:
        occ = np.atleast_2d(occ)
        theta = np.column_stack([np.broadcast_to(structure_theta, (occ.shape[0], n_struct)), occ])
        ok = loop.in_domain(theta)
        if admissible is not None and np.any(ok):
            ok[ok] = admissible(theta[ok])
        if np.any(ok):  # an unstable loop is no start, however well it matches
            ok[ok] = loop.stability(theta[ok], check=False) == 0
        out = np.full(occ.shape[0], np.inf)
        if np.any(ok):
            total = np.zeros((int(ok.sum()), s_points.size), dtype=complex)
            for name, h in loop.occupants.items():
                cols = loop.split(theta[ok])[name]
                total += h.evaluate(s_points, cols, check=False)
            out[ok] = np.mean(np.abs(total - wanted) ** 2, axis=1) / np.mean(np.abs(wanted) ** 2)
        return np.where(np.isfinite(out), out, np.inf)

    candidates = np.atleast_2d(candidates)
    values = misfit(candidates)
    order = np.argsort(values)
    best, best_value = candidates[order[0]], values[order[0]]
    for c in candidates[order[:3]]:
        scale = np.where(c != 0, np.abs(c), 1.0)
        res = minimize(
            lambda z: float(misfit(c + z * scale)[0]),  # noqa: B023 - called within this iteration only
            np.zeros_like(c),
            method="Nelder-Mead",
            options={"maxfev": max_evaluations, "xatol": 1e-9, "fatol": 1e-14, "adaptive": True},
        )
        if res.fun < best_value:
            best, best_value = c + res.x * scale, float(res.fun)
    return best


__all__ += ["gain_direction", "gauss_newton_covariance", "occupant_start"]
