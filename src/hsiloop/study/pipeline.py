"""The study pipeline of Figures 2.6–2.7, one checkpointed stage at a time.

1. the empty structure: fit on D1, calibrate on D2, check on D3;
2. each candidate occupant model with the structure's posterior as prior (eq. 2.11);
3. the evidence of every candidate by Vegas and by transitional MCMC;
4. groups of people predicted from their individual posteriors (eq. 4.2);
5. the occupied structure's modes (computed from the posteriors when writing outputs).

Every stage draws its random numbers from a seed derived from the study's seed
and the stage's name alone, so a stage gives the same numbers whether the run
went straight through or was resumed from a checkpoint.
"""

from __future__ import annotations

import logging
import os
import pickle
import re
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import HsiloopError
from ..evidence import EvidenceEstimate, model_evidence
from ..inference import FRFLikelihood, PredictiveCheck, UpdateResult, calibrate, posterior_predictive, structure_prior_from
from ..io import atomic_write_bytes
from ..models import ClosedLoop
from .config import GroupSpec
from .prepare import PreparedStudy, build_occupant

__all__ = ["Checkpoints", "GroupPrediction", "StudyResult", "run_pipeline", "stage_seed"]

logger = logging.getLogger(__name__)


def stage_seed(seed: int, stage: str) -> int:
    """The seed of one stage: a function of the study's seed and the stage's name only."""
    return int(np.random.SeedSequence([seed, zlib.crc32(stage.encode())]).generate_state(1)[0])


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "x"


class Checkpoints:
    """One pickle per completed stage, written atomically, tagged with the study's fingerprint.

    Parameters
    ----------
    folder : path
        Where the checkpoints live (created on first write).
    fingerprint : str
        The study's; a checkpoint of another study (or another version of the
        file) is an error, not silently reused.
    resume : bool
        Reuse the checkpoints found; without it every stage runs again.
    """

    def __init__(self, folder: str | os.PathLike, fingerprint: str, resume: bool) -> None:
        self.folder, self.fingerprint, self.resume = Path(folder), fingerprint, resume

    def run(self, stage: str, compute: Callable[[], Any]) -> tuple[Any, float, bool]:
        """The stage's value (loaded or computed), its wall time when computed [s], and whether it was loaded."""
        path = self.folder / f"{_slug(stage)}.pkl"
        if self.resume and path.exists():
            try:
                with open(path, "rb") as handle:
                    fingerprint, value, seconds = pickle.load(handle)
            except Exception as exc:  # a checkpoint from another hsiloop version, say
                raise HsiloopError(f"{path}: cannot read this checkpoint ({exc}); run without --resume") from None
            if fingerprint != self.fingerprint:
                raise HsiloopError(f"{path}: checkpoint of a different study file; run without --resume or use another --out")
            logger.info("%s: resumed from its checkpoint", stage)
            return value, seconds, True
        start = time.perf_counter()
        value = compute()
        seconds = time.perf_counter() - start
        self.folder.mkdir(parents=True, exist_ok=True)
        data = pickle.dumps((self.fingerprint, value, seconds), protocol=pickle.HIGHEST_PROTOCOL)
        atomic_write_bytes(path, data)
        # Later stages get the value as a resumed run would: the unpickled copy.
        # Memory layout (a view vs a contiguous copy) changes summation order in
        # the last bit, and a last bit can move a draw across a constraint.
        return pickle.loads(data)[1], seconds, False


@dataclass(frozen=True)
class GroupPrediction:
    """A group's FRF predicted from its members' individual posteriors, against its records."""

    name: str
    members: tuple[str, ...]
    check: PredictiveCheck
    n_draws: int


@dataclass
class StudyResult:
    """What a study produced, stage by stage."""

    prepared: PreparedStudy
    structure: UpdateResult
    models: dict[str, UpdateResult] = field(default_factory=dict)
    failures: dict[str, str] = field(default_factory=dict)
    evidence: dict[str, dict[str, EvidenceEstimate]] = field(default_factory=dict)
    groups: dict[str, GroupPrediction] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)


def _calibrate_structure(prepared: PreparedStudy) -> UpdateResult:
    study = prepared.study
    cond = prepared.conditions[study.structure.condition]
    start = None
    if study.structure.start is not None:
        start = np.array([study.structure.start[p.name] for p in prepared.structure.structure.parameters])
    return calibrate(prepared.structure, prepared.structure_prior, *cond.observations, seed=stage_seed(study.seed, "structure"),
                     settings=study.sampler, start=start, error=study.error)


def _calibrate_model(prepared: PreparedStudy, name: str, structure: UpdateResult) -> UpdateResult:
    study = prepared.study
    pm = prepared.models[name]
    cond = prepared.conditions[pm.spec.condition]
    prior = structure_prior_from(structure).merged(pm.occupant_prior)
    start = None
    if pm.spec.start is not None:
        means = [s.mean for s in structure.summaries if s.name != "sigma"]
        occupant = pm.model.occupants[pm.spec.occupant_name]
        start = np.array(means + [pm.spec.start[p.name] for p in occupant.parameters])
    return calibrate(pm.model, prior, *cond.observations, seed=stage_seed(study.seed, f"model/{name}"), settings=study.sampler,
                     start=start, error=study.error)


def _evidence(prepared: PreparedStudy, name: str, result: UpdateResult) -> dict[str, EvidenceEstimate]:
    e = prepared.study.evidence
    return model_evidence(result, stage_seed(prepared.study.seed, f"evidence/{name}"), normalisation=e.normalisation,
                          neval=e.neval, n_repeats=e.n_repeats, tmcmc_runs=e.tmcmc_runs, tmcmc_samples=e.tmcmc_samples,
                          methods=e.methods)


def _columns(result: UpdateResult, prefix: str) -> list[int]:
    return [i for i, n in enumerate(result.names) if n.startswith(prefix + ".")]


def predict_group(prepared: PreparedStudy, group: GroupSpec, structure: UpdateResult,
                  members: dict[str, UpdateResult], seed: int, n_draws: int = 4000) -> GroupPrediction:
    """Eq. 4.2: the members' controllers in parallel on the structure, each from its own posterior.

    The structure's parameters are draws of the empty structure's posterior; each
    member's occupant parameters are independent draws of that member's posterior
    (the people were tested apart); sigma, the error level of the group's records,
    is the members' drawn sigmas averaged. The band is checked against all three
    of the group's records, none of which was used for fitting.
    """
    rng = np.random.default_rng(seed)
    specs = [prepared.models[m].spec for m in group.members]
    occupants = {s.occupant_name: build_occupant(s.occupant) for s in specs}
    loop = ClosedLoop(prepared.structure.structure, occupants)
    struct_samples = structure.samples()
    n = min(n_draws, struct_samples.shape[0])
    columns = [struct_samples[rng.choice(struct_samples.shape[0], n), :-1]]
    sigmas = []
    for spec in specs:
        r = members[spec.name]
        draws = r.samples()[rng.choice(r.samples().shape[0], n)]
        columns.append(draws[:, _columns(r, spec.occupant_name)])
        sigmas.append(draws[:, -1])
    samples = np.column_stack([*columns, np.mean(sigmas, axis=0)])
    observations = prepared.conditions[group.condition].observations
    likelihood = FRFLikelihood(loop, list(observations), prepared.study.error, require_stable=True)
    check = posterior_predictive(likelihood, samples, rng, n_draws=n)
    return GroupPrediction(group.name, group.members, check, n)


def run_pipeline(prepared: PreparedStudy, checkpoints: Checkpoints, progress: Callable[[str], None] | None = None) -> StudyResult:
    """Run (or resume) every stage of a prepared study.

    A candidate whose calibration fails (no valid start, say) is recorded in
    ``failures`` with the reason and left out of the evidence and the groups;
    the other candidates go on.
    """
    study = prepared.study
    tell = progress or (lambda stage: None)

    tell("structure")
    structure, seconds, _ = checkpoints.run("structure", lambda: _calibrate_structure(prepared))
    result = StudyResult(prepared, structure, seconds={"structure": seconds})
    for name in prepared.models:
        tell(f"model {name}")

        def attempt(name=name):
            try:
                return _calibrate_model(prepared, name, structure)
            except HsiloopError as exc:
                logger.warning("%s: calibration failed: %s", name, exc)
                return str(exc)

        value, seconds, _ = checkpoints.run(f"model/{name}", attempt)
        result.seconds[f"model/{name}"] = seconds
        if isinstance(value, str):
            result.failures[name] = value
        else:
            result.models[name] = value
    for name, calibrated in result.models.items():
        tell(f"evidence {name}")

        def evidence(name=name, calibrated=calibrated):
            try:
                return _evidence(prepared, name, calibrated)
            except HsiloopError as exc:
                logger.warning("%s: evidence failed: %s", name, exc)
                return str(exc)

        value, seconds, _ = checkpoints.run(f"evidence/{name}", evidence)
        result.seconds[f"evidence/{name}"] = seconds
        if isinstance(value, str):
            result.failures[f"evidence {name}"] = value
        else:
            result.evidence[name] = value
    for group in study.groups:
        tell(f"group {group.name}")
        missing = [m for m in group.members if m not in result.models]
        if missing:
            result.failures[f"group {group.name}"] = f"member(s) {', '.join(missing)} failed to calibrate"
            continue
        value, seconds, _ = checkpoints.run(
            f"group/{group.name}",
            lambda: predict_group(prepared, group, structure, result.models, stage_seed(study.seed, f"group/{group.name}"),
                                  study.sampler.n_predictive),
        )
        result.groups[group.name] = value
        result.seconds[f"group/{group.name}"] = seconds
    return result
