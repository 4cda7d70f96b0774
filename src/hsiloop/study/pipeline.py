"""The study pipeline of Figures 2.6–2.7 as a graph of checkpointed stages, run in parallel.

1. the empty structure: fit on D1, calibrate on D2, check on D3;
2. each candidate occupant model with the structure's posterior as prior (eq. 2.11);
3. the evidence of every candidate by Vegas and by transitional MCMC;
4. groups of people predicted from their individual posteriors (eq. 4.2);
   optionally, how each 2 ln K moves when the controllers' prior widths are scaled;
5. the occupied structure's modes (computed from the posteriors when writing outputs).

Every stage draws its random numbers from a seed derived from the study's seed
and the stage's name alone, so a stage gives the same numbers whether the run
went straight through, was resumed from a checkpoint, or ran in another order
or process.
"""

from __future__ import annotations

import logging
import os
import pickle
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import HsiloopError
from ..evidence import EvidenceEstimate, model_evidence, prior_sensitivity
from ..inference import (
    FRFLikelihood,
    PredictiveCheck,
    UpdateResult,
    calibrate,
    posterior_predictive,
    structure_prior_from,
)
from ..io import atomic_write_bytes
from ..models import ClosedLoop
from .config import GroupSpec
from .prepare import PreparedStudy, build_occupant
from .schema import file_name

__all__ = ["Checkpoints", "GroupPrediction", "StudyResult", "predict_group", "run_pipeline", "run_pipelines", "stage_graph",
           "stage_seed", "worker_setup"]

logger = logging.getLogger(__name__)


#: Environment variables that cap a worker's BLAS / OpenMP threads.
_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


#: Scheduling order of stage kinds (longest work first).
_KIND_ORDER = {"structure": 0, "model": 1, "sensitivity": 2, "evidence": 3, "group": 4}


def stage_seed(seed: int, stage: str) -> int:
    """The seed of one stage: a function of the study's seed and the stage's name only."""
    return int(np.random.SeedSequence([seed, zlib.crc32(stage.encode())]).generate_state(1)[0])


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

    def _path(self, stage: str) -> Path:
        return self.folder / f"{file_name(stage)}.pkl"

    def load(self, stage: str) -> tuple[Any, float] | None:
        """The stage's value and wall time from its checkpoint, or None (not resuming, or not done)."""
        path = self._path(stage)
        if not (self.resume and path.exists()):
            return None
        try:
            with open(path, "rb") as handle:
                fingerprint, value, seconds = pickle.load(handle)
        except Exception as exc:  # a checkpoint from another hsiloop version, say
            raise HsiloopError(f"{path}: cannot read this checkpoint ({exc}); run without --resume") from None
        if fingerprint != self.fingerprint:
            raise HsiloopError(f"{path}: checkpoint of a different study file; run without --resume or use another --out")
        logger.info("%s: resumed from its checkpoint", stage)
        return value, seconds

    def store(self, stage: str, value: Any, seconds: float) -> Any:
        """Write the stage's checkpoint atomically; return the value as a resumed run would load it."""
        self.folder.mkdir(parents=True, exist_ok=True)
        data = pickle.dumps((self.fingerprint, value, seconds), protocol=pickle.HIGHEST_PROTOCOL)
        atomic_write_bytes(self._path(stage), data)
        # Later stages get the unpickled copy, resumed or not: memory layout (a
        # view vs a contiguous copy) changes summation order in the last bit,
        # and a last bit can move a draw across a constraint.
        return pickle.loads(data)[1]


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
    sensitivity: dict[str, dict] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)


def _calibrate_structure(prepared: PreparedStudy) -> UpdateResult:
    study = prepared.study
    cond = prepared.conditions[study.structure.condition]
    start = None
    if study.structure.start is not None:
        start = np.array([study.structure.start[p.name] for p in prepared.structure.structure.parameters])
    return calibrate(prepared.structure, prepared.structure_prior, *cond.by_role(), seed=stage_seed(study.seed, "structure"),
                     settings=study.sampler, start=start, error=study.error, label="structure")


def _calibrate_model(prepared: PreparedStudy, name: str, structure: UpdateResult) -> UpdateResult:
    study = prepared.study
    pm = prepared.models[name]
    cond = prepared.conditions[pm.spec.condition]
    prior = structure_prior_from(structure).merged(pm.occupant_prior)
    start = None
    if pm.spec.start is not None:
        means = list(structure.model_means())
        occupant = pm.model.occupants[pm.spec.occupant_name]
        start = np.array(means + [pm.spec.start[p.name] for p in occupant.parameters])
    return calibrate(pm.model, prior, *cond.by_role(), seed=stage_seed(study.seed, f"model/{name}"), settings=study.sampler,
                     start=start, error=study.error, label=name)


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
    (the people were tested apart); the error model of the group's records
    (sigma, and the gain scatter between hits) is the members' drawn values
    averaged. The band is checked against all three
    of the group's records, none of which was used for fitting.
    """
    rng = np.random.default_rng(seed)
    specs = [prepared.models[m].spec for m in group.members]
    occupants = {s.occupant_name: build_occupant(s.occupant) for s in specs}
    loop = ClosedLoop(prepared.structure.structure, occupants)
    struct_samples = structure.model_samples()
    n = min(n_draws, struct_samples.shape[0])
    columns = [struct_samples[rng.choice(struct_samples.shape[0], n)]]
    sigmas, taus = [], []
    for spec in specs:
        r = members[spec.name]
        pick = rng.choice(r.samples().shape[0], n)
        draws = r.samples()[pick]
        columns.append(draws[:, _columns(r, spec.occupant_name)])
        sigmas.append(draws[:, -1])
        if r.hit_scales is not None:
            taus.append(r.hit_scales.reshape(-1, r.hit_scales.shape[2])[pick])
    samples = np.column_stack([*columns, np.mean(sigmas, axis=0)])
    observations = prepared.conditions[group.condition].observations
    first = members[specs[0].name].likelihood
    likelihood = FRFLikelihood(loop, list(observations), prepared.study.error, require_stable=True,
                               gain_scatter=first.gain_scatter if taus else None,
                               frequency_drift=first.frequency_drift if taus else None,
                               decay_drift=first.decay_drift if taus else None)
    # The members' scales are those of one condition's hits: their mean per draw is the group's.
    check = posterior_predictive(likelihood, samples, rng, n_draws=n, hit_scales=np.mean(taus, axis=0) if taus else None)
    return GroupPrediction(group.name, group.members, check, n)


def _run_stage(prepared: PreparedStudy, stage: str, inputs: dict[str, Any]) -> tuple[Any, float]:
    """One stage's work (in a worker process or in this one) and its wall time.

    A calibration or evidence that fails on the data (no valid start, Vegas'
    chi-square test failed three times) returns its reason as a string; the
    study goes on without that model.
    """
    start = time.perf_counter()
    kind, _, name = stage.partition("/")
    if kind == "structure":
        value: Any = _calibrate_structure(prepared)
    elif kind == "model":
        try:
            value = _calibrate_model(prepared, name, inputs["structure"])
        except HsiloopError as exc:
            logger.warning("%s: calibration failed: %s", name, exc)
            value = str(exc)
    elif kind == "evidence":
        try:
            value = _evidence(prepared, name, inputs[f"model/{name}"])
        except HsiloopError as exc:
            logger.warning("%s: evidence failed: %s", name, exc)
            value = str(exc)
    elif kind == "sensitivity":
        e = prepared.study.evidence
        # Failed candidates are left out; the others' sensitivity still tells.
        results = {m: inputs[f"model/{m}"] for m in _candidates(prepared, name) if not isinstance(inputs[f"model/{m}"], str)}
        if len(results) < 2:
            return f"fewer than two candidates calibrated on {name}", time.perf_counter() - start
        try:
            value = prior_sensitivity(results, stage_seed(prepared.study.seed, stage), factors=e.prior_sensitivity,
                                      normalisation=e.normalisation, neval=e.neval)
        except HsiloopError as exc:
            logger.warning("prior sensitivity on %s failed: %s", name, exc)
            value = str(exc)
    else:
        group = next(g for g in prepared.study.groups if g.name == name)
        members = {m: inputs[f"model/{m}"] for m in group.members}
        value = predict_group(prepared, group, inputs["structure"], members, stage_seed(prepared.study.seed, stage),
                              prepared.study.sampler.n_predictive)
    return value, time.perf_counter() - start


def stage_graph(prepared: PreparedStudy) -> dict[str, tuple[str, ...]]:
    """Every stage of a study and the stages it needs."""
    out: dict[str, tuple[str, ...]] = {"structure": ()}
    for name in prepared.models:
        out[f"model/{name}"] = ("structure",)
    for name in prepared.models:
        out[f"evidence/{name}"] = (f"model/{name}",)
    for group in prepared.study.groups:
        out[f"group/{group.name}"] = ("structure", *(f"model/{m}" for m in group.members))
    if prepared.study.evidence.prior_sensitivity:
        for condition in dict.fromkeys(m.condition for m in prepared.study.models):
            if len(_candidates(prepared, condition)) > 1:
                out[f"sensitivity/{condition}"] = tuple(f"model/{m}" for m in _candidates(prepared, condition))
    return out


def _candidates(prepared: PreparedStudy, condition: str) -> list[str]:
    return [m.name for m in prepared.study.models if m.condition == condition]


def _collect(prepared: PreparedStudy, values: dict[str, Any], seconds: dict[str, float]) -> StudyResult:
    result = StudyResult(prepared, values["structure"], seconds=dict(seconds))
    for stage, value in values.items():
        kind, _, name = stage.partition("/")
        if kind == "structure":
            continue
        if isinstance(value, str):
            result.failures[name if kind == "model" else f"{kind} {name}"] = value
        elif kind == "model":
            result.models[name] = value
        elif kind == "evidence":
            result.evidence[name] = value
        elif kind == "sensitivity":
            result.sensitivity[name] = value
        else:
            result.groups[name] = value
    order = list(stage_graph(prepared))
    result.models = {k: result.models[k] for k in prepared.models if k in result.models}
    result.seconds = {k: result.seconds[k] for k in order if k in result.seconds}
    return result


def run_pipelines(
    prepared: list[PreparedStudy],
    checkpoints: list[Checkpoints],
    *,
    workers: int = 1,
    progress: Callable[[str, str], None] | None = None,
) -> list[StudyResult]:
    """Run (or resume) every stage of several prepared studies, ``workers`` stages at a time.

    Stages form a graph (structure -> each model -> its evidence; structure and
    members -> each group); a stage starts as soon as what it needs is done, in
    a worker process when ``workers > 1``. Every stage's numbers depend only on
    the study's seed and the stage's name, so the schedule does not change
    them. ``progress(study, stage)`` is called as each stage finishes. A stage
    that needs a failed model is recorded as failed without running.
    """
    if len(prepared) != len(checkpoints):
        raise HsiloopError("run_pipelines: one Checkpoints per study is needed")
    graphs = [stage_graph(p) for p in prepared]
    values: list[dict[str, Any]] = [{} for _ in prepared]
    seconds: list[dict[str, float]] = [{} for _ in prepared]
    tell = progress or (lambda study, stage: None)
    for i, graph in enumerate(graphs):
        for stage in graph:
            loaded = checkpoints[i].load(stage)
            if loaded is not None:
                values[i][stage], seconds[i][stage] = loaded
                tell(prepared[i].study.name, stage)
    pending = {(i, s) for i, g in enumerate(graphs) for s in g if s not in values[i]}
    running: dict = {}

    def priority(item: tuple[int, str]) -> tuple:
        # Long stages first, so that the last ones to run are short: calibrations (the larger models
        # first), then the sensitivity, then evidences and groups. The numbers do not depend on it.
        i, stage = item
        kind, _, name = stage.partition("/")
        size = prepared[i].models[name].model.n_params if kind == "model" else 0
        return (_KIND_ORDER.get(kind, len(_KIND_ORDER)), -size, i, list(graphs[i]).index(stage))

    def ready() -> list[tuple[int, str]]:
        out = []
        for i, stage in sorted(pending, key=priority):
            needs = graphs[i][stage]
            if all(n in values[i] for n in needs):
                out.append((i, stage))
        return out

    def finish(i: int, stage: str, value: Any, elapsed: float) -> None:
        values[i][stage], seconds[i][stage] = checkpoints[i].store(stage, value, elapsed), elapsed
        tell(prepared[i].study.name, stage)

    def start(i: int, stage: str, submit) -> None:
        pending.discard((i, stage))
        failed = [n for n in graphs[i][stage] if isinstance(values[i][n], str)]
        if failed and not stage.startswith("sensitivity/"):
            finish(i, stage, f"needs {', '.join(failed)}, which failed", 0.0)
            return
        inputs = {n: values[i][n] for n in graphs[i][stage]}
        submit(i, stage, inputs)

    if workers <= 1:
        def run_here(i, stage, inputs):
            finish(i, stage, *_run_stage(prepared[i], stage, inputs))

        while pending:
            for i, stage in ready()[:1]:
                start(i, stage, run_here)
    else:
        # Fresh interpreters with single-threaded BLAS: workers with OpenBLAS'
        # default thread pool ran each stage 3-4x slower, two of them on two cores.
        # The pool starts its processes on demand, so the variables stay set
        # until it is shut down.
        saved = {k: os.environ.get(k) for k in _THREAD_VARIABLES}
        os.environ.update({k: "1" for k in _THREAD_VARIABLES})
        try:
            _run_pool(prepared, workers, pending, running, ready, start, finish)
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
    return [_collect(p, v, s) for p, v, s in zip(prepared, values, seconds)]


def worker_setup(parent: int, log_level: int) -> None:
    """In a worker: log as the study's process does; exit as soon as it is gone (killed), not at the stage's end."""
    import threading

    logging.basicConfig(level=log_level, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("hsiloop").setLevel(log_level)

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, daemon=True).start()


def _run_pool(prepared, workers, pending, running, ready, start, finish) -> None:
    """The scheduling loop with a pool of ``workers`` spawned processes."""
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                             initializer=worker_setup,
                             initargs=(os.getpid(), logging.getLogger("hsiloop").getEffectiveLevel())) as pool:
        def submit(i, stage, inputs):
            running[pool.submit(_run_stage, prepared[i], stage, inputs)] = (i, stage)

        try:
            while pending or running:
                for i, stage in ready():
                    if len(running) >= workers:
                        break
                    start(i, stage, submit)
                if not running:
                    continue
                done, _ = wait(list(running), return_when=FIRST_COMPLETED)
                for future in done:
                    i, stage = running.pop(future)
                    finish(i, stage, *future.result())
        except BaseException:
            for future in running:
                future.cancel()
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def run_pipeline(prepared: PreparedStudy, checkpoints: Checkpoints, *, workers: int = 1) -> StudyResult:
    """Run (or resume) every stage of one prepared study; see :func:`run_pipelines`."""
    return run_pipelines([prepared], [checkpoints], workers=workers)[0]
