"""Joint priors: named marginals, priors on derived quantities, constraints, stability.

The joint prior density is the product of the block densities, the densities
of the derived quantities (thesis Table 4.6: the body's natural frequency
sqrt(k_h / m_h); eq. 4.1: its total mass) and indicator constraints (the
body's modal damping ratios in 10 %–60 %; the closed loop stable, Appendix A):

    p(theta) ∝ prod_b p_b(theta_b) * prod_d p_d(g_d(theta)) * 1[constraints] * 1[stable]

as PyMC's ``Potential`` does. Sampling uses rejection from the blocks; the
constant that turns the product into a normalised density (needed by
evidence, not by MCMC) is estimated in :mod:`.prior_mass`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import HsiloopError
from ..models import TransferModel
from .distributions import Distribution, MultivariateNormal, Normal

#: Block priors by parameter name, or by a tuple of names for a multivariate block.
PriorBlocks = Mapping[Any, Distribution]

__all__ = [
    "Constraint",
    "DerivedPrior",
    "JointPrior",
    "body_damping_constraint",
    "damping_ratio_prior",
    "natural_frequency_hz_prior",
    "natural_frequency_prior",
    "posterior_to_prior",
    "total_mass_prior",
]


@dataclass(frozen=True)
class DerivedPrior:
    """A prior density on a quantity computed from parameters.

    Parameters
    ----------
    label : str
    parameters : tuple of str
        The parameters the quantity uses.
    function : callable
        Maps ``{name: (n,) array}`` to the (n,) derived values.
    distribution : Distribution
        Univariate density of the derived value.
    key : str
        Its name in a prior table (``natural_frequency``), by which a study
        file replaces or removes it; empty when built directly.
    """

    label: str
    parameters: tuple[str, ...]
    function: Callable[[dict[str, NDArray]], NDArray]
    distribution: Distribution
    key: str = ""


@dataclass(frozen=True)
class Constraint:
    """An indicator: prior density zero where ``function`` is False (``key``: its name in a prior table).

    Parameters
    ----------
    label : str
        Shown in messages.
    parameters : tuple of str
        The parameters it uses.
    function : callable
        Maps ``{name: (n,) array}`` to (n,) booleans, True where allowed.
    key : str
        Its name in a prior table, by which a study file replaces or removes it.
    """

    label: str
    parameters: tuple[str, ...]
    function: Callable[[dict[str, NDArray]], NDArray]
    key: str = ""


def natural_frequency_prior(stiffness: str, mass: str, distribution: Distribution) -> DerivedPrior:
    """Prior on sqrt(k / m) [rad/s] (thesis Table 4.6's omega_h, Table 4.8's omega_h1).

    Parameters
    ----------
    stiffness, mass : str
        Parameter names of k and m.
    distribution : Distribution
        Univariate density of the derived value.

    Returns
    -------
    DerivedPrior
    """
    return DerivedPrior(
        f"sqrt({stiffness} / {mass})",
        (stiffness, mass),
        _SquareRootRatio(stiffness, mass),
        distribution,
    )


# Module-level callables rather than closures, so that priors (and the
# calibration results that hold them) pickle to the study's worker processes.
@dataclass(frozen=True)
class _SquareRootRatio:
    numerator: str
    denominator: str

    def __call__(self, p: dict[str, NDArray]) -> NDArray:
        return np.sqrt(np.clip(p[self.numerator], 0, None) / p[self.denominator])


@dataclass(frozen=True)
class _FrequencyHz:
    stiffness: str
    mass: str

    def __call__(self, p: dict[str, NDArray]) -> NDArray:
        return np.sqrt(np.clip(p[self.stiffness], 0, None) / p[self.mass]) / (2.0 * np.pi)


@dataclass(frozen=True)
class _DampingRatio:
    damping: str
    stiffness: str
    mass: str

    def __call__(self, p: dict[str, NDArray]) -> NDArray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return p[self.damping] / (2.0 * np.sqrt(np.clip(p[self.stiffness] * p[self.mass], 0, None)))


def natural_frequency_hz_prior(stiffness: str, mass: str, distribution: Distribution) -> DerivedPrior:
    """Prior on sqrt(k / m) / (2 pi) [Hz], a body's natural frequency.

    Parameters
    ----------
    stiffness, mass : str
        Parameter names of k and m.
    distribution : Distribution
        Univariate density of the derived value.

    Returns
    -------
    DerivedPrior
    """
    return DerivedPrior(
        f"sqrt({stiffness} / {mass}) / (2 pi)", (stiffness, mass), _FrequencyHz(stiffness, mass), distribution
    )


def damping_ratio_prior(damping: str, stiffness: str, mass: str, distribution: Distribution) -> DerivedPrior:
    """Prior on c / (2 sqrt(k m)), a body's damping ratio (a fraction).

    Parameters
    ----------
    damping, stiffness, mass : str
        Parameter names of c, k and m.
    distribution : Distribution
        Univariate density of the derived value.

    Returns
    -------
    DerivedPrior
    """
    return DerivedPrior(
        f"{damping} / (2 sqrt({stiffness} {mass}))",
        (damping, stiffness, mass),
        _DampingRatio(damping, stiffness, mass),
        distribution,
    )


@dataclass(frozen=True)
class _Sum:
    names: tuple[str, ...]

    def __call__(self, p: dict[str, NDArray]) -> NDArray:
        return np.sum([p[n] for n in self.names], axis=0)


@dataclass(frozen=True)
class _BodyDampingWithin:
    names: tuple[str, ...]
    lower: float
    upper: float

    def __call__(self, p: dict[str, NDArray]) -> NDArray:
        from ..polynomial import poly_roots

        m1, c1, k1, m2, c2, k2 = (p[n] for n in self.names)
        # det(M s^2 + C s + K) of eq. 1.2 on a fixed base.
        a = np.stack(
            [m1 * m2, m1 * c2 + m2 * (c1 + c2), m1 * k2 + m2 * (k1 + k2) + c1 * c2, c1 * k2 + c2 * k1, k1 * k2], axis=1
        )
        roots = poly_roots(a)
        with np.errstate(invalid="ignore", divide="ignore"):
            zeta = -roots.real / np.abs(roots)
        complex_pair = roots.imag > 0
        ok = np.all(~complex_pair | ((zeta >= self.lower) & (zeta <= self.upper)), axis=1)
        return ok & (complex_pair.sum(axis=1) == 2)  # two underdamped modes


def total_mass_prior(masses: Sequence[str], distribution: Distribution) -> DerivedPrior:
    """Prior on the sum of masses (thesis eq. 4.1, m_t = m_h1 + m_h2).

    Parameters
    ----------
    masses : sequence of str
        Parameter names of the masses summed.
    distribution : Distribution
        Univariate density of the derived value.

    Returns
    -------
    DerivedPrior
    """
    names = tuple(masses)
    return DerivedPrior(" + ".join(names), names, _Sum(names), distribution)


def body_damping_constraint(prefix: str, lower: float = 0.1, upper: float = 0.6) -> Constraint:
    """Both modal damping ratios of a two-DOF body on a fixed base within [lower, upper] (Table 4.8).

    ``prefix`` is the occupant's name in the closed loop (e.g. ``"occupant1"``).

    Parameters
    ----------
    prefix : str
        The occupant's name in the closed loop.
    lower, upper : float
        Bounds on both modal damping ratios (fractions).

    Returns
    -------
    Constraint
    """
    if not 0 <= lower < upper:
        raise HsiloopError(f"body_damping_constraint: need 0 <= lower < upper, received {lower!r}, {upper!r}")
    names = tuple(f"{prefix}.{n}" for n in ("m1", "c1", "k1", "m2", "c2", "k2"))

    return Constraint(
        f"modal damping ratios of {prefix} in [{lower:g}, {upper:g}]",
        names,
        _BodyDampingWithin(names, lower, upper),
        "damping_ratios",
    )


@dataclass
class JointPrior:
    """The prior over an ordered list of named parameters.

    Parameters
    ----------
    names : sequence of str
        The parameter order (the columns of ``theta``), e.g. a closed loop's
        names followed by ``"sigma"``.
    blocks : mapping
        ``{name: Distribution}`` or ``{(name1, name2, ...): MultivariateNormal}``;
        every name must be covered exactly once.
    derived : sequence of DerivedPrior
    constraints : sequence of Constraint
    stability_model : TransferModel, optional
        Density zero where this model is not stable (its parameter names must
        be among ``names``).
    """

    names: Sequence[str]
    blocks: PriorBlocks
    derived: Sequence[DerivedPrior] = ()
    constraints: Sequence[Constraint] = ()
    stability_model: TransferModel | None = None
    _columns: list[tuple[list[int], Distribution]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.names = tuple(self.names)
        if len(set(self.names)) != len(self.names):
            raise HsiloopError(f"JointPrior: parameter names must be unique, received {self.names}")
        index = {n: i for i, n in enumerate(self.names)}
        covered: dict[str, str] = {}
        self._columns = []
        for key, dist in self.blocks.items():
            keys = (key,) if isinstance(key, str) else tuple(key)
            if not isinstance(dist, Distribution):
                raise HsiloopError(
                    f"JointPrior: the prior of {', '.join(keys)} must be a Distribution, received {dist!r}"
                )
            if dist.dim != len(keys):
                raise HsiloopError(
                    f"JointPrior: {dist!r} is over {dist.dim} parameter(s), given for {len(keys)}: {keys}"
                )
            for k in keys:
                if k not in index:
                    raise HsiloopError(
                        f"JointPrior: prior given for unknown parameter '{k}'; parameters are {', '.join(self.names)}"
                    )
                if k in covered:
                    raise HsiloopError(f"JointPrior: parameter '{k}' has two priors")
                covered[k] = repr(dist)
            self._columns.append(([index[k] for k in keys], dist))
        missing = [n for n in self.names if n not in covered]
        if missing:
            raise HsiloopError(f"JointPrior: no prior for parameter(s) {', '.join(missing)}")
        items: list[DerivedPrior | Constraint] = [*self.derived, *self.constraints]
        for item in items:
            unknown = [p for p in item.parameters if p not in index]
            if unknown:
                raise HsiloopError(
                    f"JointPrior: '{item.label}' uses unknown parameter(s) {', '.join(unknown)}; parameters are {', '.join(self.names)}"
                )
        self._stability_columns = None
        if self.stability_model is not None:
            unknown = [p for p in self.stability_model.parameter_names if p not in index]
            if unknown:
                raise HsiloopError(f"JointPrior: the stability model's parameter(s) {', '.join(unknown)} have no prior")
            self._stability_columns = [index[p] for p in self.stability_model.parameter_names]

    @property
    def dim(self) -> int:
        """Number of parameters."""
        return len(self.names)

    def _named(self, theta: NDArray) -> dict[str, NDArray]:
        return {n: theta[:, i] for i, n in enumerate(self.names)}

    def _check(self, theta) -> NDArray:
        arr = np.atleast_2d(np.asarray(theta, dtype=float))
        if arr.shape[1] != self.dim:
            raise HsiloopError(
                f"JointPrior: expected {self.dim} parameter column(s) ({', '.join(self.names)}), received shape {arr.shape}"
            )
        return arr

    def block_log_density(self, theta: NDArray) -> NDArray:
        """Sum of the block log-densities (no derived terms, constraints or stability)."""
        theta = self._check(theta)
        out = np.zeros(theta.shape[0])
        for cols, dist in self._columns:
            out += dist.log_pdf(theta[:, cols])
        return out

    def _extra_log_density(self, theta: NDArray, out: NDArray) -> NDArray:
        live = np.isfinite(out)
        if not np.any(live):
            return out
        named = self._named(theta[live])
        extra = np.zeros(int(live.sum()))
        with np.errstate(invalid="ignore", divide="ignore"):
            for d in self.derived:
                extra += d.distribution.log_pdf(np.asarray(d.function(named), dtype=float))
            for c in self.constraints:
                extra[~np.asarray(c.function(named), dtype=bool)] = -np.inf
        model = self.stability_model
        if self._stability_columns is not None and model is not None:
            sub = theta[live][:, self._stability_columns]
            ok = model.in_domain(sub)
            stable = np.zeros(sub.shape[0], dtype=bool)
            if np.any(ok):
                stable[ok] = model.stability(sub[ok], check=False) == 0
            extra[~stable] = -np.inf
        out[live] += np.where(np.isnan(extra), -np.inf, extra)
        return out

    def log_density(self, theta: NDArray) -> NDArray:
        """Unnormalised log prior density (n,); -inf outside the support, a constraint or stability."""
        theta = self._check(theta)
        return self._extra_log_density(theta, self.block_log_density(theta))

    def marginal_log_density(self, names: Sequence[str]) -> Callable[[NDArray], NDArray] | None:
        """The log density of the prior of ``names`` alone, where it factorises from the other parameters.

        The blocks and derived priors over ``names`` only; constraints and the
        stability condition (indicators) are left out, so it is the marginal up
        to a constant inside their support.

        Parameters
        ----------
        names : sequence of str
            Parameters of this prior (e.g. one occupant's).

        Returns
        -------
        callable or None
            ``f(theta)`` for an array (n, len(names)) in the order of ``names``; None where a block or
            a derived prior ties them to other parameters.
        """
        names = tuple(names)
        unknown = [n for n in names if n not in self.names]
        if unknown:
            raise HsiloopError(f"JointPrior.marginal_log_density: unknown parameter(s) {', '.join(unknown)}")
        wanted, position = set(names), {n: i for i, n in enumerate(names)}
        blocks = []
        for cols, dist in self._columns:
            keys = [self.names[c] for c in cols]
            if set(keys) <= wanted:
                blocks.append(([position[k] for k in keys], dist))
            elif set(keys) & wanted:
                return None
        derived = [d for d in self.derived if set(d.parameters) <= wanted]
        if any(set(d.parameters) & wanted and not set(d.parameters) <= wanted for d in self.derived):
            return None

        def log_density(theta: NDArray) -> NDArray:
            theta = np.atleast_2d(np.asarray(theta, dtype=float))
            out = np.zeros(theta.shape[0])
            for cols, dist in blocks:
                out += dist.log_pdf(theta[:, cols])
            named = {n: theta[:, i] for i, n in enumerate(names)}
            with np.errstate(invalid="ignore", divide="ignore"):
                for d in derived:
                    out += d.distribution.log_pdf(np.asarray(d.function(named), dtype=float))
            return out

        return log_density

    def sample_blocks(self, rng: np.random.Generator, n: int) -> NDArray:
        """Draws from the product of the block distributions alone."""
        theta = np.empty((n, self.dim))
        for cols, dist in self._columns:
            theta[:, cols] = dist.sample(rng, n)
        return theta

    def _log_bound(self) -> float:
        bound = 0.0
        for d in self.derived:
            if not hasattr(d.distribution, "max_log_pdf"):
                raise HsiloopError(f"JointPrior: derived prior '{d.label}' needs a univariate distribution")
            bound += d.distribution.max_log_pdf
        return bound

    def sample(self, rng: np.random.Generator, n: int, *, max_rounds: int = 1000) -> NDArray:
        """N draws from the joint prior, by rejection from the blocks.

        Raises
        ------
        HsiloopError
            If fewer than n draws are accepted in ``max_rounds`` rounds (the
            constraints leave almost no prior mass).
        """
        if not self.derived and not self.constraints and self.stability_model is None:
            return self.sample_blocks(rng, n)
        bound = self._log_bound()
        kept: list[NDArray] = []
        total = 0
        for _ in range(max_rounds):
            batch = self.sample_blocks(rng, max(n, 1000))
            log_accept = self._extra_log_density(batch, np.zeros(batch.shape[0])) - bound
            accept = np.log(rng.uniform(size=batch.shape[0])) < log_accept
            kept.append(batch[accept])
            total += int(accept.sum())
            if total >= n:
                return np.concatenate(kept)[:n]
        raise HsiloopError(
            f"JointPrior: only {total} of {n} prior draws accepted in {max_rounds} rounds; the constraints "
            "(derived priors, bounds, stability) leave almost no prior mass"
        )

    def log_normaliser(self, rng: np.random.Generator, n: int = 200_000) -> tuple[float, float]:
        """Log of the integral of the unnormalised density, and its standard error.

        Shortcut for :func:`hsiloop.inference.prior_mass.log_prior_mass`.
        """
        from .prior_mass import log_prior_mass

        return log_prior_mass(self, rng, n=n)

    def log_normaliser_parts(self, rng: np.random.Generator, n: int = 200_000) -> dict[str, tuple[float, float]]:
        """The log prior mass of each part of the normalisation alone, and of all together.

        Shortcut for :func:`hsiloop.inference.prior_mass.log_prior_mass_parts`.
        """
        from .prior_mass import log_prior_mass_parts

        return log_prior_mass_parts(self, rng, n=n)

    @property
    def has_factors(self) -> bool:
        """Whether derived priors, constraints or stability weigh the blocks (the density is then unnormalised)."""
        return bool(self.derived or self.constraints or self.stability_model is not None)

    def factor_log_density(self, theta: NDArray) -> NDArray:
        """Log of the derived-prior, constraint and stability factors at ``theta`` (0 without factors).

        ``theta`` is assumed inside the blocks' support (draws from :meth:`sample_blocks`).
        """
        theta = self._check(theta)
        return self._extra_log_density(theta, np.zeros(theta.shape[0]))

    @property
    def column_blocks(self) -> tuple[tuple[list[int], Distribution], ...]:
        """Each block prior with the columns of theta it covers, in the order of the blocks."""
        return tuple(self._columns)

    @property
    def stability_columns(self) -> list[int] | None:
        """The columns of theta the stability model reads (None without a stability constraint)."""
        return self._stability_columns

    def check_point(self, theta: NDArray, label: str = "starting point") -> None:
        """Raise a clear error if a point lies outside the prior's support or is unstable."""
        point = self._check(theta)
        if point.shape[0] != 1:
            raise HsiloopError(f"JointPrior: {label} must be one parameter vector")
        for cols, dist in self._columns:
            if not np.isfinite(dist.log_pdf(point[:, cols])[0]):
                names = ", ".join(self.names[c] for c in cols)
                raise HsiloopError(
                    f"JointPrior: {label} {names} = {point[0, cols].tolist()} lies outside the support of {dist!r}"
                )
        model = self.stability_model
        if self._stability_columns is not None and model is not None:
            sub = point[:, self._stability_columns]
            if not model.in_domain(sub)[0] or model.stability(sub[0], check=False) != 0:
                raise HsiloopError(f"JointPrior: {label} makes the {model.kind} unstable")
        if not np.isfinite(self.log_density(point)[0]):
            raise HsiloopError(f"JointPrior: {label} violates a derived prior or constraint")


def posterior_to_prior(
    samples: Mapping[str, NDArray], names: Sequence[str], *, correlated: bool = False, inflate: float = 1.0
) -> dict[str | tuple[str, ...], Distribution]:
    """Moment-matched Normal priors from posterior samples (as Table 4.2 from chapter 3's results).

    Parameters
    ----------
    samples : mapping of name to 1-D array
    names : sequence of str
        Which parameters to carry over.
    correlated : bool
        One MultivariateNormal over all of them (keeps e.g. the k–m
        correlation) instead of independent Normals.
    inflate : float
        Multiply the standard deviations by this factor (>= 1 widens).

    Returns
    -------
    dict
        ``{name: Normal}``, or ``{tuple(names): MultivariateNormal}`` with ``correlated``.
    """
    if not inflate > 0:
        raise HsiloopError(f"posterior_to_prior: inflate must be > 0, received {inflate!r}")
    missing = [n for n in names if n not in samples]
    if missing:
        raise HsiloopError(f"posterior_to_prior: no samples for {', '.join(missing)}")
    data = np.column_stack([np.asarray(samples[n], dtype=float).reshape(-1) for n in names])
    if correlated:
        return {
            tuple(names): MultivariateNormal(
                data.mean(axis=0), np.cov(data, rowvar=False).reshape(len(names), len(names)) * inflate**2
            )
        }
    return {n: Normal(float(data[:, i].mean()), float(data[:, i].std(ddof=1)) * inflate) for i, n in enumerate(names)}
