"""The study's serviceability stages (``[[serviceability]]``): each load case on the calibrated occupied structures."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import HsiloopError
from ..inference import UpdateResult
from ..serviceability import HarmonicLoad, ServiceabilityCheck, TransientLoad, serviceability_check, transient_check
from .config import ServiceabilitySpec
from .prepare import PreparedStudy

__all__ = ["ServiceabilityResult", "run_serviceability"]


@dataclass(frozen=True)
class ServiceabilityResult:
    """One load case checked on each of its models.

    Parameters
    ----------
    name : str
        The load case.
    checks : dict of str to ServiceabilityCheck
        By model: the occupied structure and, where the occupant's mass is known, the mass-only one.
    failures : dict of str to str
        Models whose calibration failed or whose check could not be made, with the reason.
    limit : float
        The limit checked, in the measure's unit (:func:`~hsiloop.serviceability.measure_unit`).
    source : str
        Where the load and the limit come from.
    """

    name: str
    checks: dict[str, ServiceabilityCheck]
    failures: dict[str, str]
    limit: float
    source: str


def _load(spec: ServiceabilitySpec) -> HarmonicLoad | TransientLoad:
    if spec.load == "transient":
        return TransientLoad.from_array(
            spec.name, np.asarray(spec.force_n), float(spec.sampling_rate_hz or 0.0), source=spec.source
        )
    if spec.contact_ratio is not None:
        return HarmonicLoad.jumping(
            spec.name,
            weight_n=float(spec.weight_n or 0.0),
            frequency_hz=spec.pacing_hz[0],
            contact_ratio=spec.contact_ratio,
            n_harmonics=spec.n_harmonics,
            source=spec.source,
        )
    return HarmonicLoad.from_factors(
        spec.name,
        weight_n=float(spec.weight_n or 0.0),
        frequency_hz=spec.pacing_hz[0],
        factors=spec.factors,
        phases_rad=spec.phases_rad,
        source=spec.source,
    )


def run_serviceability(
    prepared: PreparedStudy, spec: ServiceabilitySpec, inputs: dict, seed: int
) -> ServiceabilityResult:
    """Check one load case on the calibrated models in ``inputs`` (their stage values).

    Each model's occupied structure over ``spec.n_draws`` posterior draws (drawn without
    replacement), and the same structure draws with the occupant as its mass (``spec.mass_kg``
    or the person's measured mass) where one is known.

    Parameters
    ----------
    prepared : PreparedStudy
        The study.
    spec : ServiceabilitySpec
        The load case.
    inputs : dict
        The stages' values by stage name (``model/<name>``); a string is a failed calibration.
    seed : int
        The stage's seed (which draws are used).

    Returns
    -------
    ServiceabilityResult
    """
    rng = np.random.default_rng(seed)
    load = _load(spec)
    checks: dict[str, ServiceabilityCheck] = {}
    failures: dict[str, str] = {}
    for name in spec.models:
        result = inputs[f"model/{name}"]
        if not isinstance(result, UpdateResult):
            failures[name] = f"not calibrated: {result}"
            continue
        draws = result.model_samples()
        draws = draws[rng.choice(draws.shape[0], min(spec.n_draws, draws.shape[0]), replace=False)]
        mass = spec.mass_kg if spec.mass_kg is not None else prepared.models[name].spec.occupant_mass_kg
        masses = None if mass is None else [float(mass)]
        try:
            if isinstance(load, TransientLoad):
                checks[name] = transient_check(
                    result.model,
                    load,
                    limit=spec.limit,
                    theta=draws,
                    measure=spec.measure,
                    weighting=spec.weighting,
                    masses_kg=masses,
                    risk=spec.risk,
                )
            else:
                pacing = spec.pacing_hz
                checks[name] = serviceability_check(
                    result.model,
                    load,
                    limit=spec.limit,
                    theta=draws,
                    pacing_hz=np.linspace(pacing[0], pacing[1], spec.n_pacing) if len(pacing) == 2 else None,
                    measure=spec.measure,
                    weighting=spec.weighting or "Wb",
                    masses_kg=masses,
                    risk=spec.risk,
                )
        except HsiloopError as exc:
            failures[name] = str(exc)
    return ServiceabilityResult(spec.name, checks, failures, spec.limit, spec.cited_source)
