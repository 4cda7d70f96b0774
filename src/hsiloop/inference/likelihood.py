"""Gaussian likelihood of FRF points, vectorised over parameter draws (thesis chapter 3.3)."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_triangular
from scipy.stats import qmc

from ..errors import HsiloopError
from ..measurements.frf import Observation
from ..models import TransferModel
from ..polynomial import poly_roots
from .distributions import Univariate

__all__ = ["DecayForm", "DriftExpansion", "ErrorForm", "FRFLikelihood"]

ErrorForm = Literal["magnitude", "log_magnitude", "complex"]
#: How a hit's drifts enter (see :class:`FRFLikelihood`, ``drift_expansion``).
DriftExpansion = Literal["recentred", "first_order"]
#: What a hit's decay drift moves (see :class:`FRFLikelihood`, ``decay_form``).
DecayForm = Literal["scale", "shift"]
#: Per draw the ratio of the leading coefficients, the zeros and the poles (nan-padded): see ``FRFLikelihood._roots``.
Roots = tuple[NDArray, NDArray, NDArray]

_LOG_2PI = np.log(2.0 * np.pi)

#: Default independent error added to a record's error correlation (see ``noise_floor``).
NOISE_FLOOR = 1e-10
#: The furthest a hit's free gain goes from 1 (this factor or its inverse): a shape matched only at a
#: level further off matches no hammer's scatter, and the residual then holds the rest of the level's error.
MAX_FREE_GAIN = 1.5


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
    gain_scatter : Univariate, optional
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
    n_scatter_nodes : int, optional
        Quadrature nodes per between-hit scale's prior (default 64 for one
        effect, 16 x 16 for two).
    frequency_drift : Univariate, optional
        Also model a drift of every hit's frequencies: hit h's FRF is
        H(s / (1 + delta_h)) with delta_h ~ Normal(0, kappa**2), independent
        between hits, and kappa drawn from this prior (e.g. half-normal,
        ``TruncatedNormal(0, 0.005, 0, 0.05)``). Linearised in the drift,
        delta_h d_h with d_h the derivative of the transformed FRF in delta
        (a central difference), each hit's errors become
        N(0, sigma**2 R_h + tau**2 c_h c_h^T + kappa**2 d_h d_h^T) and are
        integrated out the same way (Woodbury), with the scales on
        quasi-random points of their priors' quantiles. Where that
        linearisation is made is ``drift_expansion``.
    decay_drift : Univariate, optional
        Also model a drift of every hit's decay rates (damping), as
        ``frequency_drift`` does for frequencies; what the drift is depends on
        ``decay_form``.
    decay_form : {"scale", "shift"}
        ``"scale"`` (default): hit h's poles and zeros have their decay rates
        (real parts) scaled by 1 + epsilon_h, their frequencies (imaginary
        parts) kept: every mode's damping ratio by about the same factor, and
        the drift a fraction. The model is evaluated from its roots,
        c prod(s - z_eps) / prod(s - p_eps) (c the ratio of the leading
        coefficients, which the drift keeps). ``"shift"``: hit h's FRF is
        H(s + Delta_h), every root's decay rate raised by the same Delta_h
        [rad/s]. One shift cannot serve both a structure's lightly damped mode
        and an occupant's heavily damped poles: a standing body's poles
        (decay rate 12 rad/s beside the occupied mode's 2.9) then move four
        times less than a relative scatter moves them, and on measured-like
        records drifting by 5 % in damping the shift left a misfit of 5-8 (in
        units of the noise variance, whitened) per hit of a body's loop, which
        the body's parameters absorbed (its occupied damping's intervals came
        out half as wide as its error; 0 for a PI's, 1 for a PID's loop).
    drift_expansion : {"recentred", "first_order"}
        ``"first_order"``: the drifts linearised at zero. That holds while a
        drift is small against the peak's half-power width; on records as
        precise as a virtual laboratory's (a lightly damped mode, 1 s window,
        4e-6 noise) a 0.17 % drift leaves 1.3-2 nats per hit against the
        exact integral (on one measured-like replicate the empty structure's
        damping posterior was c 12.7 N s/m for 28.9 first order, 16.7
        recentred; the rest of that bias is the cut records', see
        ``noise_floor``). ``"recentred"`` (default): each hit's likely
        effects are found by Gauss-Newton on the FRF's second-order expansion
        in the drifts (four steps, no new model evaluations), and the model
        is then evaluated exactly there (each draw and hit at its own points,
        :meth:`~hsiloop.models.TransferModel.evaluate_rows`) and linearised;
        the gain enters exactly. Within 3e-5 nats of the exact integral on the
        same hit (``tests/test_scatter.py``). The second-order expansion alone
        was not enough at this precision: on four near noise-free hits
        drifting by +-0.2 %, moving the structure's typical frequency by
        0.002 Hz cost it 9-26 nats (first order: about 900), where the hits'
        own drifts absorb it for about 0.1 evaluated exactly. Held-out hits
        are predicted with the second-order form.
    noise_floor : float
        Independent error added to each record's error correlation R
        (normalised to a unit mean diagonal) before it is inverted. The
        windows make R nearly singular (eigenvalues down to ~4e-8 for 25
        lines of a 1 s exponential window), and whitening by it amplifies,
        up to 5000-fold, whatever its noise model leaves out: on measured-like
        records cut while still ringing the whitened misfit of the true
        structure is 8 times that of an uncut record, sigma comes out 10-20
        times the noise and a lightly damped structure's damping posterior
        half its value (c 16 +- 3.5 N s/m for 28.9 on one replicate). 1e-4
        to 1e-3 cap the amplification at 100- to 32-fold and remove that
        (c 29.1 +- 1.4). The default stays 1e-10, the windows' correlation
        as derived: with 1e-4 the thesis' one-hit path on clean records
        covers the truth in only 80-86 % of 50 replicates (at least 88 % at
        1e-10), since the derived R does not describe even clean records'
        errors exactly (their whitened misfit is about 4 times their plain
        one). Correlated errors only.
    free_gain : bool
        Residuals with each hit's gain profiled out (least squares: the gain
        that brings the model closest to the hit, an offset for log-magnitude
        errors), kept within :data:`MAX_FREE_GAIN` of 1: the misfit of the
        FRF's shape, at a level a hammer's scatter allows. For the preliminary fit
        when hits scatter in gain (``gain_scatter``): one hit's gain is then
        not the structure's, and a fit that had to match it would take the
        gain's error for noise, and sigma's prior with it. Only
        :meth:`residuals` (and what uses it) changes; a likelihood with a free
        gain cannot be evaluated (``__call__``), being no model of the data.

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
        gain_scatter: Univariate | None = None,
        n_scatter_nodes: int | None = None,
        frequency_drift: Univariate | None = None,
        decay_drift: Univariate | None = None,
        *,
        free_gain: bool = False,
        drift_expansion: DriftExpansion = "recentred",
        decay_form: DecayForm = "scale",
        noise_floor: float = NOISE_FLOOR,
    ) -> None:
        obs = [observations] if isinstance(observations, Observation) else list(observations)
        if not obs:
            raise HsiloopError("FRFLikelihood: expected at least one observation, received none")
        for i, o in enumerate(obs):
            if not isinstance(o, Observation):
                raise HsiloopError(
                    f"FRFLikelihood: observation {i} must be an Observation, received {type(o).__name__}"
                )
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
        self.free_gain = bool(free_gain)
        if drift_expansion not in ("recentred", "first_order"):
            raise HsiloopError(
                f"FRFLikelihood: drift_expansion must be 'recentred' or 'first_order', received {drift_expansion!r}"
            )
        self.drift_expansion = drift_expansion
        if decay_form not in ("scale", "shift"):
            raise HsiloopError(f"FRFLikelihood: decay_form must be 'scale' or 'shift', received {decay_form!r}")
        self.decay_form = decay_form
        if not (np.isfinite(noise_floor) and 0 <= noise_floor <= 0.1):
            raise HsiloopError(f"FRFLikelihood: noise_floor must be a number in [0, 0.1], received {noise_floor!r}")
        self.noise_floor = float(noise_floor)
        self.require_stable = require_stable
        self.gain_scatter = gain_scatter
        self.frequency_drift = frequency_drift
        self.decay_drift = decay_drift
        priors = [
            (n, d)
            for n, d in (
                ("gain_scatter", gain_scatter),
                ("frequency_drift", frequency_drift),
                ("decay_drift", decay_drift),
            )
            if d is not None
        ]
        #: The between-hit effects modelled, in the order of a row of scales.
        self.effects: tuple[str, ...] = tuple(n for n, _ in priors)
        self.scatter = bool(priors)
        if self.scatter:
            n_nodes = n_scatter_nodes if n_scatter_nodes is not None else (64 if len(priors) == 1 else 256)
            if not (isinstance(n_nodes, int) and n_nodes >= 2):
                raise HsiloopError(
                    f"FRFLikelihood: n_scatter_nodes must be an integer >= 2, received {n_scatter_nodes!r}"
                )
            for name, prior in priors:
                if not isinstance(prior, Univariate) or prior.support[0][0] < 0:
                    raise HsiloopError(f"FRFLikelihood: the prior of {name} must be one-dimensional on values >= 0")
            self._priors = [d for _, d in priors]
            if len(priors) == 1:
                #: Quantile cells of the prior, equal mass each: node g is the cell's median.
                self._cells: NDArray[np.float64] | None = np.linspace(0.0, 1.0, n_nodes + 1)
                u = (0.5 * (self._cells[:-1] + self._cells[1:]))[:, None]
            else:
                # Several scales: equal-weight scrambled Sobol points of the priors' quantile cube (fixed seed, so
                # the likelihood is a deterministic function), where a product grid would need n_nodes**k.
                self._cells = None
                u = qmc.Sobol(len(priors), scramble=True, seed=20261213).random(n_nodes)
            #: Quadrature nodes, (G, n_effects): each prior's quantile at u.
            self._quantiles = u
            self._nodes = np.column_stack(
                [np.asarray(d.ppf(u[:, e]), dtype=np.float64) for e, d in enumerate(self._priors)]
            )
            #: The scales at which each hit's likely effects are found (recentred drifts): their prior rms.
            self._expansion_scales = np.sqrt(np.mean(self._nodes**2, axis=0))
        self._drifts = any(e in ("frequency_drift", "decay_drift") for e in self.effects)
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
        # The blocks as one matrix and one log-determinant: a single product per call (the likelihood whitens
        # up to 20 times per evaluation; per-block products and logs were most of a small batch's cost).
        size = sum(b[0].stop - b[0].start for b in self._blocks)
        self._whitening = np.zeros((size, size))
        for block, _, inverse_t in self._blocks:
            self._whitening[block, block] = inverse_t
        self._whitening_logdet = float(sum(np.sum(np.log(np.diag(chol))) for _, chol, _ in self._blocks))
        width = 2 if error == "complex" else 1
        edges = np.cumsum([0] + [width * o.values.size for o in obs])
        #: Each hit's residual columns in the whitened layout (complex: per-hit [re, im] blocks).
        self._hits = [slice(int(a), int(b)) for a, b in itertools.pairwise(edges)]
        #: Each hit's residual columns in the residuals' own layout (complex: [re..., im...]).
        sizes = np.cumsum([0] + [o.values.size for o in obs])
        half = int(sizes[-1])
        self._hit_columns = [
            np.r_[a:b, half + a : half + b] if error == "complex" else np.arange(a, b)
            for a, b in itertools.pairwise(sizes.tolist())
        ]

    def _whitening_blocks(self) -> list[tuple[slice, NDArray, NDArray]]:
        """Cholesky factors of each record's error correlation, in the error form's residuals."""
        blocks = []
        start = 0
        raw = []
        for o in self.observations:
            c = o.noise_covariance
            if c is None:  # excluded by the caller (correlated needs every covariance)
                raise HsiloopError("FRFLikelihood: correlated=True needs observations that carry a noise covariance")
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
            chol = np.linalg.cholesky(r + self.noise_floor * np.eye(m))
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
        return self._layout(r) @ self._whitening, self._whitening_logdet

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

    def _drift_columns(self, theta_model: NDArray) -> NDArray:
        """d_h of every hit, (n, n_points): d/d delta of the transformed H(s / (1 + delta)) at delta = 0.

        A central difference of relative step 1e-5: its truncation error is
        ~1e-10 / zeta^2 of the column (zeta the peak's damping ratio, the
        window's included), its rounding error ~1e-11.
        """
        step = 1e-5
        zero = np.zeros(self._s.size)
        up, down = self._at(theta_model, [(zero + step, zero), (zero - step, zero)])
        return (up - down) / (2.0 * step)

    def _decay_columns(self, theta_model: NDArray) -> NDArray:
        """e_h of every hit, (n, n_points): d/d epsilon (or Delta) of the transformed drifted H at zero.

        See ``decay_form``: the damping moves, the frequencies stay. A
        central difference of :meth:`_decay_step`.
        """
        step = self._decay_step()
        zero = np.zeros(self._s.size)
        up, down = self._at(theta_model, [(zero, zero + step), (zero, zero - step)])
        return (up - down) / (2.0 * step)

    def _decay_step(self) -> float:
        """The central differences' step in the decay drift: 1e-5 (a fraction), or 1e-5 of the smallest |s| [rad/s]."""
        return 1e-5 if self.decay_form == "scale" else 1e-5 * float(np.min(np.abs(self._s)))

    def _at(
        self, theta_model: NDArray, drifts: list[tuple[NDArray, NDArray]], roots: Roots | None = None
    ) -> list[NDArray]:
        """The transformed model at the observation points under several (delta, decay drift) pairs, one per point each.

        One evaluation for all (one composition, or one set of roots, per draw); ``roots`` as in :meth:`_drifted`.
        """
        delta = np.concatenate([d for d, _ in drifts])
        decay = np.concatenate([b for _, b in drifts])
        s = np.tile(self._s, len(drifts))
        values = self._drifted(theta_model, s, delta, decay, roots)
        return [self._transform(v) for v in np.split(values, len(drifts), axis=1)]

    def _drifted(
        self, theta_model: NDArray, s: NDArray, delta: NDArray, decay: NDArray, roots: Roots | None = None
    ) -> NDArray:
        """The model at points ``s`` under frequency drifts ``delta`` and decay drifts ``decay``, (n, n_points) complex.

        ``s`` is (n_points,); ``delta`` and ``decay`` are (n_points,) (shared by
        the draws) or (n, n_points) (each draw's own). ``roots``: :meth:`_roots` of ``theta_model``, where the
        caller has them already (one likelihood evaluation needs them twice).
        """
        delta, decay = np.asarray(delta, dtype=float), np.asarray(decay, dtype=float)
        shared = delta.ndim == 1 and decay.ndim == 1
        if self.decay_form == "shift":
            points = s / (1.0 + delta) + decay
            if shared:
                return self.model.evaluate(points, theta_model, check=False)
            return self.model.evaluate_rows(np.broadcast_to(points, (theta_model.shape[0], s.size)), theta_model)
        lead, zeros, poles = roots if roots is not None else self._roots(theta_model)
        x = s / (1.0 + delta)  # (P,) or (n, P)
        factor = 1.0 + decay
        value = np.empty((theta_model.shape[0], s.size), dtype=np.complex128)
        # In blocks of draws, so that the products' temporaries stay in a core's cache; element by element the
        # same arithmetic (benchmarks/drift_likelihood_speed.py: with _NODE_BLOCK, 1.7 times faster at 1000 draws).
        for start in range(0, value.shape[0], self._DRAW_BLOCK):
            rows = slice(start, start + self._DRAW_BLOCK)
            xb, fb = (a if a.ndim == 1 else a[rows] for a in (x, factor))
            with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
                value[rows] = (
                    lead[rows, None] * self._root_product(xb, zeros[rows], fb) / self._root_product(xb, poles[rows], fb)
                )
        return value

    @staticmethod
    def _root_product(x: NDArray, roots: NDArray, factor: NDArray) -> NDArray:
        """prod_r (x - (Re r * factor + i Im r)) per draw and point, roots (n, R) (nan: a lower degree's missing root).

        A loop over the few roots (at most the model's degree), each a product over every draw and point:
        an (n, P, R) array of terms was 3/4 of a likelihood evaluation.
        """
        n = roots.shape[0]
        out = np.ones(np.broadcast_shapes((n, 1), np.shape(x), np.shape(factor)), dtype=np.complex128)
        missing = np.isnan(roots)
        for r in range(roots.shape[1]):
            root = roots[:, r : r + 1]
            # x - (Re r factor + i Im r) as two subtractions in place: the same numbers, one temporary fewer.
            term = x - root.real * factor
            term.imag -= root.imag
            if missing[:, r].any():
                term = np.array(np.broadcast_to(term, out.shape))
                term[missing[:, r]] = 1.0
            out *= term
        return out

    def _roots(self, theta_model: NDArray) -> Roots:
        """Per draw the ratio of the leading coefficients, the zeros and the poles (nan-padded), after common s cancels."""
        r = self.model.rational(theta_model, check=False).cancel_common_s()
        n = theta_model.shape[0]
        num = np.array(np.broadcast_to(r.full_numerator(), (n, r.full_numerator().shape[1])))
        den = np.array(np.broadcast_to(r.full_denominator(), (n, r.full_denominator().shape[1])))

        def leading(c: NDArray) -> NDArray:
            nonzero = c != 0
            first = np.argmax(nonzero, axis=1)
            return np.where(nonzero.any(axis=1), c[np.arange(n), first], np.nan)

        with np.errstate(invalid="ignore", divide="ignore"):
            lead = leading(num) / leading(den)
        return lead, poly_roots(num), poly_roots(den)

    def _drift_terms(self, theta_model: NDArray, predicted: NDArray, roots: Roots | None = None) -> dict[str, NDArray]:
        """The transformed model's first and second derivatives in the drifts modelled, (n, n_points) each.

        Keys ``"f"`` and ``"ff"`` for the frequency drift delta (H(s / (1 + delta))),
        ``"d"`` and ``"dd"`` for the decay drift (``decay_form``), ``"fd"`` the
        cross derivative when both are modelled. Central differences of the
        steps of :meth:`_drift_columns` and :meth:`_decay_columns`; the cross term
        from the diagonal points (+a, +b) and (-a, -b), two evaluations.
        """
        out: dict[str, NDArray] = {}
        a, b = 1e-5, self._decay_step()
        frequency, decay = "frequency_drift" in self.effects, "decay_drift" in self.effects
        zero = np.zeros(self._s.size)
        points = []
        if frequency:
            points += [(zero + a, zero), (zero - a, zero)]
        if decay:
            points += [(zero, zero + b), (zero, zero - b)]
        if frequency and decay:
            points += [(zero + a, zero + b), (zero - a, zero - b)]
        values = iter(self._at(theta_model, points, roots))
        if frequency:
            up, down = next(values), next(values)
            out["f"], out["ff"] = (up - down) / (2 * a), (up + down - 2 * predicted) / a**2
        if decay:
            up, down = next(values), next(values)
            out["d"], out["dd"] = (up - down) / (2 * b), (up + down - 2 * predicted) / b**2
        if frequency and decay:
            both = next(values) + next(values)
            out["fd"] = ((both - 2 * predicted) - a**2 * out["ff"] - b**2 * out["dd"]) / (2 * a * b)
        return out

    def _expanded(
        self, predicted: NDArray, terms: dict[str, NDArray], effects: list[NDArray]
    ) -> tuple[NDArray, list[NDArray]]:
        """The transformed model with every hit's effects applied, and its derivatives in them, at ``effects``.

        ``effects`` holds each modelled effect's value per point, (n, n_points)
        (a gain as g - 1). The drifts enter to second order, the gain exactly:
        (1 + gamma) t(delta, Delta) for magnitude and complex errors,
        gamma + t(delta, Delta) for log-magnitude errors (a gain is an offset).
        """
        value = dict(zip(self.effects, effects))
        delta, big = value.get("frequency_drift"), value.get("decay_drift")
        t = predicted.copy()
        columns: dict[str, NDArray] = {}
        if delta is not None:
            t += delta * terms["f"] + 0.5 * delta**2 * terms["ff"]
            columns["frequency_drift"] = terms["f"] + delta * terms["ff"]
        if big is not None:
            t += big * terms["d"] + 0.5 * big**2 * terms["dd"]
            columns["decay_drift"] = terms["d"] + big * terms["dd"]
        if delta is not None and big is not None:
            t += delta * big * terms["fd"]
            columns["frequency_drift"] = columns["frequency_drift"] + big * terms["fd"]
            columns["decay_drift"] = columns["decay_drift"] + delta * terms["fd"]
        gamma = value.get("gain_scatter")
        if gamma is None:
            return t, [columns[name] for name in self.effects]
        if self.error == "log_magnitude":  # a gain is an offset of log|H|
            columns["gain_scatter"] = np.ones_like(t)
            return t + gamma, [columns[name] for name in self.effects]
        columns = {name: (1.0 + gamma) * c for name, c in columns.items()}
        columns["gain_scatter"] = t
        return (1.0 + gamma) * t, [columns[name] for name in self.effects]

    def _exact_at(
        self, theta_model: NDArray, effects: list[NDArray], roots: Roots | None = None
    ) -> tuple[NDArray, list[NDArray]]:
        """The transformed model with each hit's effects applied exactly, and its derivatives in them (as :meth:`_expanded`).

        Each draw and hit is evaluated under its own drifts (:meth:`_drifted`); the drift derivatives
        are central differences there (the steps of :meth:`_drift_terms`); the gain enters exactly.
        """
        value = dict(zip(self.effects, effects))
        delta = value.get("frequency_drift", np.zeros_like(effects[0]))
        big = value.get("decay_drift", np.zeros_like(effects[0]))
        if self.error == "complex":  # [re..., im...]: the first half's points give both
            delta, big = delta[:, : delta.shape[1] // 2], big[:, : big.shape[1] // 2]
        a, step = 1e-5, self._decay_step()
        sets = [(delta, big)]
        if "frequency_drift" in value:
            sets += [(delta + a, big), (delta - a, big)]
        if "decay_drift" in value:
            sets += [(delta, big + step), (delta, big - step)]
        # All of a draw's points in one evaluation (one composition, or one set of roots, per draw).
        values = self._drifted(
            theta_model,
            np.tile(self._s, len(sets)),
            np.concatenate([d for d, _ in sets], axis=1),
            np.concatenate([b for _, b in sets], axis=1),
            roots,
        )
        t = iter(self._transform(v) for v in np.split(values, len(sets), axis=1))
        base = next(t)
        columns: dict[str, NDArray] = {}
        if "frequency_drift" in value:
            columns["frequency_drift"] = (next(t) - next(t)) / (2 * a)
        if "decay_drift" in value:
            columns["decay_drift"] = (next(t) - next(t)) / (2 * step)
        gamma = value.get("gain_scatter")
        if gamma is None:
            return base, [columns[name] for name in self.effects]
        if self.error == "log_magnitude":
            columns["gain_scatter"] = np.ones_like(base)
            return base + gamma, [columns[name] for name in self.effects]
        columns = {name: (1.0 + gamma) * c for name, c in columns.items()}
        columns["gain_scatter"] = base
        return (1.0 + gamma) * base, [columns[name] for name in self.effects]

    def _per_point(self, per_hit: NDArray) -> NDArray:
        """Values per draw and hit, (n, n_hits), spread over each hit's residual columns, (n, n_points)."""
        out = np.empty((per_hit.shape[0], self.n_points))
        for h, columns in enumerate(self._hit_columns):
            out[:, columns] = per_hit[:, h : h + 1]
        return out

    def _effect_columns(
        self, name: str, theta_model: NDArray, predicted: NDArray, terms: dict[str, NDArray] | None = None
    ) -> NDArray:
        """The residuals' direction of one between-hit effect, (n, n_points).

        ``terms`` (:meth:`_drift_terms`, when computed already) holds the drifts' first derivatives.
        """
        if name == "gain_scatter":
            return self._scatter_columns(predicted)
        if name == "frequency_drift":
            return terms["f"] if terms else self._drift_columns(theta_model)
        return terms["d"] if terms else self._decay_columns(theta_model)

    def _scales(self, scales: NDArray | None, n: int, where: str) -> NDArray:
        """A row of between-hit scales per draw, (n, n_effects) (a 1-D array when one effect is modelled)."""
        if scales is None:
            raise HsiloopError(
                f"FRFLikelihood.{where}: this likelihood models {', '.join(self.effects)} between hits; "
                "give their values per draw"
            )
        out = np.asarray(scales, dtype=float)
        out = out.reshape(-1, 1) if out.ndim == 1 and len(self.effects) == 1 else out
        if out.shape != (n, len(self.effects)):
            raise HsiloopError(
                f"FRFLikelihood.{where}: expected scales of shape ({n}, {len(self.effects)}) "
                f"({', '.join(self.effects)}), received {np.shape(scales)}"
            )
        return out

    def effect_draws(self, rng: np.random.Generator, scales: NDArray) -> list[NDArray]:
        """Each effect's value per draw and hit, expanded to the points, (n, n_points) each.

        The gain is Normal(1, tau) (returned as g - 1), the frequency drift
        Normal(0, kappa), independent between hits.
        """
        scales = self._scales(scales, np.shape(scales)[0], "effect_draws")
        sizes = [o.values.size for o in self.observations]
        out = []
        for e in range(scales.shape[1]):
            per_point = np.repeat(
                scales[:, e : e + 1] * rng.standard_normal((scales.shape[0], len(self.observations))), sizes, axis=1
            )
            out.append(np.concatenate([per_point, per_point], axis=1) if self.error == "complex" else per_point)
        return out

    def predictive_draws(self, rng: np.random.Generator, theta: NDArray, scales: NDArray | None = None) -> NDArray:
        """Replicated data at the observation points, (n, n_points): the model, each hit's effects, the noise.

        ``scales`` (n, n_effects) gives each draw's between-hit scales (e.g.
        from :meth:`scatter_draws` of the calibration's likelihood); without
        them, they are drawn from their priors. A hit's effects enter as the
        likelihood has them: g H exactly, and the drifts to first order
        (``drift_expansion="first_order"``) or to second order.
        """
        theta_model, sigma = self._split(theta)
        predicted = self.predict(theta_model)
        if self.scatter:
            if scales is None:
                scales = np.column_stack([d.sample(rng, sigma.size)[:, 0] for d in self._priors])
            draws = self.effect_draws(rng, self._scales(scales, sigma.size, "predictive_draws"))
            if self._drifts and self.drift_expansion == "recentred":
                predicted, _ = self._expanded(predicted, self._drift_terms(theta_model, predicted), draws)
            else:
                predicted = predicted + sum(
                    effect * self._effect_columns(name, theta_model, predicted)
                    for name, effect in zip(self.effects, draws)
                )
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
            predicted = self.predict(theta_model[valid])
            if self.free_gain:
                predicted = self._gain_matched(predicted)
            out[valid] = self._observed - predicted
        return out

    def _gains(self, predicted: NDArray) -> NDArray:
        """Each hit's least-squares gain for a batch of predictions, (n, n_hits)."""
        out = np.empty((predicted.shape[0], len(self._hit_columns)))
        for h, columns in enumerate(self._hit_columns):
            p, y = predicted[:, columns], self._observed[columns]
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                if self.error == "log_magnitude":  # a gain is an offset of log|H|
                    out[:, h] = np.exp(np.mean(y - p, axis=1))
                else:
                    out[:, h] = (p @ y) / np.einsum("ij,ij->i", p, p)
        # The sum of squares is quadratic in the gain (the offset): the best gain within the bounds is the clipped one.
        return np.clip(out, 1.0 / MAX_FREE_GAIN, MAX_FREE_GAIN)

    def _gain_matched(self, predicted: NDArray) -> NDArray:
        """The predictions with each hit's least-squares gain (log-magnitude: offset) applied."""
        out = predicted.copy()
        for gain, columns in zip(self._gains(predicted).T, self._hit_columns):
            if self.error == "log_magnitude":
                out[:, columns] = predicted[:, columns] + np.log(gain)[:, None]
            else:
                out[:, columns] = gain[:, None] * predicted[:, columns]
        return out

    def hit_gains(self, theta_model: NDArray) -> NDArray:
        """The gain per hit that brings the model closest to it (what ``free_gain`` profiles out).

        Parameters
        ----------
        theta_model : ndarray, shape (n, n_params) or (n_params,)
            Model parameters (sigma excluded).

        Returns
        -------
        ndarray, shape (n, n_hits)
            1 where the model's level is the hit's, at most :data:`MAX_FREE_GAIN` from 1 (or its
            inverse); nan for invalid draws.
        """
        theta_model = np.atleast_2d(np.asarray(theta_model, dtype=float))
        valid = self.valid(theta_model)
        out = np.full((theta_model.shape[0], len(self._hit_columns)), np.nan)
        if np.any(valid):
            out[valid] = self._gains(self.predict(theta_model[valid]))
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

    def _whitened(self, theta: NDArray) -> tuple[NDArray, list[NDArray], float, NDArray]:
        """Whitened residuals w, whitened columns of each between-hit effect, log|L| and sigma."""
        if self.free_gain:
            raise HsiloopError(
                "FRFLikelihood: a likelihood with free_gain=True gives the preliminary fit's residuals only; "
                "it is no model of the data to evaluate"
            )
        theta_model, sigma = self._split(theta)
        residuals = self.residuals(theta_model)
        w, logdet = self.whiten(residuals)
        columns_of = []
        if self.scatter:
            ok = np.isfinite(residuals).all(axis=1)
            predicted = self._observed - residuals
            recentring = self._drifts and self.drift_expansion == "recentred" and np.any(ok)
            # The drifts' derivatives once: their first-order columns are the recentring's first terms.
            # The roots once too, where the model is evaluated from them: the recentring's exact step needs them again.
            roots = self._roots(theta_model[ok]) if recentring and self.decay_form == "scale" else None
            terms = self._drift_terms(theta_model[ok], predicted[ok], roots) if recentring else {}
            raw = []
            for name in self.effects:
                columns = np.full_like(residuals, np.nan)
                if np.any(ok):
                    columns[ok] = self._effect_columns(name, theta_model[ok], predicted[ok], terms)
                raw.append(columns)
            columns_of = [self._whitened_layout(c) for c in raw]
            if not self.correlated:  # hits as contiguous blocks, as the whitened layout has them
                w = self._layout(w)
            if recentring:
                w, columns_of = self._recentred(
                    theta_model, sigma, ok, residuals, predicted, w, columns_of, terms, roots
                )
        return w, columns_of, logdet, sigma

    def _whitened_layout(self, r: NDArray) -> NDArray:
        v, _ = self.whiten(r)
        return v if self.correlated else self._layout(v)

    def _recentred(
        self,
        theta_model: NDArray,
        sigma: NDArray,
        ok: NDArray,
        residuals: NDArray,
        predicted: NDArray,
        w: NDArray,
        columns_of: list[NDArray],
        terms: dict[str, NDArray],
        roots: Roots | None = None,
    ) -> tuple[NDArray, list[NDArray]]:
        """Residuals and columns of the model linearised at each hit's likely effects, not at zero.

        x0, the effects' conditional mean under the first-order model at the
        scales' prior root mean square, is where the second-order expansion
        f(x) of :meth:`_expanded` is linearised: with J its derivatives there,
        y - f(x0) + J x0 = J x + noise, the same linear-Gaussian form with
        the error of the drift's curvature moved from O(x^2) to O((x - x0)^2).
        """
        k = len(self.effects)
        ridge = np.eye(k) / self._expansion_scales**2
        w_ok, v_ok, s_ok = w[ok], [v[ok] for v in columns_of], sigma[ok]
        effects: list[NDArray] = []
        for step in range(self._RECENTRING_STEPS):
            # Gauss-Newton on the second-order model (no new model evaluations): x0 from the model linearised at
            # the last x0 (at zero first).
            if step:
                value, jacobian = self._expanded(predicted[ok], terms, effects)
                shifted = self._observed - value + sum(j * x for j, x in zip(jacobian, effects))
                w_ok = self._whitened_layout(shifted)
                v_ok = [self._whitened_layout(j) for j in jacobian]
            a, b = self._hit_sums(w_ok, v_ok, s_ok)
            x0 = np.linalg.solve(a + ridge, b[..., None])[..., 0]  # (n_ok, n_hits, k)
            effects = [self._per_point(x0[:, :, e]) for e in range(k)]
        # Then the model itself at that point, not its expansion (whose third-order error still shows at a
        # virtual laboratory's precision): the linearisation's error is that of the effects' posterior spread.
        value, jacobian = self._exact_at(theta_model[ok], effects, roots)
        shifted = self._observed - value + sum(j * x for j, x in zip(jacobian, effects))
        w_ok = self._whitened_layout(shifted)
        v_ok = [self._whitened_layout(j) for j in jacobian]
        w = w.copy()
        w[ok] = w_ok
        out_columns = []
        for new, old in zip(v_ok, columns_of):
            full = old.copy()
            full[ok] = new
            out_columns.append(full)
        return w, out_columns

    def _hit_sums(self, w: NDArray, vs: list[NDArray], sigma: NDArray) -> tuple[NDArray, NDArray]:
        """Per draw and hit, A = V^T V / sigma^2 (n, n_hits, k, k) and B = V^T w / sigma^2 (n, n_hits, k)."""
        s2 = (sigma**2)[:, None, None]
        starts = [hit.start for hit in self._hits]  # the hits are consecutive blocks of the points
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            v = np.stack(vs, axis=-1)  # (n, points, k)
            a = np.add.reduceat(v[..., :, None] * v[..., None, :], starts, axis=1) / s2[..., None]
            b = np.add.reduceat(v * w[..., None], starts, axis=1) / s2
        return a, b

    @staticmethod
    def _scaled_system(a: NDArray, b: NDArray, scales: NDArray) -> tuple[list[list[NDArray]], list[NDArray]]:
        """I + S and c, with S = D^1/2 A D^1/2 and c = D^1/2 B, as lists of broadcast entries (D = diag(scales^2))."""
        k = a.shape[-1]
        m = [
            [(1.0 if i == j else 0.0) + scales[..., i] * scales[..., j] * a[..., i, j] for j in range(k)]
            for i in range(k)
        ]
        return m, [scales[..., i] * b[..., i] for i in range(k)]

    @staticmethod
    def _cofactors(m: list[list[NDArray]]) -> tuple[NDArray, list[list[NDArray]]]:
        """Det and adjugate of a symmetric k x k (k <= 3) matrix of broadcast entries, written out (no LAPACK per matrix)."""
        k = len(m)
        if k == 1:
            return m[0][0], [[np.ones_like(m[0][0])]]
        if k == 2:
            return m[0][0] * m[1][1] - m[0][1] ** 2, [[m[1][1], -m[0][1]], [-m[0][1], m[0][0]]]
        if k != 3:
            raise HsiloopError(f"FRFLikelihood: at most three between-hit effects, received {k}")
        (p, q, r), (_, u, v), (_, _, z) = m
        c00, c01, c02 = u * z - v * v, r * v - q * z, q * v - r * u
        c11, c12, c22 = p * z - r * r, q * r - p * v, p * u - q * q
        return p * c00 + q * c01 + r * c02, [[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]]

    def _projected(self, w: NDArray, vs: list[NDArray], sigma: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """Each hit's misfit split by the QR factors V_h = Q_h R_h of its effects' whitened columns.

        Returns the misfit no effect can explain, sum_h |w_h - Q_h Q_h^T w_h|^2 / sigma^2 (n,), computed as
        that residual's norm (never as a difference of large sums), and per hit P = R_h / sigma (n, H, k, k)
        and g = Q_h^T w_h / sigma (n, H, k), which is all the effects can explain.
        """
        n, k = w.shape[0], len(vs)
        finite = np.isfinite(w).all(axis=1) & np.isfinite(sigma) & (sigma > 0)
        for v in vs:
            finite &= np.isfinite(v).all(axis=1)
        unexplained = np.full(n, np.inf)
        p = np.zeros((n, len(self._hits), k, k))
        g = np.zeros((n, len(self._hits), k))
        if not np.any(finite):
            return unexplained, p, g
        s = sigma[finite][:, None]
        rest = np.zeros(int(finite.sum()))
        for j, hit in enumerate(self._hits):
            q, r = np.linalg.qr(np.stack([v[finite][:, hit] for v in vs], axis=-1))  # (n, m, k), (n, k, k)
            wh = w[finite][:, hit]
            coefficients = np.einsum("nmk,nm->nk", q, wh)
            residual = wh - np.einsum("nmk,nk->nm", q, coefficients)
            rest += np.sum(residual * residual, axis=1)
            p[finite, j] = r / s[:, :, None]
            g[finite, j] = coefficients / s
        unexplained[finite] = rest / s[:, 0] ** 2
        return unexplained, p, g

    @staticmethod
    def _scatter_terms(p: NDArray, g: NDArray, scales: NDArray) -> NDArray:
        """What the hits' explainable misfit and effects give, per node; ``scales`` (n or 1, G, k) -> (n, G).

        Per hit, with D the effects' variances and N = I + P D P^T:
        -1/2 g^T N^-1 g - 1/2 log det N (the push-through form of Woodbury's
        |w|^2 - B^T (D^-1 + A)^-1 B and of the determinant lemma). N >= I, so
        the pivots of its LDL^T factors are at least one and the quadratic
        form is a sum of non-negative terms: nothing cancels, where the expanded form (a huge misfit
        nearly explained by the drifts) lost every digit and gave the chains
        log-likelihoods of +1e16.
        """
        k = g.shape[-1]
        pairs = [(i, j) for i in range(k) for j in range(i + 1)]
        products = np.stack([p[..., i, :] * p[..., j, :] for i, j in pairs], axis=-2)  # (n, H, pairs, k)
        s2 = scales**2  # (n or 1, G, k)
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            # (P D P^T)_ij at every node: one matrix product when the nodes are shared by the draws.
            if s2.shape[0] == 1:
                summed = products @ s2[0].T  # (n, H, pairs, G)
            else:
                summed = np.einsum("nhpk,ngk->nhpg", products, s2)
            entry = {pair: summed[:, :, q] + (1.0 if pair[0] == pair[1] else 0.0) for q, pair in enumerate(pairs)}
            # N = L diag(d) L^T written out (k <= 3 effects, unit lower L), forward substitution for g.
            low: dict[tuple[int, int], NDArray] = {}
            d: list[NDArray] = []
            z: list[NDArray] = []
            quad = np.zeros(np.broadcast_shapes(summed.shape[:2] + summed.shape[3:], g[..., :1].shape))
            for i in range(k):
                for j in range(i):
                    low[i, j] = (entry[i, j] - sum(low[i, m] * low[j, m] * d[m] for m in range(j))) / d[j]
                d.append(np.maximum(entry[i, i] - sum(low[i, m] ** 2 * d[m] for m in range(i)), 1.0))  # >= 1
                z.append(g[:, :, i : i + 1] - sum(low[i, m] * z[m] for m in range(i)))
                quad = quad + z[i] ** 2 / d[i]
            det = d[0]
            for pivot in d[1:]:
                det = det * pivot
            return np.sum(-0.5 * quad - 0.5 * np.log(det), axis=1)

    #: Gauss-Newton steps that find each hit's likely effects when drifts are recentred (see :meth:`_recentred`).
    _RECENTRING_STEPS = 4

    #: Draws per block when the quadrature nodes are evaluated: the (n, H, G) temporaries (256 nodes, four hits) of
    #: 64 draws, 0.5 MB each, stay in a core's cache, where 1024 draws' (8 MB) spill to memory.
    _NODE_BLOCK = 64
    #: Draws per block when the model is evaluated from its roots (:meth:`_drifted`), for the same reason.
    _DRAW_BLOCK = 64

    def _on_nodes(self, p: NDArray, g: NDArray) -> NDArray:
        """The effects' terms at every quadrature node, (n, G)."""
        out = np.empty((p.shape[0], self._nodes.shape[0]))
        for start in range(0, p.shape[0], self._NODE_BLOCK):
            block = slice(start, start + self._NODE_BLOCK)
            out[block] = self._scatter_terms(p[block], g[block], self._nodes[None])
        return out

    def _base(self, w: NDArray, logdet: float, sigma: NDArray, misfit: NDArray | None = None) -> NDArray:
        """The Gaussian log-density of the whitened residuals, or of a given ``misfit`` (sum of w^2 / sigma^2)."""
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            if misfit is None:
                misfit = np.sum(w * w, axis=1) / sigma**2
            return -0.5 * misfit - self.n_points * (np.log(sigma) + 0.5 * _LOG_2PI) - logdet

    def _node_posterior(self, w: NDArray, vs: list[NDArray], sigma: NDArray) -> NDArray:
        """p(node | theta, data) per row, (n, G), rows summing to one (uniform where no node is finite)."""
        _, p_factor, g = self._projected(w, vs, sigma)
        log_w = np.nan_to_num(self._on_nodes(p_factor, g), nan=-np.inf)
        with np.errstate(invalid="ignore"):
            p = np.exp(log_w - np.max(log_w, axis=1, keepdims=True))
        p = np.where(np.isfinite(p), p, 0.0)
        total = p.sum(axis=1, keepdims=True)
        return np.where(total > 0, p / np.where(total > 0, total, 1.0), 1.0 / p.shape[1])

    def scatter_draws(self, rng: np.random.Generator, theta: NDArray) -> NDArray:
        """One draw of the between-hit scales per row of ``theta``, from p(scales | theta, data), (n, n_effects).

        The node is drawn with its posterior weight; with one scale, the
        scale is then drawn uniformly in probability within the node's
        quantile cell of its prior (with several, the node's values are the
        draw).
        """
        if not self.scatter:
            raise HsiloopError("FRFLikelihood.scatter_draws: this likelihood models no scatter between hits")
        w, vs, _, sigma = self._whitened(theta)
        p = self._node_posterior(w, vs, sigma)
        u = rng.uniform(size=(p.shape[0], 1))
        node = np.minimum(np.sum(np.cumsum(p, axis=1) < u, axis=1), p.shape[1] - 1)
        if self._cells is None:  # several scales: the quasi-random node itself
            return self._nodes[node].copy()
        inside = self._cells[node] + rng.uniform(size=node.size) * (self._cells[node + 1] - self._cells[node])
        return np.asarray(self._priors[0].ppf(inside), dtype=np.float64).reshape(-1, 1)

    def scatter_mean(self, theta: NDArray) -> NDArray:
        """E[scales | theta, data] per row, (n, n_effects)."""
        w, vs, _, sigma = self._whitened(theta)
        return self._node_posterior(w, vs, sigma) @ self._nodes

    def conditional(self, theta: NDArray, scales: NDArray) -> NDArray:
        """Total log-likelihood per draw with the between-hit scales fixed, (n,); ``scales`` (n, n_effects)."""
        w, vs, logdet, sigma = self._whitened(theta)
        if self.scatter:
            rows = self._scales(scales, w.shape[0], "conditional")
            unexplained, p_factor, g = self._projected(w, vs, sigma)
            out = self._base(w, logdet, sigma, unexplained) + self._scatter_terms(p_factor, g, rows[:, None, :])[:, 0]
        else:
            out = self._base(w, logdet, sigma)
        return np.where(np.isfinite(out) & (sigma > 0), out, -np.inf)

    def pointwise(self, theta: NDArray, scales: NDArray | None = None) -> NDArray:
        """Log-likelihood of each residual, (n, n_points); -inf rows for invalid draws.

        With scatter, point k's term is its density given the points of its
        hit before it (whitened order) at the between-hit scales ``scales``
        (default: their posterior mean given the draw): the hit's effects are
        updated point by point (a Kalman filter on a constant state), so the
        terms sum to :meth:`conditional` at those scales. Far from the data,
        where the effects explain a misfit many orders above the noise, the
        filter's terms lose their digits (they stay far below any draw near
        the data); :meth:`conditional` and :meth:`__call__` do not.
        """
        w, vs, logdet, sigma = self._whitened(theta)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            s2 = (sigma**2)[:, None]
            var = np.broadcast_to(s2, w.shape).copy()
            mean = np.zeros_like(w)
            if vs:
                scales = (
                    self._node_posterior(w, vs, sigma) @ self._nodes
                    if scales is None
                    else self._scales(scales, w.shape[0], "pointwise")
                )
                k = len(vs)
                for hit in self._hits:
                    v = np.stack([x[:, hit] for x in vs], axis=-1)  # (n, m, k)
                    outer = v[..., :, None] * v[..., None, :] / s2[:, :, None, None]
                    a = np.cumsum(outer, axis=1) - outer  # information from the points before
                    vw = v * (w[:, hit] / s2)[..., None]
                    bsum = np.cumsum(vw, axis=1) - vw
                    # Effects' posterior given the points before: mean D^1/2 (I + S)^-1 c, covariance D^1/2 (I + S)^-1 D^1/2.
                    scale = scales[:, None, :]
                    m, c = self._scaled_system(a, bsum, scale)
                    det, adj = self._cofactors(m)
                    sv = [scale[..., i] * v[..., i] for i in range(k)]
                    mean[:, hit] = sum(sv[i] * adj[i][j] * c[j] for i in range(k) for j in range(k)) / det
                    var[:, hit] = var[:, hit] + sum(sv[i] * adj[i][j] * sv[j] for i in range(k) for j in range(k)) / det
            out = -0.5 * (w - mean) ** 2 / var - 0.5 * np.log(var) - 0.5 * _LOG_2PI - logdet / self.n_points
        bad = ~np.isfinite(out).all(axis=1) | ~(sigma > 0)
        out[bad] = -np.inf
        return out

    def __call__(self, theta: NDArray) -> NDArray:
        """Total log-likelihood per draw, (n,); -inf (never nan, never an exception) for invalid draws.

        With scatter, the hits' effects and their scales are integrated out.
        """
        w, vs, logdet, sigma = self._whitened(theta)
        if not vs:
            out = self._base(w, logdet, sigma)
        else:
            unexplained, p_factor, g = self._projected(w, vs, sigma)
            out = self._base(w, logdet, sigma, unexplained)
            nodes = np.nan_to_num(self._on_nodes(p_factor, g), nan=-np.inf)
            with np.errstate(invalid="ignore"):
                top = np.max(nodes, axis=1)
                out = out + top + np.log(np.mean(np.exp(nodes - top[:, None]), axis=1))
        return np.where(np.isfinite(out) & (sigma > 0), out, -np.inf)
