"""The study's crowd stage (``[crowd]``): the occupied modes and FRF of a crowd of the study's calibrated people."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..crowds import Crowd, ModalStructure, OccupantGroup, fit_population, istructe_active, istructe_passive
from ..errors import HsiloopError
from ..inference import UpdateResult
from ..models import Occupant
from .config import CrowdSpec
from .prepare import PreparedStudy, build_occupant

__all__ = ["CrowdResult", "crowd_structure", "run_crowd"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class CrowdResult:
    """The crowd's predictions over draws, for each crowd size.

    Parameters
    ----------
    scale : ndarray, shape (n_sizes,)
        The factors applied to ``[crowd] positions``.
    n_people : ndarray of int, shape (n_sizes,)
    natural_frequency_hz, damping_ratio : ndarray, shape (n_sizes, n_draws, n_modes)
        The occupied structural modes (one-to-one with the empty ones).
    frequency_hz : ndarray or None
        The FRF's grid [Hz].
    frf : ndarray, complex, shape (n_draws, n_points), or None
        The occupied accelerance of the largest crowd, per draw.
    empty_frf : ndarray, complex, shape (n_points,), or None
    who : str
        Who the people are, in words.
    n_people : ndarray of int, shape (n_sizes,)
        People in each crowd.
    empty_frf : ndarray, complex, shape (n_points,), or None
        The empty structure's accelerance on the same grid.
    overlap : ndarray of int, shape (n_sizes, n_draws, n_modes)
        People with a pole of their own within each mode's half-power band (:meth:`Crowd.overlap`).
    """

    scale: NDArray[np.float64]
    n_people: NDArray[np.int64]
    natural_frequency_hz: NDArray[np.float64]
    damping_ratio: NDArray[np.float64]
    frequency_hz: NDArray[np.float64] | None
    frf: NDArray[np.complex128] | None
    empty_frf: NDArray[np.complex128] | None
    who: str
    overlap: NDArray[np.int64]


def crowd_structure(spec: CrowdSpec) -> ModalStructure:
    """The ``[crowd]`` section's modal structure.

    Parameters
    ----------
    spec : CrowdSpec
        The section.

    Returns
    -------
    ModalStructure
    """
    return ModalStructure(
        np.array(spec.natural_frequency_hz),
        np.array(spec.damping_ratio),
        np.array(spec.modal_mass_kg),
        {k: np.array(v) for k, v in spec.shapes.items()},
    )


def _occupant_draws(prepared: PreparedStudy, name: str, result: UpdateResult) -> NDArray[np.float64]:
    prefix = prepared.models[name].spec.occupant_name + "."
    columns = [i for i, n in enumerate(result.names) if n.startswith(prefix)]
    return result.samples()[:, columns]


def _occupant_prior(prepared: PreparedStudy, name: str, result: UpdateResult) -> Callable[[NDArray], NDArray] | None:
    """The log density of the prior a candidate's occupant was calibrated under, or None (see fit_population)."""
    prefix = prepared.models[name].spec.occupant_name + "."
    return result.prior.marginal_log_density([n for n in result.names if n.startswith(prefix)])


def run_crowd(prepared: PreparedStudy, inputs: dict, seed: int) -> CrowdResult:
    """Predict the crowd of ``[crowd]`` from the calibrated models in ``inputs`` (their stage values).

    Parameters
    ----------
    prepared : PreparedStudy
        The study.
    inputs : dict
        The stages' values by stage name (``model/<name>``).
    seed : int
        The stage's seed.

    Returns
    -------
    CrowdResult
    """
    spec = prepared.study.crowd
    if spec is None:
        raise HsiloopError(f"{prepared.study.source}: the study has no [crowd] section")
    rng = np.random.default_rng(seed)
    structure = crowd_structure(spec)
    kind: Occupant
    if spec.reference is not None:
        person = (istructe_passive if spec.reference == "istructe_passive" else istructe_active)(spec.mass_kg)
        kind, who = person, f"{spec.reference} spectators of {spec.mass_kg:g} kg (IStructE 2008)"
        values = np.asarray(person.values, dtype=float)

        def people(n: int, draw: int) -> NDArray:
            return np.tile(values, (n, 1))
    elif spec.model is not None:
        kind = build_occupant(prepared.models[spec.model].spec.occupant)
        draws = _occupant_draws(prepared, spec.model, inputs[f"model/{spec.model}"])
        who = f"copies of the calibrated {spec.model}, one posterior draw per crowd"
        picks = rng.integers(0, draws.shape[0], spec.n_draws)

        def people(n: int, draw: int) -> NDArray:
            return np.tile(draws[picks[draw]], (n, 1))
    else:
        kind = build_occupant(prepared.models[spec.population[0]].spec.occupant)
        # Each person's calibration prior is divided out of their posterior (Lunn et al.'s two stages), where
        # it factorises from the structure's; else the posteriors are taken as the likelihoods.
        found = [_occupant_prior(prepared, n, inputs[f"model/{n}"]) for n in spec.population]
        priors = [p for p in found if p is not None]
        if len(priors) < len(found):
            logger.warning(
                "crowd: a person's occupant prior is tied to other parameters; the population takes their "
                "posteriors as likelihoods"
            )
        population = fit_population(
            kind,
            [_occupant_draws(prepared, n, inputs[f"model/{n}"]) for n in spec.population],
            rng=rng,
            prior_log_density=priors if len(priors) == len(found) else None,
        )
        who = f"people of the population fitted to {', '.join(spec.population)}, one population draw per crowd"

        def people(n: int, draw: int) -> NDArray:
            return population.draw_crowd(n, rng=rng)

    points = list(spec.positions)
    psi = structure.mass_normalised(points)
    s = frequency = None
    frf = spec.frf
    if frf is not None:
        lo, hi = frf.frequency_hz
        frequency = np.linspace(lo, hi, frf.n_points)
        s = 2j * np.pi * frequency
    sizes = np.array(spec.scale, dtype=float)
    counts = [np.maximum(1, np.round(np.array([spec.positions[p] for p in points]) * k).astype(int)) for k in sizes]
    freqs = np.zeros((sizes.size, spec.n_draws, structure.n_modes))
    damping = np.zeros_like(freqs)
    overlap = np.zeros(freqs.shape, dtype=np.int64)
    frfs = []
    largest = int(np.argmax(sizes))
    for d in range(spec.n_draws):
        for j, count in enumerate(counts):
            shapes = np.repeat(psi, count, axis=0)
            crowd = Crowd(structure, [OccupantGroup(kind, people(shapes.shape[0], d), shapes)])
            modes = crowd.modes()
            freqs[j, d], damping[j, d] = modes.natural_frequency_hz, modes.damping_ratio
            overlap[j, d] = crowd.overlap(modes)
            if s is not None and frf is not None and j == largest:
                frfs.append(crowd.frf(s, frf.output, frf.input))
    empty = None if s is None or frf is None else structure.accelerance(s, frf.output, frf.input)
    return CrowdResult(
        sizes,
        np.array([c.sum() for c in counts]),
        freqs,
        damping,
        frequency,
        np.array(frfs) if frfs else None,
        empty,
        who,
        overlap,
    )
