"""The study pipeline of Figures 2.6–2.7 as a graph of checkpointed stages, run in parallel.

1. the empty structure: fit on D1, calibrate on D2, check on D3;
2. each candidate occupant model with the structure's posterior as prior (eq. 2.11);
3. the evidence of every candidate by Vegas and by transitional MCMC;
4. groups of people predicted from their individual posteriors (eq. 4.2);
   optionally, how each 2 ln K moves when the occupants' prior widths are scaled;
5. the occupied structure's modes (computed from the posteriors when writing outputs).

Every stage draws its random numbers from a seed derived from the study's seed
and the stage's name alone, so a stage gives the same numbers whether the run
went straight through, was resumed from a checkpoint, or ran in another order
or process.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
import zlib
from collections.abc import Callable, Mapping
from concurrent.futures import Executor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import HsiloopError
from ..evidence import EvidenceEstimate, model_evidence, prior_sensitivity
from ..evidence.selection import BayesFactorTable
from ..inference import (
    FRFLikelihood,
    PredictiveCheck,
    UpdateResult,
    calibrate,
    posterior_predictive,
    structure_prior_from,
)
from ..inference.diagnostics import Convergence, ParameterSummary
from ..inference.fit import PreliminaryFit
from ..inference.metropolis import MCMCResult
from ..inference.prior import JointPrior
from ..inference.scores import PredictiveScore
from ..inference.tables import distribution_parameters
from ..inference.tmcmc import TMCMCResult
from ..inference.update import restore_update_result
from ..io.checkpoint import read_checkpoint, write_checkpoint
from ..models import ClosedLoop, TransferModel
from ..serviceability import Exceedance, HarmonicLoad, HistoryBand, ServiceabilityCheck, TransientLoad
from .config import GroupSpec
from .crowd_stage import CrowdResult, run_crowd
from .prepare import PreparedStudy, build_occupant
from .schema import file_name
from .serviceability_stage import ServiceabilityResult, run_serviceability

__all__ = [
    "Checkpoints",
    "GroupPrediction",
    "StudyResult",
    "predict_group",
    "run_pipeline",
    "run_pipelines",
    "run_stage",
    "stage_fingerprints",
    "stage_graph",
    "stage_seed",
    "worker_setup",
]

logger = logging.getLogger(__name__)


#: Scheduling order of stage kinds (longest work first).
_KIND_ORDER = {"structure": 0, "model": 1, "crowd": 2, "serviceability": 2, "sensitivity": 3, "evidence": 4, "group": 5}


def stage_seed(seed: int, stage: str) -> int:
    """The seed of one stage: a function of the study's seed and the stage's name only.

    Parameters
    ----------
    seed : int
        The study's seed.
    stage : str
        The stage's name.

    Returns
    -------
    int
    """
    return int(np.random.SeedSequence([seed, zlib.crc32(stage.encode())]).generate_state(1)[0])


#: The result types a checkpoint may hold (nothing else is ever built from a file).
_REGISTRY: dict[str, type] = {
    cls.__name__: cls
    for cls in (
        UpdateResult,
        PreliminaryFit,
        TMCMCResult,
        MCMCResult,
        ParameterSummary,
        Convergence,
        PredictiveCheck,
        PredictiveScore,
        EvidenceEstimate,
        BayesFactorTable,
    )
}
#: Code, not data: rebuilt from the prepared study when a checkpoint is read.
_CONTEXT = {TransferModel: "model", JointPrior: "prior", FRFLikelihood: "likelihood"}
_PLACEHOLDERS = {"model": None, "prior": None, "likelihood": None}


class Checkpoints:
    """One data file per completed stage (JSON tree and arrays, hashed; never a pickle), written atomically.

    Parameters
    ----------
    folder : path
        Where the checkpoints live (created on first write).
    fingerprints : mapping of str to str
        Each stage's fingerprint (:func:`stage_fingerprints`): what the stage
        depends on. A checkpoint whose fingerprint differs (changed records,
        settings or hsiloop version) is refused, not silently reused.
    resume : bool
        Reuse the checkpoints found; without it every stage runs again.
    """

    def __init__(self, folder: str | os.PathLike, fingerprints: Mapping[str, str], resume: bool) -> None:
        self.folder, self.fingerprints, self.resume = Path(folder), dict(fingerprints), resume
        names: dict[str, str] = {}
        for stage in self.fingerprints:
            name = f"{file_name(stage)}.npz"
            if name in names:
                raise HsiloopError(
                    f"stages '{names[name]}' and '{stage}' would share the checkpoint file {name}; rename one"
                )
            names[name] = stage
        self._files = names

    def _path(self, stage: str) -> Path:
        return self.folder / f"{file_name(stage)}.npz"

    def check_folder(self) -> None:
        """Refuse to resume from a folder holding anything but this study's checkpoint files (a planted file, a link)."""
        if not (self.resume and self.folder.exists()):
            return
        if self.folder.is_symlink() or not self.folder.is_dir():
            raise HsiloopError(f"{self.folder}: the checkpoint folder is a link or not a folder; refused")
        for entry in self.folder.iterdir():
            if entry.name not in self._files or entry.is_symlink() or not entry.is_file():
                raise HsiloopError(
                    f"{entry}: not a checkpoint of this study; refusing to resume (run without --resume)"
                )

    def load(self, stage: str) -> tuple[Any, float] | None:
        """The stage's value (its model, prior and likelihood still to restore) and wall time, or None (not done)."""
        path = self._path(stage)
        if not (self.resume and (path.exists() or path.is_symlink())):
            return None
        header, document = read_checkpoint(path, header={"stage": stage}, registry=_REGISTRY, context=_PLACEHOLDERS)
        if header.get("fingerprint") != self.fingerprints[stage]:
            # Its records, its settings or hsiloop changed since: it runs again (and so does what needs it).
            logger.warning("%s: changed since its checkpoint (records, settings or version); running it again", stage)
            return None
        logger.info("%s: resumed from its checkpoint", stage)
        return document["value"], float(document["seconds"])

    def store(self, stage: str, value: Any, seconds: float) -> Any:
        """Write the stage's checkpoint atomically; return the value as a resumed run would read it (to restore)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        header = {"stage": stage, "fingerprint": self.fingerprints[stage]}
        data = write_checkpoint(
            self._path(stage), {"value": value, "seconds": float(seconds)}, header=header, context=_CONTEXT
        )
        # Later stages get the copy read back, resumed or not: memory layout (a
        # view vs a contiguous copy) changes summation order in the last bit,
        # and a last bit can move a draw across a constraint.
        return read_checkpoint(data, header=header, registry=_REGISTRY, context=_PLACEHOLDERS)[1]["value"]


def _records_hash(records) -> str:
    h = hashlib.sha256()
    for r in records:
        h.update(f"{r.sampling_rate_hz!r}:{r.force.shape}:{r.responses.shape}".encode())
        h.update(np.ascontiguousarray(r.force, dtype=float).tobytes())
        h.update(np.ascontiguousarray(r.responses, dtype=float).tobytes())
    return h.hexdigest()


def _digest(*parts: Any) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:24]


def stage_fingerprints(prepared: PreparedStudy) -> dict[str, str]:
    """Each stage's fingerprint.

    The settings it reads, the content of the records it uses, the stages
    before it and the hsiloop version. A change elsewhere in the study
    (``neval`` for a calibration, another model) keeps it.

    Parameters
    ----------
    prepared : PreparedStudy
        The study, records read.

    Returns
    -------
    dict of str to str
    """
    study = prepared.study
    raw = study.raw

    def condition(name: str) -> list:
        c = prepared.conditions[name]
        return [name, list(c.roles), _records_hash(c.records), asdict(c.settings)]

    def priors(spec) -> list:
        # The priors as resolved (a priors file's or a shipped table's content, not only its name).
        blocks = [[str(k), type(d).__name__, distribution_parameters(d)] for k, d in spec.blocks.items()]
        derived = [
            [d.label, type(d.distribution).__name__, distribution_parameters(d.distribution)] for d in spec.derived
        ]
        return [blocks, derived, [c.label for c in spec.constraints]]

    common = [__version__, study.seed, study.error, raw.get("sampler", {})]
    sensitivity_keys = ("prior_sensitivity", "prior_sensitivity_scope", "prior_sensitivity_tempered")
    evidence = {k: v for k, v in raw.get("evidence", {}).items() if k not in sensitivity_keys}
    out = {
        "structure": _digest(
            "structure",
            common,
            raw["structure"],
            priors(prepared.structure_prior),
            condition(study.structure.condition),
        )
    }
    for name, pm in prepared.models.items():
        spec = pm.spec
        out[f"model/{name}"] = _digest(
            "model",
            common,
            out["structure"],
            raw["models"][name],
            spec.occupant_mass_kg,
            priors(pm.occupant_prior),
            condition(spec.condition),
        )
        out[f"evidence/{name}"] = _digest("evidence", out[f"model/{name}"], evidence)
    for g in study.groups:
        out[f"group/{g.name}"] = _digest(
            "group",
            common,
            out["structure"],
            raw["groups"][g.name],
            [out[f"model/{m}"] for m in g.members],
            condition(g.condition),
        )
    for stage, needs in stage_graph(prepared).items():
        if stage == "crowd":
            out[stage] = _digest("crowd", __version__, study.seed, raw["crowd"], [out[n] for n in needs])
        if stage.startswith("serviceability/"):
            case = next(s for s in study.serviceability if s.name == stage.partition("/")[2])
            force = hashlib.sha256(np.array(case.force_n, dtype=np.float64).tobytes()).hexdigest()
            settings = {k: v for k, v in vars(case).items() if k not in ("force_n", "force_file")}
            out[stage] = _digest("serviceability", __version__, study.seed, settings, force, [out[n] for n in needs])
        if stage.startswith("sensitivity/"):
            out[stage] = _digest(
                "sensitivity",
                evidence,
                [raw.get("evidence", {}).get(k) for k in sensitivity_keys],
                study.evidence.prior_sensitivity_scope,  # the default's value too: it changed on 2026-12-21
                [out[n] for n in needs],
            )
    return out


def _restore(prepared: PreparedStudy, stage: str, value: Any, values: Mapping[str, Any]) -> Any:
    """A stage's value read from data, its calibrations' model, prior and likelihood rebuilt from the study."""
    if not isinstance(value, UpdateResult):
        return value
    study = prepared.study
    if stage == "structure":
        model, spec, condition = prepared.structure, prepared.structure_prior, study.structure.condition
    else:
        name = stage.partition("/")[2]
        pm = prepared.models[name]
        model, condition = pm.model, pm.spec.condition
        spec = structure_prior_from(values["structure"]).merged(pm.occupant_prior)
    try:
        return restore_update_result(
            value, model, spec, *prepared.conditions[condition].by_role(), settings=study.sampler, error=study.error
        )
    except HsiloopError as exc:
        raise HsiloopError(f"checkpoint of {stage}: {exc}; run without --resume") from None


@dataclass(frozen=True)
class GroupPrediction:
    """A group's FRF predicted from its members' individual posteriors, against its records.

    Parameters
    ----------
    name : str
        The group.
    members : tuple of str
        The candidates it was predicted from.
    check : PredictiveCheck
        The predictive band against the group's records.
    n_draws : int
        Joint draws of the prediction.
    """

    name: str
    members: tuple[str, ...]
    check: PredictiveCheck
    n_draws: int


_REGISTRY[GroupPrediction.__name__] = GroupPrediction

_REGISTRY[CrowdResult.__name__] = CrowdResult
for _cls in (ServiceabilityResult, ServiceabilityCheck, Exceedance, HarmonicLoad, TransientLoad, HistoryBand):
    _REGISTRY[_cls.__name__] = _cls


@dataclass
class StudyResult:
    """What a study produced, stage by stage.

    Parameters
    ----------
    prepared : PreparedStudy
        The study, records read.
    structure : UpdateResult
        The empty structure's calibration.
    models : dict of str to UpdateResult
        Each candidate's calibration.
    failures : dict of str to str
        Stages that failed, with the reason.
    evidence : dict
        Each candidate's estimates by method.
    groups : dict of str to GroupPrediction
        Each group's prediction.
    sensitivity : dict
        Per condition, the prior-sensitivity tables.
    seconds : dict of str to float
        Each stage's run time.
    crowd : CrowdResult, optional
        The ``[crowd]`` predictions.
    serviceability : dict of str to ServiceabilityResult
        Each ``[[serviceability]]`` load case checked.
    """

    prepared: PreparedStudy
    structure: UpdateResult
    models: dict[str, UpdateResult] = field(default_factory=dict)
    failures: dict[str, str] = field(default_factory=dict)
    evidence: dict[str, dict[str, EvidenceEstimate]] = field(default_factory=dict)
    groups: dict[str, GroupPrediction] = field(default_factory=dict)
    sensitivity: dict[str, dict] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)
    crowd: Any = None
    serviceability: dict[str, ServiceabilityResult] = field(default_factory=dict)


def _calibrate_structure(prepared: PreparedStudy) -> UpdateResult:
    study = prepared.study
    cond = prepared.conditions[study.structure.condition]
    start = None
    if study.structure.start is not None:
        start = np.array([study.structure.start[p.name] for p in prepared.structure.structure.parameters])
    return calibrate(
        prepared.structure,
        prepared.structure_prior,
        *cond.by_role(),
        rng=stage_seed(study.seed, "structure"),
        settings=study.sampler,
        start=start,
        error=study.error,
        label="structure",
    )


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
    return calibrate(
        pm.model,
        prior,
        *cond.by_role(),
        rng=stage_seed(study.seed, f"model/{name}"),
        settings=study.sampler,
        start=start,
        error=study.error,
        label=name,
    )


def _evidence(prepared: PreparedStudy, name: str, result: UpdateResult) -> dict[str, EvidenceEstimate]:
    e = prepared.study.evidence
    return model_evidence(
        result,
        stage_seed(prepared.study.seed, f"evidence/{name}"),
        normalisation=e.normalisation,
        neval=e.neval,
        n_repeats=e.n_repeats,
        tmcmc_runs=e.tmcmc_runs,
        tmcmc_samples=e.tmcmc_samples,
        methods=e.methods,
    )


def _columns(result: UpdateResult, prefix: str) -> list[int]:
    return [i for i, n in enumerate(result.names) if n.startswith(prefix + ".")]


def predict_group(
    prepared: PreparedStudy,
    group: GroupSpec,
    structure: UpdateResult,
    members: dict[str, UpdateResult],
    seed: int,
    n_draws: int = 4000,
) -> GroupPrediction:
    """Eq. 4.2: the members' controllers in parallel on the structure, each from its own posterior.

    The structure's parameters are draws of the empty structure's posterior; each
    member's occupant parameters are independent draws of that member's posterior
    (the people were tested apart); the error model of the group's records
    (sigma, and the gain scatter between hits) is the members' drawn values
    averaged. The band is checked against all three
    of the group's records, none of which was used for fitting.

    Parameters
    ----------
    prepared : PreparedStudy
        The study, records read.
    group : GroupSpec
        The group.
    structure : UpdateResult
        The empty structure's calibration.
    members : dict of str to UpdateResult
        The members' calibrations.
    seed : int
        The stage's seed.
    n_draws : int
        Joint draws.

    Returns
    -------
    GroupPrediction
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
    if first is None:  # a calibrated member always carries its likelihood
        raise HsiloopError(f"group {group.name!r}: member {specs[0].name!r} carries no likelihood")
    likelihood = FRFLikelihood(
        loop,
        list(observations),
        prepared.study.error,
        require_stable=True,
        gain_scatter=first.gain_scatter if taus else None,
        frequency_drift=first.frequency_drift if taus else None,
        decay_drift=first.decay_drift if taus else None,
        decay_form=first.decay_form,
        noise_floor=first.noise_floor,
    )
    # The members' scales are those of one condition's hits: their mean per draw is the group's.
    check = posterior_predictive(
        likelihood, samples, rng, n_draws=n, hit_scales=np.mean(taus, axis=0) if taus else None
    )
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
        results = {
            m: inputs[f"model/{m}"] for m in _candidates(prepared, name) if not isinstance(inputs[f"model/{m}"], str)
        }
        # The base is the evidence stage's ln Z (the method the ranking reads), not a second integration;
        # a model without one is not ranked, so it is left out here too.
        evidences = {m: inputs[f"evidence/{m}"] for m in results}
        base = {m: v[e.methods[0]].log_evidence for m, v in evidences.items() if not isinstance(v, str)}
        if len(base) < 2:
            return f"fewer than two candidates with an evidence on {name}", time.perf_counter() - start
        try:
            value = prior_sensitivity(
                {m: r for m, r in results.items() if m in base},
                stage_seed(prepared.study.seed, stage),
                factors=e.prior_sensitivity,
                normalisation=e.normalisation,
                neval=e.neval,
                scope=e.prior_sensitivity_scope,
                base_log_z=base,
                tempered=e.prior_sensitivity_tempered,
            )
        except HsiloopError as exc:
            logger.warning("prior sensitivity on %s failed: %s", name, exc)
            value = str(exc)
    elif kind == "crowd":
        try:
            value = run_crowd(prepared, inputs, stage_seed(prepared.study.seed, stage))
        except HsiloopError as exc:
            logger.warning("crowd failed: %s", exc)
            value = str(exc)
    elif kind == "serviceability":
        spec = next(s for s in prepared.study.serviceability if s.name == name)
        try:
            value = run_serviceability(prepared, spec, inputs, stage_seed(prepared.study.seed, stage))
        except HsiloopError as exc:
            logger.warning("serviceability %s failed: %s", name, exc)
            value = str(exc)
    else:
        group = next(g for g in prepared.study.groups if g.name == name)
        members = {m: inputs[f"model/{m}"] for m in group.members}
        value = predict_group(
            prepared,
            group,
            inputs["structure"],
            members,
            stage_seed(prepared.study.seed, stage),
            prepared.study.sampler.n_predictive,
        )
    return value, time.perf_counter() - start


def stage_graph(prepared: PreparedStudy) -> dict[str, tuple[str, ...]]:
    """Every stage of a study and the stages it needs.

    Parameters
    ----------
    prepared : PreparedStudy
        The study, records read.

    Returns
    -------
    dict of str to tuple of str
    """
    out: dict[str, tuple[str, ...]] = {"structure": ()}
    for name in prepared.models:
        out[f"model/{name}"] = ("structure",)
    for name in prepared.models:
        out[f"evidence/{name}"] = (f"model/{name}",)
    for group in prepared.study.groups:
        out[f"group/{group.name}"] = ("structure", *(f"model/{m}" for m in group.members))
    crowd = prepared.study.crowd
    if crowd is not None:
        out["crowd"] = tuple(f"model/{m}" for m in ([crowd.model] if crowd.model else list(crowd.population)))
    for case in prepared.study.serviceability:
        out[f"serviceability/{case.name}"] = tuple(f"model/{m}" for m in case.models)
    if prepared.study.evidence.prior_sensitivity:
        for condition in dict.fromkeys(m.condition for m in prepared.study.models):
            if len(_candidates(prepared, condition)) > 1:
                names = _candidates(prepared, condition)
                out[f"sensitivity/{condition}"] = (*(f"model/{m}" for m in names), *(f"evidence/{m}" for m in names))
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
            result.failures[name if kind == "model" else f"{kind} {name}".strip()] = value
        elif kind == "model":
            result.models[name] = value
        elif kind == "evidence":
            result.evidence[name] = value
        elif kind == "sensitivity":
            result.sensitivity[name] = value
        elif kind == "crowd":
            result.crowd = value
        elif kind == "serviceability":
            result.serviceability[name] = value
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
    executor: Executor | None = None,
) -> list[StudyResult]:
    """Run (or resume) every stage of several prepared studies, ``workers`` stages at a time.

    Stages form a graph (structure -> each model -> its evidence; structure and
    members -> each group); a stage starts as soon as what it needs is done, in
    a worker process when ``workers > 1``, or on ``executor`` when one is given
    (any ``concurrent.futures.Executor``, e.g. a Dask cluster's
    ``Client.get_executor()``). Every stage's numbers depend only on the
    study's seed and the stage's name, and each stage runs with single-threaded
    BLAS wherever it runs, so neither the schedule nor the executor changes
    them. Checkpoints are written here, in the calling process.
    ``progress(study, stage)`` is called as each stage finishes. A stage that
    needs a failed model is recorded as failed without running.

    Parameters
    ----------
    prepared : list of PreparedStudy
        The studies.
    checkpoints : list of Checkpoints
        One per study.
    workers : int
        Stages run at once (local worker processes).
    progress : callable, optional
        Called with (study, stage) as each stage finishes.
    executor : concurrent.futures.Executor, optional
        Runs the stages instead of local workers.

    Returns
    -------
    list of StudyResult
        One per study, in order.
    """
    if len(prepared) != len(checkpoints):
        raise HsiloopError("run_pipelines: one Checkpoints per study is needed")
    graphs = [stage_graph(p) for p in prepared]
    values: list[dict[str, Any]] = [{} for _ in prepared]
    seconds: list[dict[str, float]] = [{} for _ in prepared]
    tell = progress or (lambda study, stage: None)
    for i, graph in enumerate(graphs):
        checkpoints[i].check_folder()
        for stage in graph:  # the graph lists every stage after the stages it needs
            if any(n not in values[i] for n in graph[stage]):
                continue  # what it needs runs again, so it does too
            loaded = checkpoints[i].load(stage)
            if loaded is not None:
                values[i][stage] = _restore(prepared[i], stage, loaded[0], values[i])
                seconds[i][stage] = loaded[1]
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
        stored = checkpoints[i].store(stage, value, elapsed)
        values[i][stage], seconds[i][stage] = _restore(prepared[i], stage, stored, values[i]), elapsed
        tell(prepared[i].study.name, stage)

    def start(i: int, stage: str, submit) -> None:
        pending.discard((i, stage))
        failed = [n for n in graphs[i][stage] if isinstance(values[i][n], str)]
        if failed and not stage.startswith(("sensitivity/", "serviceability/")):  # these use what succeeded
            finish(i, stage, f"needs {', '.join(failed)}, which failed", 0.0)
            return
        inputs = {n: values[i][n] for n in graphs[i][stage]}
        submit(i, stage, inputs)

    if executor is not None:
        _run_on(executor, prepared, max(1, workers), pending, running, ready, start, finish)
    elif workers <= 1:

        def run_here(i, stage, inputs):
            finish(i, stage, *run_stage(prepared[i], stage, inputs))

        while pending:
            for i, stage in ready()[:1]:
                start(i, stage, run_here)
    else:
        _run_pool(prepared, workers, pending, running, ready, start, finish)
    return [_collect(p, v, s) for p, v, s in zip(prepared, values, seconds)]


def run_stage(prepared: PreparedStudy, stage: str, inputs: dict[str, Any]) -> tuple[Any, float]:
    """One stage's work with single-threaded BLAS, wherever it runs (this process, a worker, a Dask worker).

    Workers with OpenBLAS' default thread pool ran each stage 3-4x slower, two
    of them on two cores; one thread everywhere also keeps the numbers the same
    whichever executor runs the stage. The limit is threadpoolctl's, for this
    call only: nothing in the process' environment changes.

    Parameters
    ----------
    prepared : PreparedStudy
        The study, records read.
    stage : str
        The stage's name (``structure``, ``model/<name>``, ...).
    inputs : dict
        The values of the stages it needs.

    Returns
    -------
    value : object
        The stage's value.
    seconds : float
        Its run time.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return _run_stage(prepared, stage, inputs)


def _schedule(submit, workers: int, pending, running, ready, start, finish) -> None:
    """Submit ready stages while fewer than ``workers`` run; finish each as it completes."""
    from concurrent.futures import FIRST_COMPLETED, wait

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


def _keep_completed(running, finish) -> None:
    """After an interruption: checkpoint every stage that completed meanwhile; cancel the rest."""
    for future, (i, stage) in list(running.items()):
        if future.done() and not future.cancelled() and future.exception() is None:
            try:
                finish(i, stage, *future.result())
            except BaseException:  # noqa: BLE001 - the original interruption is what to report
                logger.warning("%s: completed but could not be checkpointed", stage)
    for future in running:
        future.cancel()


def _run_on(executor: Executor, prepared, workers, pending, running, ready, start, finish) -> None:
    """The scheduling loop on a caller's executor (a Dask cluster, say), ``workers`` stages at a time."""

    def submit(i, stage, inputs):
        running[executor.submit(run_stage, prepared[i], stage, inputs)] = (i, stage)

    try:
        _schedule(submit, workers, pending, running, ready, start, finish)
    except BaseException:
        _keep_completed(running, finish)
        raise


def worker_setup(parent: int, log_level: int) -> None:
    """In a worker: log as the study's process does; exit as soon as it is gone (killed), not at the stage's end.

    Parameters
    ----------
    parent : int
        The study process' PID.
    log_level : int
        Its logging level.
    """
    import signal
    import threading

    logging.basicConfig(level=log_level, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("hsiloop").setLevel(log_level)
    # Ctrl-C reaches the whole process group: the parent stops the workers, which print nothing.
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, daemon=True).start()


def _run_pool(prepared, workers, pending, running, ready, start, finish) -> None:
    """The scheduling loop with a pool of ``workers`` spawned processes."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    before = set(multiprocessing.active_children())
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=worker_setup,
        initargs=(os.getpid(), logging.getLogger("hsiloop").getEffectiveLevel()),
    )

    def submit(i, stage, inputs):
        running[pool.submit(run_stage, prepared[i], stage, inputs)] = (i, stage)

    try:
        _schedule(submit, workers, pending, running, ready, start, finish)
    except BaseException:
        # Interrupted (Ctrl-C, SIGTERM) or failed: keep every stage that completed meanwhile, then stop the
        # running ones at once instead of waiting for them to end.
        _keep_completed(running, finish)
        for child in set(multiprocessing.active_children()) - before:  # this pool's workers, started on demand
            child.terminate()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def run_pipeline(prepared: PreparedStudy, checkpoints: Checkpoints, *, workers: int = 1) -> StudyResult:
    """Run (or resume) every stage of one prepared study; see :func:`run_pipelines`.

    Parameters
    ----------
    prepared : PreparedStudy
        The study, records read.
    checkpoints : Checkpoints
        Where stages are saved and resumed from.
    workers : int
        Stages run at once.

    Returns
    -------
    StudyResult
    """
    return run_pipelines([prepared], [checkpoints], workers=workers)[0]
