"""Starts for a two-DOF body's preliminary fit, drawn and searched in its stages' frequencies and damping ratios.

The literature prior of a two-DOF body (``body_2dof_literature``) boxes c1, c2, k1 and k2 uniformly, with
the damping-ratio constraint on top: of its block draws, 96 % break the constraint and almost all the rest
have a stiff upper stage (k2 in the upper part of its 1e3-1e6 N/m box), the SDOF body's basin. The generic
starts (prior means, 200 block draws, the apparent-mass start) therefore ended there on every replicate
checked (benchmarks/README.md, 2026-12-20): the fit's objective -170.2 where the fit started at the
generating body reaches -275.2. Here the body is drawn per stage instead: masses from the block priors,
each stage's frequency sqrt(k_i / m_i) / (2 pi) log-uniform and its damping ratio uniform
(:data:`STAGE_FREQUENCY_HZ`, :data:`STAGE_DAMPING_RATIO`), a quarter of which pass the constraint.

Two searches in that space, measured on ten replicates of the benchmark's 2DOF body (seeds 100-109):
ranking :data:`N_STAGE_DRAWS` draws on D1 and polishing the best :data:`N_STAGE_FITS` reached the
generating body's basin (within 10 nats of the fit from it) on 8; scipy's differential evolution
(vectorised over its population) on 7, the misses of one not those of the other; both together on 10.
The evolution's failures converge on a soft upper stage at the bottom of the frequency range (an upper
mass that does not move in the band), so neither is enough alone. Hand-written only as the map from the
stage space to the parameters and the choice of what to polish; the search itself is scipy's.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import differential_evolution

from ..models import ClosedLoop, TransferModel, TwoDOFBody
from .prior import JointPrior

__all__ = ["N_STAGE_DRAWS", "N_STAGE_FITS", "STAGE_DAMPING_RATIO", "STAGE_FREQUENCY_HZ", "body_columns", "body_starts"]

#: Range of each stage's frequency sqrt(k_i / m_i) / (2 pi), log-uniform: standing bodies resonate at 3-9 Hz
#: (the literature prior's 95 % range for the first stage is 2.8-9 Hz), an upper stage may sit lower or higher.
STAGE_FREQUENCY_HZ = (1.0, 20.0)
#: Range of each stage's damping ratio c_i / (2 sqrt(k_i m_i)), uniform; the constraint is on the modal ratios.
STAGE_DAMPING_RATIO = (0.05, 1.0)
#: Stage draws ranked on D1 (0.3 s for 20,000), and how many of the best are polished (5-10 s each).
N_STAGE_DRAWS, N_STAGE_FITS = 20_000, 8
#: Differential evolution's population (per dimension) and generations: 13-28 s on one core.
EVOLUTION_POPULATION, EVOLUTION_GENERATIONS = 40, 1000
#: A score for points without prior density or outside the model's domain (finite, for the evolution).
_EXCLUDED = 1e12


def body_columns(model: TransferModel) -> list[int]:
    """The first column of each two-DOF body among a closed loop's parameters (empty for other models).

    Parameters
    ----------
    model : TransferModel

    Returns
    -------
    list of int
        Column of each body's m1; its six parameters follow in :class:`TwoDOFBody` order.
    """
    if not isinstance(model, ClosedLoop):
        return []
    columns, start = [], model.structure.n_params
    for occupant in model.occupants.values():
        if isinstance(occupant, TwoDOFBody):
            columns.append(start)
        start += occupant.n_params
    return columns


def _stages_to_theta(x: NDArray, means: NDArray, columns: list[int]) -> NDArray:
    """Rows of stage coordinates (per body: m1, m2, ln f1, ln f2, zeta1, zeta2) to full parameter rows."""
    theta = np.tile(means, (x.shape[0], 1))
    for j, c in enumerate(columns):
        m1, m2, lf1, lf2, z1, z2 = x[:, 6 * j : 6 * j + 6].T
        theta[:, c : c + 6] = TwoDOFBody.stage_parameters(m1, m2, np.exp(lf1), np.exp(lf2), z1, z2)
    return theta


def body_starts(
    model: TransferModel,
    base: JointPrior,
    means: NDArray,
    objective: Callable[[NDArray], NDArray],
    rng: np.random.Generator,
) -> NDArray:
    """Starts for the preliminary fit of a loop with two-DOF bodies: the evolution's best, then the best draws.

    The other parameters (the structure, other occupants) stay at ``means``.

    Parameters
    ----------
    model : TransferModel
        The closed loop; without a :class:`TwoDOFBody` the result is empty.
    base : JointPrior
        The prior (block draws give the masses; its density decides admissibility through ``objective``).
    means : ndarray
        The prior means of every parameter.
    objective : callable
        ``objective(theta) -> (n,)`` for a batch of full parameter rows, lower is better, non-finite where
        the prior has no density or the model is invalid: the preliminary fit's n/2 ln MSE - ln prior.
    rng : numpy.random.Generator
        The draws' and the evolution's randomness.

    Returns
    -------
    ndarray, shape (k, n_params)
        At most ``1 + N_STAGE_FITS`` admissible starts, best first.
    """
    columns = body_columns(model)
    if not columns:
        return np.empty((0, means.size))
    masses = base.sample_blocks(rng, N_STAGE_DRAWS)
    lo_f, hi_f = np.log(STAGE_FREQUENCY_HZ[0]), np.log(STAGE_FREQUENCY_HZ[1])
    parts = []
    for c in columns:
        log_f = rng.uniform(lo_f, hi_f, size=(N_STAGE_DRAWS, 2))
        zeta = rng.uniform(*STAGE_DAMPING_RATIO, size=(N_STAGE_DRAWS, 2))
        parts.append(np.column_stack([masses[:, c], masses[:, c + 3], log_f, zeta]))
    stages = np.hstack(parts)
    # A mass prior that reaches zero (Table 4.8's normal masses) gives draws that are no body at all.
    mass_columns = [6 * j + i for j in range(len(columns)) for i in (0, 1)]
    stages = stages[np.all(stages[:, mass_columns] > 0, axis=1)]
    if stages.shape[0] == 0:
        return np.empty((0, means.size))
    # The evolution's box: the masses' range in their positive draws (the prior's box, or its bulk).
    bounds = [
        (float(stages[:, j].min()), float(stages[:, j].max()))
        if j in mass_columns
        else ((lo_f, hi_f) if j % 6 < 4 else STAGE_DAMPING_RATIO)
        for j in range(stages.shape[1])
    ]
    draws = _stages_to_theta(stages, means, columns)
    score = objective(draws)
    keep = np.isfinite(score)
    ranked = draws[keep][np.argsort(score[keep])][:N_STAGE_FITS]

    def scores(x: NDArray) -> NDArray:  # the evolution's population arrives as columns
        values = objective(_stages_to_theta(np.atleast_2d(x.T), means, columns))
        return np.where(np.isfinite(values), values, _EXCLUDED)

    evolved = differential_evolution(
        scores,
        bounds,
        popsize=EVOLUTION_POPULATION,
        maxiter=EVOLUTION_GENERATIONS,
        tol=1e-6,
        init="sobol",
        polish=False,
        vectorized=True,
        updating="deferred",
        rng=rng,
    )
    best = _stages_to_theta(np.asarray(evolved.x)[None, :], means, columns)
    if not np.isfinite(objective(best)[0]):
        return ranked
    return np.vstack([best, ranked])
