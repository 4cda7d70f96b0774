"""From a validated study file to models, priors and observations, checking all that needs the data.

Everything that can fail on bad input fails here, before any output exists:
unreadable records, wrong columns, non-finite samples, rejected hits, a band
without points, priors that leave out a parameter or have no valid point, an
unstable start.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..configurations import CONFIGURATION_A_PI
from ..errors import HsiloopError
from ..inference.prior import JointPrior
from ..inference.tables import PriorSpec, distribution_from_spec, thesis_priors
from ..measurements import FRF, Observation, Record, estimate_frf, thesis_conditions
from ..models import PD, PI, PID, SDOF, ClosedLoop, Mass, Occupant, PolesZeros, SDOFBody, TwoDOFBody
from .config import FRFSpec, ModelSpec, PriorSource, RecordSpec, Study

__all__ = ["Condition", "PreparedModel", "PreparedStudy", "build_occupant", "prepare", "read_record"]

logger = logging.getLogger(__name__)

_OCCUPANTS: dict[str, type[Occupant]] = {"PD": PD, "PI": PI, "PID": PID, "Mass": Mass, "SDOFBody": SDOFBody,
                                         "TwoDOFBody": TwoDOFBody}


@dataclass(frozen=True)
class Condition:
    """One test condition: its three records, their FRFs and the observations D1, D2, D3."""

    name: str
    records: tuple[Record, ...]
    frfs: tuple[FRF, ...]
    observations: tuple[Observation, ...]
    settings: FRFSpec


@dataclass(frozen=True)
class PreparedModel:
    """A candidate occupant model, ready to calibrate."""

    spec: ModelSpec
    model: ClosedLoop
    occupant_prior: PriorSpec


@dataclass(frozen=True)
class PreparedStudy:
    """A study whose inputs have all been checked."""

    study: Study
    structure: ClosedLoop
    structure_prior: PriorSpec
    conditions: dict[str, Condition]
    models: dict[str, PreparedModel]


def build_occupant(kind: str, values: dict | None = None) -> Occupant:
    """An occupant model by its study-file name (PD, PI, PID, Mass, SDOFBody, TwoDOFBody)."""
    if kind not in _OCCUPANTS:
        raise HsiloopError(f"unknown occupant model {kind!r}; expected one of {', '.join(_OCCUPANTS)}")
    cls = _OCCUPANTS[kind]
    if values:
        names = [p.name for p in cls().parameters]
        unknown = [k for k in values if k not in names]
        if unknown:
            raise HsiloopError(f"{kind} has no parameter {unknown[0]!r}; its parameters are {', '.join(names)}")
    return cls(**(values or {}))


def read_record(spec: RecordSpec) -> Record:
    """Read one record file as the study describes it."""
    from ..measurements import read_delimited
    from ..measurements.tdms import read_tdms
    from ..measurements.uff import read_uff58

    where = f"{spec.path} (condition '{spec.condition}', {spec.role})"
    if not spec.path.exists():
        raise HsiloopError(f"{where}: file not found")
    o = spec.options
    try:
        if spec.format == "delimited":
            delimiter = o.get("delimiter", "," if spec.path.suffix.lower() == ".csv" else None)
            skip = o.get("skip_rows", 1 if spec.path.suffix.lower() == ".csv" else 0)
            record = read_delimited(spec.path, force_column=o["force_column"], response_columns=o["response_columns"],
                                    sampling_rate_hz=o.get("sampling_rate_hz"), time_column=o.get("time_column"),
                                    delimiter=delimiter, skip_rows=skip)
        elif spec.format == "tdms":
            record = read_tdms(spec.path, force_channel=o["force_channel"], response_channels=o["response_channels"],
                               group=o.get("group"), sampling_rate_hz=o.get("sampling_rate_hz"))
        else:
            record = read_uff58(spec.path, force_set=o.get("force_set"), response_sets=o.get("response_sets"))
    except HsiloopError as exc:
        message = str(exc)
        raise HsiloopError(message if str(spec.path) in message else f"{where}: {message}") from None
    if not (np.all(np.isfinite(record.force)) and np.all(np.isfinite(record.responses))):
        raise HsiloopError(f"{where}: the record holds non-finite samples (NaN or inf)")
    return record


def _virtual_lab(study: Study) -> dict[str, list[Record]]:
    lab = study.data.virtual_lab
    if lab["configuration"] == "A":
        occupant = lab.get("occupant")
        occ = "default" if occupant is None else build_occupant(occupant["model"], {k: v for k, v in occupant.items() if k != "model"})
        return thesis_conditions("A", lab["seed"], occupant=occ)
    return thesis_conditions("B", lab["seed"])


def _observation(frf: FRF, settings: FRFSpec, where: str) -> Observation:
    selection = settings.selection
    try:
        if selection["method"] == "peak":
            band = selection.get("band_rad_s")
            return frf.select_peak(selection["n_points"], band_rad_s=tuple(band) if band else None)
        return frf.select_band(selection["omega_min_rad_s"], selection["omega_max_rad_s"], min_points=2)
    except HsiloopError as exc:
        raise HsiloopError(f"{where}: frf.selection: {exc}") from None


def _conditions(study: Study) -> dict[str, Condition]:
    wanted = study.conditions()
    if study.data.virtual_lab is not None:
        simulated = _virtual_lab(study)
        missing = [c for c in wanted if c not in simulated]
        if missing:
            raise HsiloopError(f"{study.source}: virtual lab configuration {study.data.virtual_lab['configuration']} has no "
                               f"condition '{missing[0]}'; it has {', '.join(simulated)}")
        records = {c: simulated[c] for c in wanted}
    else:
        records = {}
        for c in wanted:
            specs = sorted((r for r in study.data.records if r.condition == c), key=lambda r: r.role)
            records[c] = [read_record(r) for r in specs]
    out = {}
    for c, recs in records.items():
        settings = study.frf.for_condition(c)
        frfs, observations = [], []
        for role, record in zip(("D1", "D2", "D3"), recs):
            where = f"{study.source}: condition '{c}', {role} ({record.source})"
            try:
                frf = estimate_frf([record], channel=settings.channel, exponential_tau_s=settings.exponential_tau_s,
                                   force_window_s=settings.force_window_s, pretrigger_s=settings.pretrigger_s,
                                   resample_to_hz=settings.resample_to_hz)
            except HsiloopError as exc:
                raise HsiloopError(f"{where}: {exc}") from None
            frfs.append(frf)
            observations.append(_observation(frf, settings, where))
        out[c] = Condition(c, tuple(recs), tuple(frfs), tuple(observations), settings)
    return out


def prior_spec(source: PriorSource, prefix: str, parameters: tuple[str, ...]) -> PriorSpec:
    """The PriorSpec of one component: a thesis table (its entries for ``parameters``) and inline overrides."""
    spec = PriorSpec(description=source.table or "study file")
    if source.table is not None:
        table_params = [p for p in parameters if p in _table_parameters(source.table)]
        spec = thesis_priors(source.table, prefix, table_params)
    for key, entry in source.entries.items():
        if key not in parameters:
            raise HsiloopError(f"{source.where}.{key}: not a parameter of this model; its parameters are {', '.join(parameters)}")
        spec.blocks[f"{prefix}.{key}"] = distribution_from_spec(entry, f"{source.where}.{key}")
    missing = [p for p in parameters if f"{prefix}.{p}" not in spec.blocks]
    if missing:
        raise HsiloopError(f"{source.where}: no prior for {', '.join(missing)}"
                           + (f" (table {source.table} has none)" if source.table else ""))
    return spec


def _table_parameters(table: str) -> set[str]:
    from ..inference.tables import _tables

    return {k for k in _tables()[table] if k not in ("description", "derived", "constraints", "sigma")}


def _check_start(model: ClosedLoop, prior: PriorSpec, theta: np.ndarray, where: str) -> None:
    joint = JointPrior(model.parameter_names, prior.blocks, prior.derived, prior.constraints, model)
    names = model.parameter_names
    if not model.in_domain(theta[None, :])[0]:
        raise HsiloopError(f"{where}: the start {dict(zip(names, theta.tolist()))} is outside the model's domain")
    if not model.is_stable(theta)[()]:
        raise HsiloopError(f"{where}: the start is unstable (Routh-Hurwitz); choose values for which the occupied structure is stable")
    if not np.isfinite(joint.log_density(theta[None, :])[0]):
        raise HsiloopError(f"{where}: the start has zero prior density (outside a prior's support or a constraint)")


def _check_prior(prior: PriorSpec, names: tuple[str, ...], where: str) -> None:
    joint = JointPrior(names, prior.blocks, prior.derived, prior.constraints)
    if not prior.derived and not prior.constraints:
        return
    rng = np.random.default_rng(0)
    for _ in range(10):  # a thin constraint may need many draws (Table 4.8's admits about half)
        if np.any(np.isfinite(joint.log_density(joint.sample_blocks(rng, 10_000)))):
            return
    raise HsiloopError(f"{where}: none of 100,000 draws from the priors satisfies their derived priors and "
                       "constraints; the priors contradict each other")


def prepare(study: Study) -> PreparedStudy:
    """Build and check everything the pipeline needs, or raise the project's error."""
    conditions = _conditions(study)
    s = study.structure
    structure = SDOF() if s.kind == "SDOF" else PolesZeros(s.options["n_poles"], s.options["n_zeros"])
    empty = ClosedLoop(structure)
    names = tuple(p.name for p in structure.parameters)
    structure_prior = prior_spec(s.priors, "structure", names)
    _check_prior(structure_prior, empty.parameter_names, s.priors.where)
    if s.start is not None:
        unknown = [k for k in s.start if k not in names]
        if unknown or len(s.start) != len(names):
            raise HsiloopError(f"{study.source}: structure.start: expected values for {', '.join(names)}, received {', '.join(s.start)}")
        _check_start(empty, structure_prior, np.array([s.start[n] for n in names]), f"{study.source}: structure.start")
    structure_means = structure_prior.means(empty.parameter_names)
    models = {}
    for m in study.models:
        occupant = build_occupant(m.occupant)
        loop = ClosedLoop(structure, {m.occupant_name: occupant})
        occ_names = tuple(p.name for p in occupant.parameters)
        occ_prior = prior_spec(m.priors, m.occupant_name, occ_names)
        _check_prior(occ_prior, tuple(f"{m.occupant_name}.{n}" for n in occ_names), m.priors.where)
        if m.start is not None:
            unknown = [k for k in m.start if k not in occ_names]
            if unknown or len(m.start) != len(occ_names):
                raise HsiloopError(f"{study.source}: models.{m.name}.start: expected values for {', '.join(occ_names)}, "
                                   f"received {', '.join(m.start)}")
            theta = np.concatenate([structure_means, [m.start[n] for n in occ_names]])
            _check_start(loop, structure_prior.merged(occ_prior), theta, f"{study.source}: models.{m.name}.start")
        models[m.name] = PreparedModel(m, loop, occ_prior)
    return PreparedStudy(study, empty, structure_prior, conditions, models)


#: The thesis' PI occupant of configuration A, as the virtual lab's default.
DEFAULT_OCCUPANT_A = {"model": "PI", **CONFIGURATION_A_PI}
__all__.append("DEFAULT_OCCUPANT_A")
