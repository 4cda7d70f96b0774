"""The study file: one TOML file describing data, models, priors and settings of a study.

See ``examples/configuration_a.toml`` for every key with a comment. Loading
validates everything it can without the data: unknown keys (with the closest
valid key), types, ranges, choices, distributions. :func:`~hsiloop.study.prepare`
then checks what needs the data (files, columns, bands, starts).

Each section's settings are declared once, as annotated fields of a frozen
dataclass (:mod:`hsiloop.settings`): ``[structure]`` (:class:`StructureModel`,
:class:`~hsiloop.identification.Inventory`), ``[models.*]`` (:class:`ModelSpec`),
``[people.*]``, ``[groups.*]``, ``[outputs]``, ``[data.virtual_lab]`` and its
``test`` and ``hits``, each record format's options (:data:`RECORD_OPTIONS`),
``[sampler]``, ``[evidence]``, ``[crowd]`` and ``[[serviceability]]``. Their
validation, defaults and the settings page of the API reference follow from the
declarations; relations between settings are each class's ``relation_error``;
references between sections (a group's members, a crowd's model) are checked
here. Three things stay hand-written, because their keys are not fixed: a
``priors`` table (its keys are the model's parameters and its values a small
language of distributions, tables and files, checked against the distribution
classes), a ``start`` table (the model's parameter names) and the virtual lab's
``occupant`` (the chosen model's parameters).
"""

from __future__ import annotations

import hashlib
import json
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, Literal, cast, get_args

import numpy as np
from pydantic import Field

from ..errors import HsiloopError, shown
from ..evidence.estimate import EVIDENCE_METHODS, EvidenceMethod, Normalisation
from ..evidence.sensitivity import Scope
from ..identification import Inventory
from ..inference.likelihood import ErrorForm
from ..inference.tables import derived_prior, distribution_from_spec, thesis_table_names
from ..inference.update import UpdateSettings
from ..io.files import MAX_TEXT_BYTES, regular_file
from ..measurements.virtual_lab import ImpactTest
from ..models.occupants import OCCUPANT_MODELS
from ..settings import check_settings, settings_model, validate_settings
from .schema import LineIndex, Where, check_distinct_file_names

__all__ = [
    "LOAD_KINDS",
    "OCCUPANT_KINDS",
    "SAMPLER_KEYS",
    "STRUCTURE_KINDS",
    "TEST_KEYS",
    "CrowdSpec",
    "DataSpec",
    "EvidenceSpec",
    "FRFSpec",
    "GroupSpec",
    "ModelSpec",
    "PersonSpec",
    "PriorSource",
    "RecordSpec",
    "ServiceabilitySpec",
    "StructureSpec",
    "Study",
    "load_study",
    "parse_study",
]

StructureKind = Literal["SDOF", "PolesZeros"]
STRUCTURE_KINDS: tuple[str, ...] = get_args(StructureKind)
OCCUPANT_KINDS: tuple[str, ...] = tuple(OCCUPANT_MODELS)
#: Occupant models with a body mass that a measured mass informs.
MASS_OCCUPANTS = ("Mass", "SDOFBody", "TwoDOFBody")
ROLES = ("D1", "D2", "D3")
FORMATS = ("delimited", "tdms", "uff58")  # RECORD_OPTIONS declares each one's options
ERRORS: tuple[str, ...] = get_args(ErrorForm)
METHODS = EVIDENCE_METHODS
Realism = Literal["thesis", "measured-like"]
#: Virtual-lab realism presets: the thesis' clean tests, or measured records' scatter, delay, cleaning.
REALISM: tuple[str, ...] = get_args(Realism)
#: The settings of a simulated impact test a study may override (declared, with their types and bounds, by
#: hsiloop.measurements.ImpactTest); the acquisition chain's (rates, oversampling, faults) stay the thesis'.
TEST_KEYS = (
    "force_noise_n",
    "response_noise",
    "gain_scatter",
    "frequency_drift",
    "damping_drift",
    "delay_s",
    "zero_before_impact_s",
    "cutoff_s",
    "duration_s",
    "pretrigger_s",
    "peak_force_n",
    "pulse_duration_s",
)
#: The [sampler] keys: every UpdateSettings field (declared there, with its type, bounds and default) but
#: ``progress``, which the command line sets.
SAMPLER_KEYS = tuple(name for name in settings_model(UpdateSettings).model_fields if name != "progress")


@dataclass(frozen=True)
class RecordSpec:
    """One record file and what it is: its condition, its role, how to read it.

    Parameters
    ----------
    condition : str
        The condition the hit belongs to ("empty", a person, a pair).
    role : {"D1", "D2", "D3"}
        Fit, calibration or check.
    path : pathlib.Path
        The file, resolved against the study file's folder.
    format : str
        The reader (``delimited``, ``tdms``, ``uff``, ``csv``).
    options : dict
        The reader's options (columns, channels, rate).
    """

    condition: str
    role: str
    path: Path
    format: str
    options: dict


_Index = Annotated[int, Field(ge=0)]
_Rate = Annotated[float, Field(gt=0)]


@dataclass(frozen=True)
class DelimitedOptions:
    """How to read a delimited text record (``format = "delimited"``, CSV and the like).

    Parameters
    ----------
    force_column : int
        The force's column (0-based).
    response_columns : tuple of int
        The responses' columns (0-based).
    time_column : int, optional
        A time column (0-based); give it or ``sampling_rate_hz``.
    sampling_rate_hz : float, optional
        The sampling rate [Hz]; give it or ``time_column``.
    delimiter : str, optional
        One to three characters (default: ``,`` for ``.csv``, whitespace otherwise).
    skip_rows : int, optional
        Header lines to skip (default: one for ``.csv``, none otherwise).
    """

    force_column: _Index
    response_columns: Annotated[tuple[_Index, ...], Field(min_length=1)]
    time_column: _Index | None = None
    sampling_rate_hz: _Rate | None = None
    delimiter: Annotated[str, Field(min_length=1, max_length=3)] | None = None
    skip_rows: _Index | None = None

    @classmethod
    def relation_error(cls, values: Mapping[str, Any]) -> tuple[str, str] | None:
        """The first relation between the options that ``values`` break, or None.

        Parameters
        ----------
        values : mapping
            The options by name (each valid on its own).

        Returns
        -------
        (str, str) or None
            The option to change and what is wrong with it.
        """
        if (values.get("time_column") is None) == (values.get("sampling_rate_hz") is None):
            return "time_column", "a delimited record needs exactly one of 'time_column' and 'sampling_rate_hz'"
        return None


@dataclass(frozen=True)
class TdmsOptions:
    """How to read a TDMS record (``format = "tdms"``).

    Parameters
    ----------
    force_channel : str
        The force's channel.
    response_channels : tuple of str
        The responses' channels.
    group : str, optional
        The channels' group (default: the file's only group).
    sampling_rate_hz : float, optional
        The sampling rate [Hz] (default: the channels' ``wf_increment``).
    """

    force_channel: str
    response_channels: Annotated[tuple[str, ...], Field(min_length=1)]
    group: str | None = None
    sampling_rate_hz: _Rate | None = None


@dataclass(frozen=True)
class Uff58Options:
    """How to read a universal file of type-58 function records (``format = "uff58"``).

    Parameters
    ----------
    force_set : int, optional
        The force's set (0-based; default: the first).
    response_sets : tuple of int, optional
        The responses' sets (default: the others).
    """

    force_set: _Index | None = None
    response_sets: Annotated[tuple[_Index, ...], Field(min_length=1)] | None = None


@dataclass(frozen=True)
class VirtualLabSpec:
    """The virtual laboratory's settings (``[data.virtual_lab]``; its ``test``, ``hits`` and ``occupant`` apart).

    Parameters
    ----------
    configuration : {"A", "B"}
        The thesis' configuration simulated.
    seed : int
        The records' randomness.
    realism : {"thesis", "measured-like"}
        The thesis' clean hits, or the measured-like preset (scatter between hits, delay, cleaned zeros,
        cut records; ``test`` overrides any of it).
    """

    configuration: Literal["A", "B"]
    seed: Annotated[int, Field(ge=0)]
    realism: Realism = "thesis"


#: Most hits of one condition in the virtual lab.
MAX_LAB_HITS = 50


@dataclass(frozen=True)
class VirtualLabHits:
    """Hits per role of each condition in the virtual laboratory (``[data.virtual_lab.hits]``).

    Parameters
    ----------
    D1 : int
        Hits for the preliminary fit.
    D2 : int
        Hits for the calibration.
    D3 : int
        Hits held out for the predictive check.
    """

    D1: Annotated[int, Field(ge=1, le=MAX_LAB_HITS)] = 1
    D2: Annotated[int, Field(ge=1, le=MAX_LAB_HITS)] = 1
    D3: Annotated[int, Field(ge=1, le=MAX_LAB_HITS)] = 1

    @classmethod
    def relation_error(cls, values: Mapping[str, Any]) -> tuple[str, str] | None:
        """The first relation between the counts that ``values`` break, or None.

        Parameters
        ----------
        values : mapping
            The counts by role (each valid on its own).

        Returns
        -------
        (str, str) or None
            The count to change and what is wrong with it.
        """
        total = sum(values.get(role, 1) for role in ROLES)
        if total > MAX_LAB_HITS:
            return "D1", f"at most {MAX_LAB_HITS} hits per condition, received {total}"
        return None


#: Each record format's options, declared once (the study file's ``[[data.records]]`` keys beside
#: condition, role, path and format).
RECORD_OPTIONS: dict[str, type] = {"delimited": DelimitedOptions, "tdms": TdmsOptions, "uff58": Uff58Options}


@dataclass(frozen=True)
class DataSpec:
    """Either a virtual-lab configuration or a list of record files.

    Parameters
    ----------
    virtual_lab : dict, optional
        ``[data.virtual_lab]``: configuration, seed, occupant, realism, test, hits.
    records : tuple of RecordSpec
        ``[[data.records]]``: the files.
    """

    virtual_lab: dict | None = None
    records: tuple[RecordSpec, ...] = ()


@dataclass(frozen=True)
class FRFSpec:
    """How each condition's records become observations (windows, resampling, point selection).

    Parameters
    ----------
    exponential_tau_s, force_window_s : float, optional
        The windows (see :func:`~hsiloop.measurements.estimate_frf`).
    pretrigger_s : float
        How far before the trigger the windows start [s].
    resample_to_hz : float, optional
        Analyse at this rate.
    channel : int or str
        The response channel.
    selection : dict
        How the fitted points are chosen (``method``, ``n_points``, band).
    overrides : dict
        Per condition, settings that differ.
    """

    exponential_tau_s: float | None = None
    force_window_s: float | None = None
    pretrigger_s: float = 0.1
    resample_to_hz: float | None = None
    channel: int | str = 0
    selection: dict = field(default_factory=lambda: {"method": "peak", "n_points": 25})
    overrides: dict = field(default_factory=dict)

    def for_condition(self, condition: str) -> FRFSpec:
        """The settings of one condition, its overrides applied."""
        extra = self.overrides.get(condition, {})
        values = {
            k: getattr(self, k)
            for k in ("exponential_tau_s", "force_window_s", "pretrigger_s", "resample_to_hz", "channel", "selection")
        }
        values.update(extra)
        return FRFSpec(**values)


@dataclass(frozen=True)
class PriorSource:
    """A prior table and/or inline distribution specs (inline entries override the table's).

    ``derived`` and ``constraints`` replace or add the table's derived priors
    and constraints by name (a spec), or remove them (None). ``file``: the
    entries came from a priors file (``hsiloop priors``), inline entries over
    them. ``from_records``: the structure's priors are derived from its
    records when the study is prepared (thesis chapter 3.3), inline entries
    over them.

    Parameters
    ----------
    table : str or None
        A shipped prior table's name.
    entries : dict
        Inline distribution specs by parameter.
    where : str
        The study file's position of the priors, for messages.
    derived, constraints : dict
        Replacements (a spec) or removals (None) by name.
    file : str, optional
        A priors file's path.
    from_records : bool
        Derive the structure's priors from its records.
    """

    table: str | None
    entries: dict
    where: str
    derived: dict = field(default_factory=dict)
    constraints: dict = field(default_factory=dict)
    file: str | None = None
    from_records: bool = False


#: Most pole or zero pairs a PolesZeros structure may have.
MAX_PAIRS = 20
_Pairs = Annotated[int, Field(ge=0, le=MAX_PAIRS)]


@dataclass(frozen=True)
class StructureModel:
    """The structure's model and condition (``[structure]``; its ``priors``, ``start`` and ``inventory`` apart).

    Parameters
    ----------
    model : {"SDOF", "PolesZeros"}
        The structure model: eq. 2.9's single mode, or poles and zeros (configuration B, eq. 3.1).
    n_poles : int, optional
        A PolesZeros structure's pole pairs (default 2).
    n_zeros : int, optional
        A PolesZeros structure's zero pairs (default 1).
    condition : str
        The empty structure's condition.
    """

    model: StructureKind
    n_poles: _Pairs | None = None
    n_zeros: _Pairs | None = None
    condition: str = "empty"

    @classmethod
    def relation_error(cls, values: Mapping[str, Any]) -> tuple[str, str] | None:
        """The first relation between the structure's settings that ``values`` break, or None.

        Parameters
        ----------
        values : mapping
            The settings by name (each valid on its own).

        Returns
        -------
        (str, str) or None
            The setting to change and what is wrong with it.
        """
        if values["model"] != "PolesZeros":
            for key in ("n_poles", "n_zeros"):
                if values.get(key) is not None:
                    return key, "only the PolesZeros structure has this option"
            return None
        n_poles, n_zeros = values.get("n_poles") or 2, values.get("n_zeros")
        n_zeros = 1 if n_zeros is None else n_zeros
        if n_poles < 1:
            return "n_poles", f"expected an integer >= 1, received {n_poles}"
        if n_zeros > n_poles:
            return "n_zeros", f"an accelerance needs n_zeros <= n_poles, received {n_zeros} > {n_poles}"
        return None


@dataclass(frozen=True)
class StructureSpec:
    """The structure model, its condition, its priors and (for priors from the records) its inventory.

    Parameters
    ----------
    kind : {"SDOF", "PolesZeros"}
        The structure model.
    options : dict
        The model's options (``n_poles``, ``n_zeros``).
    condition : str
        The empty structure's condition.
    priors : PriorSource
        Its priors.
    start : dict, optional
        Where its preliminary fit starts, by parameter.
    inventory : Inventory, optional
        The structure's masses, for priors from the records.
    """

    kind: str
    options: dict
    condition: str
    priors: PriorSource
    start: dict | None
    inventory: Inventory | None = None


#: A person's mass [kg], as the study file may give it.
_PersonMass = Annotated[float, Field(ge=10, le=300)]


@dataclass(frozen=True, kw_only=True)
class ModelSpec:
    """One candidate occupant model on one occupied condition.

    ``occupant_mass_kg``: the person's measured mass, for the body models'
    mass prior (Normal(mass, 1 kg) on m, or on m1 + m2).

    Parameters
    ----------
    name : str
        The candidate's name in the study.
    occupant : str
        Its occupant model (``PI``, ``SDOFBody``, ...).
    occupant_name : str
        The occupant's name in the closed loop (a person's name: no ".", not "structure" or "sigma").
    condition : str
        The occupied condition it is calibrated on.
    priors : PriorSource
        The occupant's priors.
    start : dict, optional
        Where the occupant's preliminary fit starts.
    occupant_mass_kg : float, optional
        The person's measured mass (above).
    """

    name: str
    occupant: str
    occupant_name: str = "occupant1"
    condition: str
    priors: PriorSource
    start: dict[str, float] | None = None
    occupant_mass_kg: _PersonMass | None = None

    def __post_init__(self) -> None:
        check_settings(self)

    @classmethod
    def relation_error(cls, values: Mapping[str, Any]) -> tuple[str, str] | None:
        """The first relation between the candidate's settings that ``values`` break, or None.

        Parameters
        ----------
        values : mapping
            The candidate's settings by name (each valid on its own).

        Returns
        -------
        (str, str) or None
            The setting to change and what is wrong with it.
        """
        occupant = values["occupant"]
        if occupant not in OCCUPANT_KINDS:
            return "occupant", f"expected one of {', '.join(map(repr, OCCUPANT_KINDS))}, received {occupant!r}"
        name = values.get("occupant_name", "occupant1")
        if "." in name or name in ("structure", "sigma", ""):
            return "occupant_name", f"expected a plain name such as 'P1', received {values['occupant_name']!r}"
        if values.get("occupant_mass_kg") is not None and occupant not in MASS_OCCUPANTS:
            return (
                "occupant_mass_kg",
                f"applies to the body models ({', '.join(MASS_OCCUPANTS)}), not to a {occupant} controller",
            )
        return None


@dataclass(frozen=True)
class PersonSpec:
    """A person tested (Table 4.14): measured mass and height.

    ``mass_kg`` maps a condition to the mass measured on that day; the key
    ``"*"`` holds the mass for every other condition.

    Parameters
    ----------
    name : str
        The person (a condition's name).
    mass_kg : dict
        Mass by condition (above).
    height_m : float, optional
        Height [m] (reported only).
    """

    name: str
    mass_kg: dict[str, _PersonMass] = field(default_factory=dict)
    height_m: Annotated[float, Field(ge=0.5, le=2.5)] | None = None

    def __post_init__(self) -> None:
        check_settings(self)

    def mass_on(self, condition: str) -> float | None:
        """The person's mass for a condition [kg], or None if none was given."""
        return self.mass_kg.get(condition, self.mass_kg.get("*"))


CrowdReference = Literal["istructe_passive", "istructe_active"]
#: The reference spectators a crowd may be made of (hsiloop.crowds).
CROWD_REFERENCES: tuple[str, ...] = get_args(CrowdReference)
#: Most people a crowd may hold (memory: the occupants' H(s) in blocks of 256 frequencies).
MAX_CROWD = 100_000
#: Most modes of a crowd's modal structure.
MAX_CROWD_MODES = 200
_Positive = Annotated[float, Field(gt=0)]
_Modes = Annotated[tuple[_Positive, ...], Field(min_length=1, max_length=MAX_CROWD_MODES)]


@dataclass(frozen=True)
class CrowdFRFRequest:
    """The FRF a crowd's prediction includes (``[crowd.frf]``).

    Parameters
    ----------
    output : str
        The response point (a point of ``shapes``).
    input : str
        The excitation point.
    frequency_hz : tuple of float
        The band [low, high] in Hz.
    n_points : int
        Frequencies over the band.
    """

    output: str
    input: str
    frequency_hz: Annotated[tuple[_Positive, ...], Field(min_length=2, max_length=2)]
    n_points: Annotated[int, Field(ge=2, le=100_000)] = 400

    def __post_init__(self) -> None:
        check_settings(self)

    @classmethod
    def relation_error(cls, values: Mapping[str, Any]) -> tuple[str, str] | None:
        """The first relation between the request's settings that ``values`` break, or None.

        Parameters
        ----------
        values : mapping
            The request's settings by name (each valid on its own).

        Returns
        -------
        (str, str) or None
            The setting to change and what is wrong with it.
        """
        band = values["frequency_hz"]
        if not band[0] < band[1]:
            return "frequency_hz", f"expected [low, high] in Hz, received {list(band)}"
        return None


@dataclass(frozen=True)
class CrowdSpec:
    """A crowd on a modal structure, predicted from the study's calibrated people (``[crowd]``).

    Exactly one of ``model`` (a calibrated candidate: one posterior draw per
    crowd, shared by its people), ``population`` (three or more calibrated
    candidates of one occupant kind: a population fitted to them, each crowd
    drawn from it) and ``reference`` (an IStructE spectator with
    ``mass_kg``) says who the people are.

    Parameters
    ----------
    natural_frequency_hz : tuple of float
        The structure's natural frequencies [Hz], one per mode.
    damping_ratio : tuple of float
        Its modes' damping ratios.
    modal_mass_kg : tuple of float
        Its modal masses [kg] (of the shapes as given).
    shapes : dict of str to tuple of float
        Mode-shape values by point, one per mode (e.g. ``{ midspan = [1.0, 0.0] }``).
    positions : dict of str to int
        People per point at scale 1 (points of ``shapes``).
    model : str, optional
        A calibrated candidate.
    population : tuple of str
        Three or more calibrated candidates of one occupant kind, for a population.
    reference : {"istructe_passive", "istructe_active"}, optional
        An IStructE spectator.
    mass_kg : float
        The reference spectator's mass [kg].
    scale : tuple of float
        Crowd sizes, as multiples of ``positions``.
    n_draws : int
        Crowds drawn per size (one for a reference crowd).
    frf : CrowdFRFRequest, optional
        The FRF wanted (``[crowd.frf]``: ``output``, ``input``, ``frequency_hz`` and ``n_points``).
    """

    natural_frequency_hz: _Modes
    damping_ratio: Annotated[tuple[Annotated[float, Field(ge=0)], ...], Field(min_length=1)]
    modal_mass_kg: _Modes
    shapes: Annotated[dict[str, Annotated[tuple[float, ...], Field(min_length=1)]], Field(min_length=1)]
    positions: Annotated[dict[str, Annotated[int, Field(ge=1)]], Field(min_length=1)]
    model: str | None = None
    population: tuple[str, ...] = ()
    reference: CrowdReference | None = None
    mass_kg: _Positive = 75.0
    scale: Annotated[tuple[_Positive, ...], Field(min_length=1)] = (1.0,)
    n_draws: Annotated[int, Field(ge=1, le=100_000)] = 200
    frf: CrowdFRFRequest | None = None

    def __post_init__(self) -> None:
        check_settings(self)

    @classmethod
    def relation_error(cls, values: Mapping[str, Any]) -> tuple[str, str] | None:
        """The first relation between the crowd's settings that ``values`` break, or None.

        Parameters
        ----------
        values : mapping
            The crowd's settings by name (each valid on its own).

        Returns
        -------
        (str, str) or None
            The setting to change (a key path below ``[crowd]``) and what is wrong with it.
        """
        n = [len(values[k]) for k in ("natural_frequency_hz", "damping_ratio", "modal_mass_kg")]
        if len(set(n)) != 1:
            return (
                "natural_frequency_hz",
                (
                    "natural_frequency_hz, damping_ratio and modal_mass_kg need one value per mode, "
                    f"received {n[0]}, {n[1]}, {n[2]}"
                ),
            )
        for point, shape in values["shapes"].items():
            if len(shape) != n[0]:
                return f"shapes.{point}", f"expected {n[0]} shape values, one per mode, received {len(shape)}"
        for point in values["positions"]:
            if point not in values["shapes"]:
                return (
                    f"positions.{point}",
                    f"expected a point of shapes ({', '.join(values['shapes'])}), received {point!r}",
                )
        frf = values.get("frf")
        if frf is not None:
            for key in ("output", "input"):
                if getattr(frf, key) not in values["shapes"]:
                    return (
                        f"frf.{key}",
                        f"expected a point of shapes ({', '.join(values['shapes'])}), received {getattr(frf, key)!r}",
                    )
        who = [k for k in ("model", "population", "reference") if values.get(k)]
        if len(who) != 1:
            return (
                "model",
                (
                    "give exactly one of 'model' (a calibrated candidate), 'population' (three or more of them) "
                    f"and 'reference' ({', '.join(CROWD_REFERENCES)}), received {who or 'none'}"
                ),
            )
        people = max(values.get("scale", (1.0,))) * sum(values["positions"].values())
        if people > MAX_CROWD:
            return "positions", f"at most {MAX_CROWD:,} people in a crowd, received {people:,.0f}"
        return None


LoadKind = Literal["harmonic", "transient"]
#: The load kinds of ``[[serviceability]]``.
LOAD_KINDS: tuple[str, ...] = get_args(LoadKind)


@dataclass(frozen=True)
class ServiceabilitySpec:
    """One load case of ``[[serviceability]]``: a load on the calibrated occupied structures, against a limit.

    Parameters
    ----------
    name : str
        The load case ("walking at resonance").
    models : tuple of str
        The calibrated candidates whose occupied structure is checked.
    limit_m_s2 : float, optional
        The limit of an acceleration ``measure`` [m/s^2; m/s^1.75 for the VDV]: the applicable guide's,
        which the user states and cites in ``source``.
    limit_response_factor : float, optional
        The limit of the response factor (``measure = "response_factor"``), dimensionless: another guide's
        multiplying factor.
    floor_use : {"hospital", "residential", "office", "workshop"}, optional
        For the response factor, the floor's use: its multiplying factor is the limit
        (:data:`hsiloop.serviceability.RESPONSE_FACTOR_LIMITS`, cited in the report).
    load : {"harmonic", "transient"}
        A periodic force (``weight_n``, ``factors``, ``pacing_hz``) or a force time history
        (``force_file``).
    weight_n : float, optional
        A harmonic load's person weight G [N]: harmonic k's amplitude is ``factors[k] * G``.
    factors : tuple of float
        A harmonic load's dynamic load factors, one per harmonic (the guide's; cite it in ``source``).
    contact_ratio : float, optional
        Instead of ``factors``, a person jumping: the share of each period on the floor of a half-sine
        pulse train (:meth:`~hsiloop.serviceability.HarmonicLoad.jumping`), whose harmonics follow.
    n_harmonics : int
        The jumping load's harmonics kept.
    phases_rad : tuple of float
        Their phases [rad] (empty: all zero).
    pacing_hz : tuple of float
        A harmonic load's pacing frequency [Hz], or [low, high]: each draw's worst pacing in that range.
    n_pacing : int
        Pacing frequencies searched over [low, high].
    force_file : str, optional
        A transient load's force [N]: a CSV file of one column (force, at ``sampling_rate_hz``) or two
        (time [s], force [N], evenly spaced); a header line and ``#`` comments are skipped.
    sampling_rate_hz : float, optional
        The force file's rate (a one-column file needs it).
    measure : {"peak", "rms", "weighted_rms", "mtvv", "vdv", "response_factor"}
        What is checked: a harmonic load's peak, r.m.s. or weighted r.m.s. acceleration; a transient
        load's weighted peak, MTVV or VDV; either's response factor (the weighted r.m.s., a transient's
        MTVV, over the base curve's 0.005 m/s^2; a vertical weighting, Wb or Wk).
    weighting : {"Wb", "Wk", "Wd"}, optional
        ISO 2631-1 / BS 6841 weighting of a weighted measure (none: unweighted transient measures).
    risk : float
        The probability of exceeding the limit that still meets it.
    mass_kg : float, optional
        The occupant's mass for the mass-only comparison (default: the person's measured mass; with
        neither, the comparison is left out).
    n_draws : int
        Posterior draws used per model.
    source : str
        Where the load and the limit come from (a guide and its table), printed with the check.
    force_n : tuple of float
        A transient load's force samples [N], read from ``force_file`` (not a study-file key).
    """

    name: str
    models: Annotated[tuple[str, ...], Field(min_length=1)]
    limit_m_s2: _Positive | None = None
    limit_response_factor: _Positive | None = None
    floor_use: Literal["hospital", "residential", "office", "workshop"] | None = None
    load: LoadKind = "harmonic"
    weight_n: _Positive | None = None
    factors: tuple[Annotated[float, Field(ge=0)], ...] = ()
    contact_ratio: Annotated[float, Field(gt=0, le=1)] | None = None
    n_harmonics: Annotated[int, Field(ge=1, le=50)] = 3
    phases_rad: tuple[float, ...] = ()
    pacing_hz: Annotated[tuple[_Positive, ...], Field(max_length=2)] = ()
    n_pacing: Annotated[int, Field(ge=2, le=2001)] = 41
    force_file: str | None = None
    sampling_rate_hz: _Positive | None = None
    measure: Literal["peak", "rms", "weighted_rms", "mtvv", "vdv", "response_factor"] = "weighted_rms"
    weighting: Literal["Wb", "Wk", "Wd"] | None = "Wb"
    risk: Annotated[float, Field(gt=0, lt=1)] = 0.05
    mass_kg: _Positive | None = None
    n_draws: Annotated[int, Field(ge=1, le=100_000)] = 1000
    source: str = ""
    force_n: tuple[float, ...] = field(default=(), repr=False)

    def __post_init__(self) -> None:
        check_settings(self)

    @property
    def limit(self) -> float:
        """The limit of the measure: ``limit_m_s2``, ``limit_response_factor`` or the floor use's factor."""
        if self.floor_use is not None:
            from ..serviceability.limits import response_factor_limit

            return response_factor_limit(self.floor_use)
        value = self.limit_response_factor if self.measure == "response_factor" else self.limit_m_s2
        assert value is not None  # the relations above require it
        return float(value)

    @property
    def cited_source(self) -> str:
        """``source``, with the shipped models' own: the jumping load's, the floor use's limit."""
        from ..serviceability.limits import RESPONSE_FACTOR_SOURCE
        from ..serviceability.loads import jumping_source

        parts = [self.source]
        if self.contact_ratio is not None:
            parts.append(jumping_source(self.contact_ratio))
        if self.floor_use is not None:
            parts.append(f"{self.floor_use}: {RESPONSE_FACTOR_SOURCE}")
        return "; ".join(s for s in parts if s)

    @classmethod
    def relation_error(cls, values: Mapping[str, Any]) -> tuple[str, str] | None:
        """The first relation between a load case's settings that ``values`` break, or None.

        Parameters
        ----------
        values : mapping
            The load case's settings by name (each valid on its own).

        Returns
        -------
        (str, str) or None
            The setting to change and what is wrong with it.
        """
        load = values.get("load", "harmonic")
        measure = values.get("measure", "weighted_rms")
        limits = [k for k in ("limit_m_s2", "limit_response_factor", "floor_use") if values.get(k) is not None]
        if measure == "response_factor":
            if "limit_m_s2" in limits:
                return (
                    "limit_m_s2",
                    "is an acceleration; a response factor's limit is limit_response_factor or floor_use",
                )
            if len(limits) != 1:
                return "floor_use", f"expected one of floor_use or limit_response_factor, received {len(limits)}"
            if values.get("weighting", "Wb") not in ("Wb", "Wk"):
                return (
                    "weighting",
                    f"expected a vertical weighting for the response factor, 'Wb' or 'Wk', received {values.get('weighting')!r}",
                )
        elif limits != ["limit_m_s2"]:
            other = next((k for k in limits if k != "limit_m_s2"), None)
            if other is not None:
                return other, f"is a response factor's limit; measure {measure!r} needs limit_m_s2"
            return "limit_m_s2", f"is needed by measure {measure!r}, received none"
        if load == "harmonic":
            if values.get("contact_ratio") is not None and values.get("factors"):
                return (
                    "contact_ratio",
                    "gives the jumping load's factors itself; give factors or contact_ratio, not both",
                )
            needed = (
                ("weight_n", "pacing_hz")
                if values.get("contact_ratio") is not None
                else ("weight_n", "factors", "pacing_hz")
            )
            for key in needed:
                if not values.get(key):
                    return (
                        key,
                        "is needed by a harmonic load (weight_n, factors or contact_ratio, pacing_hz), received none",
                    )
            pacing = values["pacing_hz"]
            if len(pacing) == 2 and not pacing[0] < pacing[1]:
                return "pacing_hz", f"expected one frequency or [low, high] with low < high, received {list(pacing)}"
            phases = values.get("phases_rad", ())
            if phases and values.get("contact_ratio") is not None:
                return "phases_rad", "follow from contact_ratio for a jumping load; give none"
            if phases and len(phases) != len(values["factors"]):
                return "phases_rad", f"expected one phase per factor ({len(values['factors'])}), received {len(phases)}"
            if measure not in ("peak", "rms", "weighted_rms", "response_factor"):
                return (
                    "measure",
                    f"expected one of 'peak', 'rms', 'weighted_rms', 'response_factor' for a harmonic load, received {measure!r}",
                )
            if measure == "weighted_rms" and values.get("weighting", "Wb") is None:
                return "weighting", "is needed by a weighted r.m.s., received none"
        else:
            if not values.get("force_file"):
                return "force_file", "is needed by a transient load, received none"
            if measure not in ("peak", "mtvv", "vdv", "response_factor"):
                return (
                    "measure",
                    f"expected one of 'peak', 'mtvv', 'vdv', 'response_factor' for a transient load, received {measure!r}",
                )
        return None


@dataclass(frozen=True)
class GroupSpec:
    """A group of people predicted from their individual models (eq. 4.2).

    Parameters
    ----------
    name : str
        The group's name.
    condition : str
        The condition its people stand on together.
    members : tuple of str
        The candidates (one per person) it is predicted from.
    """

    name: str
    condition: str
    members: Annotated[tuple[str, ...], Field(min_length=2)]

    def __post_init__(self) -> None:
        check_settings(self)


@dataclass(frozen=True)
class EvidenceSpec:
    """The evidence settings: which methods, which normalisation, the Vegas evaluations and the sensitivity factors.

    Parameters
    ----------
    methods : tuple of str
        ``vegas`` and/or ``tmcmc``.
    normalisation : {"thesis", "renormalised"}
        The reading reported first.
    neval, n_repeats : int
        Vegas' evaluations per iteration and frozen-grid iterations.
    tmcmc_runs, tmcmc_samples : int
        Transitional-MCMC runs and population.
    prior_sensitivity : tuple of float
        Scalings of the occupants' prior widths to test (none: no test).
    prior_sensitivity_scope : {"occupants", "controllers"}
        Scale every prior of the occupants (bodies, masses and derived priors too), or only Table 4.3's
        controller boxes (the sensitivity as it was before 2026-12-21).
    prior_sensitivity_tempered : bool
        Where a model's posterior draws cannot tell its scaled evidence, make new draws by transitional MCMC
        (:func:`hsiloop.evidence.width_changes`); false leaves it "cannot tell".
    """

    methods: Annotated[tuple[EvidenceMethod, ...], Field(min_length=1)] = EVIDENCE_METHODS  # type: ignore[assignment]
    normalisation: Normalisation = "thesis"
    # Upper bounds: memory and time grow with them.
    neval: Annotated[int, Field(ge=1000, le=10_000_000)] = 20_000
    n_repeats: Annotated[int, Field(ge=2, le=1000)] = 20
    tmcmc_runs: Annotated[int, Field(ge=2, le=1000)] = 5
    tmcmc_samples: Annotated[int, Field(ge=200, le=1_000_000)] = 2000
    prior_sensitivity: tuple[Annotated[float, Field(gt=0)], ...] = ()
    prior_sensitivity_scope: Scope = "occupants"
    prior_sensitivity_tempered: bool = True

    def __post_init__(self) -> None:
        check_settings(self)


@dataclass(frozen=True)
class Study:
    """A validated study file.

    Parameters
    ----------
    name, description : str
        The study's name and description.
    seed : int
        Every stage's seed derives from it.
    error : {"magnitude", "log_magnitude", "complex"}
        The likelihood's error form.
    data : DataSpec
        Where the records come from.
    frf : FRFSpec
        How records become observations.
    structure : StructureSpec
        The empty structure.
    models : tuple of ModelSpec
        The candidate occupant models.
    groups : tuple of GroupSpec
        Groups predicted from individual models.
    sampler : UpdateSettings
        The calibrations' settings.
    evidence : EvidenceSpec
        The evidence settings.
    source : str
        The study file's path, for messages.
    raw : dict
        The file's parsed content (for the fingerprint).
    people : dict
        ``[people]``: PersonSpec by name.
    outputs : dict
        ``[outputs]``: ``posterior_draws``.
    crowd : CrowdSpec, optional
        ``[crowd]``.
    serviceability : tuple of ServiceabilitySpec
        ``[[serviceability]]``: the load cases.
    """

    name: str
    description: str
    seed: int
    error: ErrorForm
    data: DataSpec
    frf: FRFSpec
    structure: StructureSpec
    models: tuple[ModelSpec, ...]
    groups: tuple[GroupSpec, ...]
    sampler: UpdateSettings
    evidence: EvidenceSpec
    source: str
    raw: dict
    people: dict = field(default_factory=dict)
    outputs: dict = field(default_factory=dict)
    crowd: CrowdSpec | None = None
    serviceability: tuple[ServiceabilitySpec, ...] = ()

    @property
    def fingerprint(self) -> str:
        """Hash of the file's content: a checkpoint of another study is never resumed."""
        return hashlib.sha256(json.dumps(self.raw, sort_keys=True, default=str).encode()).hexdigest()[:16]

    def conditions(self) -> list[str]:
        """Every condition the study uses, the structure's first."""
        names = [self.structure.condition, *(m.condition for m in self.models), *(g.condition for g in self.groups)]
        return list(dict.fromkeys(names))


def load_study(path: str | os.PathLike) -> Study:
    """Read and validate a study file.

    Parameters
    ----------
    path : str or os.PathLike
        The study file (TOML).

    Returns
    -------
    Study

    Raises
    ------
    HsiloopError
        Naming the file, the key path and the line of the first problem.
    """
    path = Path(path)
    regular_file(path, "study file", max_bytes=MAX_TEXT_BYTES)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark, as some editors write, is accepted
    except UnicodeDecodeError as exc:
        raise HsiloopError(
            f"{path}: the study file is not UTF-8 text (undecodable byte at position {exc.start})"
        ) from None
    except OSError as exc:
        raise HsiloopError(f"{path}: cannot read the study file ({exc.strerror})") from None
    return parse_study(text, str(path), base=path.parent)


def parse_study(text: str, source: str = "<study>", *, base: str | os.PathLike = ".") -> Study:
    """Validate the text of a study file; relative record paths are relative to ``base``.

    Parameters
    ----------
    text : str
        The study file's TOML.
    source : str
        Its name in messages.
    base : str or os.PathLike
        The folder relative record paths start from.

    Returns
    -------
    Study

    Raises
    ------
    HsiloopError
        Naming the source, the key path and the line of the first problem.
    """
    text = text.removeprefix("\ufeff")  # a byte-order mark
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise HsiloopError(f"{source}: not valid TOML: {exc}") from None
    top = Where(source, LineIndex(text))
    top.table(
        raw,
        (
            "study",
            "data",
            "frf",
            "structure",
            "models",
            "groups",
            "sampler",
            "evidence",
            "people",
            "outputs",
            "crowd",
            "serviceability",
        ),
        ("study", "data", "structure", "models"),
    )
    w = top / "study"
    study = w.table(raw["study"], ("name", "description", "seed", "error"), ("name", "seed"))
    name = (w / "name").string(study["name"])
    seed = (w / "seed").integer(study["seed"], minimum=0)
    error = cast(ErrorForm, (w / "error").string(study.get("error", "magnitude"), ERRORS))
    description = (w / "description").string(study["description"]) if "description" in study else ""
    data = _data(top / "data", raw["data"], Path(base))
    frf = _frf(top / "frf", raw.get("frf", {}))
    structure = _structure(top / "structure", raw["structure"], Path(base))
    people = _people(top / "people", raw.get("people", {}))
    models = _with_measured_masses(top / "people", _models(top / "models", raw["models"]), people)
    groups = _groups(top / "groups", raw.get("groups", {}), models)
    for kind, names, where in (
        ("study name", [name], w / "name"),
        ("model name", [m.name for m in models], top / "models"),
        ("group name", [g.name for g in groups], top / "groups"),
        ("condition", [structure.condition, *(m.condition for m in models)], top / "models"),
        ("person", list(people), top / "people"),
    ):
        for text in names:
            if len(text) > MAX_NAME_LENGTH or any(ord(ch) < 32 or ord(ch) == 127 for ch in text):
                raise where.error(
                    f"a {kind} must be at most {MAX_NAME_LENGTH} characters without control characters, "
                    f"received {text[:40]!r}{'...' if len(text) > 40 else ''} ({len(text)} characters)"
                )
    # Names become file names (posteriors, figures, checkpoints): two that would share one are refused.
    check_distinct_file_names(top / "models", "model", [m.name for m in models], reserved=("structure",))
    check_distinct_file_names(top / "groups", "group", [g.name for g in groups])
    sampler = _sampler(top / "sampler", raw.get("sampler", {}))
    evidence = _evidence(top / "evidence", raw.get("evidence", {}))
    conditions = [structure.condition, *(m.condition for m in models), *(g.condition for g in groups)]
    check_distinct_file_names(top / "data", "condition", list(dict.fromkeys(conditions)))
    if data.records:
        have = {r.condition for r in data.records}
        for c in conditions:
            if c not in have:
                raise (top / "data" / "records").error(
                    f"no records for condition '{c}'; conditions with records: {', '.join(sorted(have))}"
                )
        for c in have:
            roles = sorted(r.role for r in data.records if r.condition == c)
            if c in (structure.condition, *(m.condition for m in models)) and sorted(set(roles)) != list(ROLES):
                raise (top / "data" / "records").error(
                    f"condition '{c}' needs at least one record for each of D1, D2, D3 "
                    f"(several hits may share a role), received {roles}"
                )
    for key in frf.overrides:
        if key not in conditions:
            raise (top / "frf" / "overrides" / key).error(
                f"no such condition; conditions are {', '.join(dict.fromkeys(conditions))}"
            )
    if structure.condition in {m.condition for m in models}:
        raise (top / "structure" / "condition").error(
            "the structure's condition must be the empty one, not an occupied model's"
        )
    for person in people.values():
        for key in person.mass_kg:
            if key != "*" and key not in conditions:
                raise (top / "people" / person.name / "mass_kg" / key).error(
                    f"no such condition; conditions are {', '.join(dict.fromkeys(conditions))}"
                )
    outputs = _outputs(top / "outputs", raw.get("outputs", {}))
    crowd = _crowd(top / "crowd", raw["crowd"], models) if "crowd" in raw else None
    serviceability = _serviceability(top / "serviceability", raw.get("serviceability", []), models, Path(base))
    return Study(
        name,
        description,
        seed,
        error,
        data,
        frf,
        structure,
        models,
        groups,
        sampler,
        evidence,
        source,
        raw,
        people,
        outputs,
        crowd,
        serviceability,
    )


def _crowd(w: Where, value: Any, models: tuple[ModelSpec, ...]) -> CrowdSpec:
    keys = tuple(settings_model(CrowdSpec).model_fields)
    value = w.table(value, keys, ("natural_frequency_hz", "damping_ratio", "modal_mass_kg", "shapes", "positions"))
    frf = None
    if "frf" in value:
        fw = w / "frf"
        entry = fw.table(
            value["frf"], tuple(settings_model(CrowdFRFRequest).model_fields), ("output", "input", "frequency_hz")
        )
        checked = validate_settings(CrowdFRFRequest, entry, error=lambda path, message: fw.at(path).error(message))
        frf = CrowdFRFRequest(**checked)
    values = validate_settings(CrowdSpec, {**value, "frf": frf}, error=lambda path, message: w.at(path).error(message))
    # Cross-references to the candidates: the study's names and their occupant kinds.
    names = {mm.name: mm for mm in models}
    if values.get("model") is not None:
        (w / "model").string(values["model"], tuple(names))
    if values.get("population"):
        population = (w / "population").strings(list(values["population"]), tuple(names))
        kinds = {names[n].occupant for n in population}
        if len(population) < 3 or len(kinds) != 1 or len(set(population)) != len(population):
            raise (w / "population").error(
                f"expected three or more different candidates of one occupant kind, received "
                f"{list(population)} ({', '.join(sorted(kinds))})"
            )
    if values.get("reference") is not None:
        values["n_draws"] = 1
    return CrowdSpec(**values)


#: Largest force file of a transient load case.
MAX_FORCE_FILE_BYTES = 50_000_000


def _serviceability(w: Where, value: Any, models: tuple[ModelSpec, ...], base: Path) -> tuple[ServiceabilitySpec, ...]:
    if not isinstance(value, list) or not all(isinstance(v, Mapping) for v in value):
        raise w.error(f"expected an array of tables ([[serviceability]]), received {shown(value)}")
    keys = tuple(k for k in settings_model(ServiceabilitySpec).model_fields if k != "force_n")
    names = tuple(m.name for m in models)
    out = []
    for i, entry in enumerate(value):
        e = w / i
        entry = e.table(entry, keys, ("name", "models"))
        values = validate_settings(ServiceabilitySpec, entry, error=lambda path, message: e.at(path).error(message))  # noqa: B023
        for j, m in enumerate(values["models"]):
            (e / "models" / j).string(m, names)
        if values.get("load") == "transient":
            force, rate = _force_file(e, base / values["force_file"], values.get("sampling_rate_hz"))
            values["force_file"], values["sampling_rate_hz"], values["force_n"] = (
                str(base / values["force_file"]),
                rate,
                force,
            )
        out.append(ServiceabilitySpec(**values))
    check_distinct_file_names(w, "load case", [s.name for s in out])
    return tuple(out)


def _force_file(w: Where, path: Path, rate: float | None) -> tuple[tuple[float, ...], float]:
    """A transient load's force samples and rate from a CSV file of one column (force) or two (time, force)."""
    regular_file(path, "force file", max_bytes=MAX_FORCE_FILE_BYTES)
    lines = [
        ln for ln in path.read_text(encoding="utf-8-sig").splitlines() if ln.strip() and not ln.lstrip().startswith("#")
    ]
    try:
        float(lines[0].split(",")[0])
    except (ValueError, IndexError):
        lines = lines[1:]  # a header
    try:
        table = np.array([[float(x) for x in ln.split(",")] for ln in lines], dtype=float)
    except ValueError:
        raise (w / "force_file").error(f"{path.name}: expected numbers in one or two comma-separated columns") from None
    if table.ndim != 2 or table.shape[0] < 4 or table.shape[1] not in (1, 2) or not np.all(np.isfinite(table)):
        raise (w / "force_file").error(
            f"{path.name}: expected four or more rows of finite numbers in one or two columns, received "
            f"{table.shape[0]} rows of {table.shape[1] if table.ndim == 2 else 0}"
        )
    if table.shape[1] == 1:
        if rate is None:
            raise (w / "sampling_rate_hz").error(f"is needed by a one-column force file ({path.name}), received none")
        return tuple(table[:, 0].tolist()), float(rate)
    step = np.diff(table[:, 0])
    if not (np.all(step > 0) and np.ptp(step) <= 1e-6 * np.mean(step)):
        raise (w / "force_file").error(
            f"{path.name}: the times of the first column must be evenly spaced and increasing"
        )
    derived = 1.0 / float(np.mean(step))
    if rate is not None and abs(rate - derived) > 1e-6 * derived:
        raise (w / "sampling_rate_hz").error(f"the force file's times give {derived:g} Hz, received {rate:g}")
    return tuple(table[:, 1].tolist()), derived


#: Kept draws a posterior file holds by default (evenly thinned; the summaries use every draw).
POSTERIOR_FILE_DRAWS = 3000


@dataclass(frozen=True)
class OutputsSpec:
    """What the output files hold (``[outputs]``).

    Parameters
    ----------
    posterior_draws : int or "all"
        Draws kept per posterior file, evenly thinned, the pointwise log-likelihood in single
        precision; ``"all"``: every draw, in full precision.
    """

    posterior_draws: Annotated[int, Field(ge=1000)] | Literal["all"] = POSTERIOR_FILE_DRAWS

    def __post_init__(self) -> None:
        check_settings(self)


def _outputs(w: Where, value: Any) -> dict:
    value = w.table(value, tuple(settings_model(OutputsSpec).model_fields))
    given = validate_settings(OutputsSpec, value, error=lambda path, message: w.at(path).error(message))
    draws = given.get("posterior_draws", POSTERIOR_FILE_DRAWS)
    return {"posterior_draws": None if draws == "all" else draws}


def _people(w: Where, value: Any) -> dict[str, PersonSpec]:
    value = w.table(value, list(value) if isinstance(value, Mapping) else ())
    out = {}
    for name, entry in value.items():
        p = w / name
        entry = dict(p.table(entry, ("mass_kg", "height_m")))
        one_mass = "mass_kg" in entry and not isinstance(entry["mass_kg"], Mapping)
        if one_mass:  # one mass for every condition: the key "*"
            entry["mass_kg"] = {"*": entry["mass_kg"]}

        def error(path: tuple[str | int, ...], message: str, p: Where = p, one_mass: bool = one_mass) -> Exception:
            return p.at(path[:1] if one_mass and path[:1] == ("mass_kg",) else path).error(message)

        values = validate_settings(PersonSpec, {"name": str(name), **entry}, error=error)
        out[str(name)] = PersonSpec(**values)
    return out


def _with_measured_masses(
    w: Where, models: tuple[ModelSpec, ...], people: dict[str, PersonSpec]
) -> tuple[ModelSpec, ...]:
    """The models with the people's measured masses.

    Each body model whose occupant is a listed person takes the person's mass
    on its condition (unless it gives ``occupant_mass_kg`` itself).
    """
    out = []
    for m in models:
        person = people.get(m.occupant_name)
        if person is not None and m.occupant in MASS_OCCUPANTS and m.occupant_mass_kg is None:
            mass = person.mass_on(m.condition)
            if mass is not None:
                m = replace(m, occupant_mass_kg=mass)
        out.append(m)
    return tuple(out)


def _data(w: Where, value: Any, base: Path) -> DataSpec:
    value = w.table(value, ("virtual_lab", "records"))
    if ("virtual_lab" in value) == ("records" in value):
        raise w.error("give exactly one of 'virtual_lab' (simulated records) and 'records' (files)")
    if "virtual_lab" in value:
        v = w / "virtual_lab"
        own = tuple(settings_model(VirtualLabSpec).model_fields)
        lab = v.table(value["virtual_lab"], (*own, "occupant", "test", "hits"), ("configuration", "seed"))
        settings = {k: lab[k] for k in own if k in lab}
        out: dict[str, Any] = {
            "realism": "thesis",
            **validate_settings(VirtualLabSpec, settings, error=lambda path, message: v.at(path).error(message)),
        }
        if "test" in lab:
            t = v / "test"
            entries = t.table(lab["test"], TEST_KEYS)
            # Types and bounds as ImpactTest declares them; relations (a cut-off after the pulse) when it is built.
            out["test"] = validate_settings(ImpactTest, entries, error=lambda path, message: t.at(path).error(message))
        if "hits" in lab:
            h = v / "hits"
            entries = h.table(lab["hits"], ROLES)
            counts = validate_settings(VirtualLabHits, entries, error=lambda path, message: h.at(path).error(message))
            out["hits"] = {role: counts.get(role, 1) for role in ROLES}
        if "occupant" in lab:
            if out["configuration"] != "A":
                raise (v / "occupant").error("only configuration A takes an occupant; B has persons P1-P3")
            o = v / "occupant"
            occ = o.table(lab["occupant"], ("model", *_OCCUPANT_PARAMETERS_ALL), ("model",))
            kind = (o / "model").string(occ["model"], OCCUPANT_KINDS)
            params = {k: (o / k).number(x) for k, x in occ.items() if k != "model"}
            _check_lab_occupant(o, kind, params)
            out["occupant"] = {"model": kind, **params}
        return DataSpec(virtual_lab=out)
    records = value["records"]
    r = w / "records"
    if not isinstance(records, list) or not records:
        raise r.error(f"expected a non-empty array of tables [[data.records]], received {records!r}")
    specs = []
    for i, entry in enumerate(records):
        e = r / i
        common = ("condition", "role", "path", "format")
        every = tuple(dict.fromkeys(k for c in RECORD_OPTIONS.values() for k in settings_model(c).model_fields))
        entry = e.table(entry, (*common, *every), ("condition", "role", "path"))
        condition = (e / "condition").string(entry["condition"])
        role = (e / "role").string(entry["role"], ROLES)
        path = Path((e / "path").string(entry["path"]))
        path = path if path.is_absolute() else base / path
        fmt = entry.get("format") or _guess_format(path)
        fmt = (e / "format").string(fmt, FORMATS)
        declared = RECORD_OPTIONS[fmt]
        allowed = tuple(settings_model(declared).model_fields)
        given = {k: v for k, v in entry.items() if k not in common}
        for k in given:
            if k not in allowed:
                raise (e / k).error(f"not an option of the {fmt} format; its options are {', '.join(allowed)}")
        missing = [k for k, f in settings_model(declared).model_fields.items() if f.is_required() and k not in given]
        if missing:
            raise e.error(f"a {fmt} record needs '{missing[0]}'")
        options = validate_settings(declared, given, error=lambda path, message: e.at(path).error(message))  # noqa: B023
        specs.append(RecordSpec(condition, role, path, fmt, options))
    return DataSpec(records=tuple(specs))


def _check_lab_occupant(w: Where, kind: str, params: dict) -> None:
    """The virtual lab's occupant: every parameter given, valid, and stable on configuration A's structure."""
    from ..configurations import configuration_a
    from .prepare import build_occupant

    try:
        occupant = build_occupant(kind, params)
        missing = [p.name for p in occupant.parameters if p.name not in params]
        if missing:
            raise w.error(f"the {kind} occupant needs {', '.join(missing)}")
        loop = configuration_a(occupant)
        stable = bool(loop.is_stable())
    except HsiloopError as exc:
        raise w.error(str(exc)) from None
    if not stable:
        raise w.error(
            f"configuration A with this {kind} occupant ({', '.join(f'{k}={v:g}' for k, v in params.items())}) is "
            "unstable (Routh-Hurwitz): a virtual test would ring without bound"
        )


def _guess_format(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix == ".tdms":
        return "tdms"
    if suffix in (".uff", ".unv"):
        return "uff58"
    return "delimited"


_SELECTION = {"peak": ("method", "n_points", "band_rad_s"), "band": ("method", "omega_min_rad_s", "omega_max_rad_s")}
_FRF_KEYS = ("exponential_tau_s", "force_window_s", "pretrigger_s", "resample_to_hz", "channel", "selection")


def _frf_values(w: Where, value: Mapping) -> dict:
    out: dict = {}
    for key in ("exponential_tau_s", "force_window_s", "resample_to_hz"):
        if key in value:
            out[key] = (w / key).number(value[key], positive=True)
    if "pretrigger_s" in value:
        out["pretrigger_s"] = (w / "pretrigger_s").number(value["pretrigger_s"], nonnegative=True)
    if "channel" in value:
        c = value["channel"]
        out["channel"] = (w / "channel").integer(c, minimum=0) if not isinstance(c, str) else c
    if "selection" in value:
        s = w / "selection"
        sel = s.table(
            value["selection"], ("method", "n_points", "band_rad_s", "omega_min_rad_s", "omega_max_rad_s"), ("method",)
        )
        method = (s / "method").string(sel["method"], tuple(_SELECTION))
        s.table(sel, _SELECTION[method])
        if method == "peak":
            out_sel = {"method": "peak", "n_points": (s / "n_points").integer(sel.get("n_points", 25), minimum=1)}
            if "band_rad_s" in sel:
                band = sel["band_rad_s"]
                if not isinstance(band, list) or len(band) != 2:
                    raise (s / "band_rad_s").error(f"expected [omega_min, omega_max] in rad/s, received {band!r}")
                out_sel["band_rad_s"] = [(s / "band_rad_s" / i).number(b, nonnegative=True) for i, b in enumerate(band)]
        else:
            for k in ("omega_min_rad_s", "omega_max_rad_s"):
                if k not in sel:
                    raise s.error(f"a band selection needs '{k}'")
            lo = (s / "omega_min_rad_s").number(sel["omega_min_rad_s"], nonnegative=True)
            hi = (s / "omega_max_rad_s").number(sel["omega_max_rad_s"], positive=True)
            if not lo < hi:
                raise s.error(f"omega_min_rad_s must be below omega_max_rad_s, received {lo:g} and {hi:g}")
            out_sel = {"method": "band", "omega_min_rad_s": lo, "omega_max_rad_s": hi}
        out["selection"] = out_sel
    return out


def _frf(w: Where, value: Any) -> FRFSpec:
    value = w.table(value, (*_FRF_KEYS, "overrides"))
    base = _frf_values(w, value)
    overrides = {}
    o = w / "overrides"
    for condition, entry in o.table(value.get("overrides", {}), list(value.get("overrides", {}))).items():
        c = o / condition
        overrides[condition] = _frf_values(c, c.table(entry, _FRF_KEYS))
    return FRFSpec(**base, overrides=overrides)


#: The structure's priors derived from its records (``priors = "from_records"``).
FROM_RECORDS = "from_records"


def _priors_file(w: Where, value: Any, base: Path | None) -> tuple[str, dict]:
    """The path and the ``[structure.priors]`` entries of a priors file (as ``hsiloop priors`` writes)."""
    name = w.string(value)
    path = Path(name) if base is None or Path(name).is_absolute() else base / name
    if not path.exists():
        raise w.error(f"priors file {str(path)!r} not found")
    try:
        regular_file(path, "priors file", max_bytes=MAX_TEXT_BYTES)
        data = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except HsiloopError as exc:
        raise w.error(str(exc)) from None
    except UnicodeDecodeError as exc:
        raise w.error(
            f"the priors file {str(path)!r} is not UTF-8 text (undecodable byte at position {exc.start})"
        ) from None
    except OSError as exc:
        raise w.error(f"cannot read the priors file {str(path)!r} ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise w.error(f"the priors file {str(path)!r} is not valid TOML: {exc}") from None
    entries = data.get("structure", {}).get("priors") if isinstance(data.get("structure"), Mapping) else None
    if not isinstance(entries, Mapping) or not entries:
        raise w.error(f"the priors file {str(path)!r} has no [structure.priors] table of distributions")
    for key, spec in entries.items():
        distribution_from_spec(spec, f"{path}: structure.priors.{key}")
    return str(path), {k: dict(v) for k, v in entries.items()}


def _priors(w: Where, value: Any, *, base: Path | None = None, structure: bool = False) -> PriorSource:
    if value == FROM_RECORDS:
        if not structure:
            raise w.error(
                "only the structure's priors can be derived from its records; an occupant's need a table or distributions"
            )
        return PriorSource(None, {}, str(w), from_records=True)
    if isinstance(value, str):
        value = {"table": value}
    if not isinstance(value, Mapping):
        raise w.error(f"expected a prior table's name or a table of priors, received {value!r}")
    table, file, from_records = None, None, False
    entries: dict[str, Any] = {}
    if "table" in value:
        if value["table"] == FROM_RECORDS and structure:
            from_records = True
        else:
            table = (w / "table").string(value["table"], thesis_table_names())
    if "file" in value:
        if not structure:
            raise (w / "file").error(
                "a priors file holds a structure's priors; an occupant's need a table or distributions"
            )
        if "table" in value:
            raise w.error("give one of 'table' and 'file', not both")
        file, entries = _priors_file(w / "file", value["file"], base)
    derived: dict[str, dict | None] = {}
    constraints: dict[str, dict | None] = {}
    for key, spec in value.items():
        if key in ("table", "file"):
            continue
        if key == "derived":
            d = w / "derived"
            for label, entry in d.table(spec, list(spec) if isinstance(spec, Mapping) else ()).items():
                if entry == "none":
                    derived[label] = None
                    continue
                derived_prior(label, entry, "x", str(d / label))  # fails early, with the position
                derived[label] = dict(entry)
            continue
        if key == "constraints":
            c = w / "constraints"
            for label, entry in c.table(spec, ("damping_ratios",)).items():
                if entry == "none":
                    constraints[label] = None
                    continue
                e = c / label
                bounds = e.table(entry, ("lower", "upper"), ("lower", "upper"))
                lo, hi = (
                    (e / "lower").number(bounds["lower"], nonnegative=True),
                    (e / "upper").number(bounds["upper"], positive=True),
                )
                if not lo < hi:
                    raise e.error(f"lower must be below upper, received {lo:g} and {hi:g}")
                constraints[label] = {"lower": lo, "upper": hi}
            continue
        distribution_from_spec(spec, str(w / key))  # fails early, with the position
        entries[key] = dict(spec)
    if table is None and not entries and not from_records:
        raise w.error(
            "expected 'table' (one of the shipped prior tables), 'file', \"from_records\" or distributions for "
            "the parameters"
        )
    return PriorSource(table, entries, str(w), derived, constraints, file, from_records)


def _inventory(w: Where, value: Any) -> Inventory:
    value = w.table(value, tuple(settings_model(Inventory).model_fields))
    values = validate_settings(Inventory, value, error=lambda path, message: w.at(path).error(message))
    return Inventory(**values)


def _start(w: Where, value: Any) -> dict:
    value = w.table(value, list(value) if isinstance(value, Mapping) else ())
    return {k: (w / k).number(v) for k, v in value.items()}


def _structure(w: Where, value: Any, base: Path) -> StructureSpec:
    own = tuple(settings_model(StructureModel).model_fields)
    value = w.table(value, (*own, "priors", "start", "inventory"), ("model", "priors"))
    given = validate_settings(
        StructureModel, {k: value[k] for k in own if k in value}, error=lambda path, message: w.at(path).error(message)
    )
    kind = given["model"]
    options = {}
    if kind == "PolesZeros":
        options = {"n_poles": given.get("n_poles") or 2, "n_zeros": given.get("n_zeros", 1)}
    condition = given.get("condition", "empty")
    start = _start(w / "start", value["start"]) if "start" in value else None
    priors = _priors(w / "priors", value["priors"], base=base, structure=True)
    inventory = None
    if "inventory" in value:
        if kind != "SDOF":
            raise (w / "inventory").error(
                "the inventory gives the SDOF structure's modal mass (eq. 3.2); a PolesZeros "
                "structure has no mass parameter"
            )
        if not priors.from_records:
            raise (w / "inventory").error(
                'the inventory is used by priors = "from_records"; with a table or distributions, '
                "give m's prior directly"
            )
        inventory = _inventory(w / "inventory", value["inventory"])
    return StructureSpec(kind, options, condition, priors, start, inventory)


def _models(w: Where, value: Any) -> tuple[ModelSpec, ...]:
    if not isinstance(value, Mapping) or not value:
        raise w.error("expected at least one candidate model, e.g. [models.PI]")
    out = []
    for name, entry in value.items():
        m = w / name
        keys = tuple(k for k in settings_model(ModelSpec).model_fields if k != "name")
        entry = dict(m.table(entry, keys, ("occupant", "condition", "priors")))
        (m / "occupant").string(entry["occupant"], OCCUPANT_KINDS)  # the closest name, before the priors it selects
        entry["priors"] = _priors(m / "priors", entry["priors"])
        if "start" in entry:
            entry["start"] = _start(m / "start", entry["start"])
        values = validate_settings(
            ModelSpec,
            {"name": str(name), **entry},
            error=lambda path, message: m.at(path).error(message),  # noqa: B023
        )
        out.append(ModelSpec(**values))
    return tuple(out)


def _groups(w: Where, value: Any, models: tuple[ModelSpec, ...]) -> tuple[GroupSpec, ...]:
    value = w.table(value, list(value) if isinstance(value, Mapping) else ())
    names = {m.name: m for m in models}
    out = []
    for name, entry in value.items():
        g = w / name
        entry = g.table(entry, ("condition", "members"), ("condition", "members"))
        values = validate_settings(
            GroupSpec,
            {"name": str(name), **entry},
            error=lambda path, message: g.at(path).error(message),  # noqa: B023
        )
        members = (g / "members").strings(list(values["members"]), tuple(names))
        occupants = [names[m].occupant_name for m in members]
        if len(set(occupants)) != len(occupants):
            raise (g / "members").error(f"members must be different people (occupant_name), received {occupants}")
        out.append(GroupSpec(**values))
    return tuple(out)


def _sampler(w: Where, value: Any) -> UpdateSettings:
    value = w.table(value, SAMPLER_KEYS)
    # Types, bounds and the relations between settings (UpdateSettings' own), each named by its key.
    values = validate_settings(UpdateSettings, value, error=lambda path, message: w.at(path).error(message))
    settings = UpdateSettings(**values)
    kept = (settings.n_iterations - settings.burn_in) // settings.thin
    if kept < MIN_KEPT_PER_CHAIN:
        raise w.error(
            f"(n_iterations - burn_in) / thin leaves {kept} draws per chain; the diagnostics (Geweke, ESS, R-hat) "
            f"need at least {MIN_KEPT_PER_CHAIN}: received n_iterations {settings.n_iterations}, burn_in "
            f"{settings.burn_in}, thin {settings.thin}"
        )
    need = _sampler_memory_bytes(settings)
    have = _physical_memory_bytes()
    if have is not None and need > 0.5 * have:
        raise w.error(
            f"these settings need about {need / 2**30:.1f} GiB of memory for the draws alone, more than half of "
            f"this machine's {have / 2**30:.1f} GiB: reduce n_chains, max_kept or n_tmcmc"
        )
    evaluations = settings.n_chains * max(settings.n_iterations, settings.max_iterations or 0)
    if evaluations > MAX_EVALUATIONS:
        raise w.error(
            f"n_chains x n_iterations (or max_iterations) is {evaluations:.3g} likelihood evaluations per "
            f"calibration, about {evaluations * SECONDS_PER_EVALUATION / 3600:.0f} h on a core; the limit is "
            f"{MAX_EVALUATIONS:.0e}"
        )
    return settings


#: Likelihood evaluations one calibration may take at most, and the cost of one on this project's reference
#: machine (a 25-point FRF, 32 draws a batch: 0.23 ms per batch, benchmarks/README.md).
MAX_EVALUATIONS = 2e10
SECONDS_PER_EVALUATION = 7e-6
#: Longest name of a study, model, group, condition or person (they become file names and table headers).
MAX_NAME_LENGTH = 100
#: Fewest kept draws per chain the diagnostics work with (Geweke's first 10 % and last half, ESS, split R-hat).
MIN_KEPT_PER_CHAIN = 200
#: Parameters a model can have at most, the error model included (PID on a 3-pole structure is 13).
_MAX_DIM = 24


def _sampler_memory_bytes(settings: UpdateSettings) -> float:
    """What one calibration's draws hold at their largest [bytes].

    The kept chains (samples, log-likelihood, log-prior, the hits' scales) at
    max_kept per chain, their extension before thinning, and the TMCMC
    population.
    """
    kept = min(settings.max_kept, settings.n_iterations)
    chains = 8.0 * settings.n_chains * 2 * kept * (_MAX_DIM + 6)
    return chains + 8.0 * settings.n_tmcmc * (_MAX_DIM + 4) * 4


def _physical_memory_bytes() -> float | None:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return None


def _evidence(w: Where, value: Any) -> EvidenceSpec:
    value = w.table(value, settings_model(EvidenceSpec).model_fields)
    return EvidenceSpec(**validate_settings(EvidenceSpec, value, error=lambda path, message: w.at(path).error(message)))


#: Every parameter name an occupant model has (for the virtual lab's occupant table).
_OCCUPANT_PARAMETERS_ALL = ("kp", "td", "ti", "m", "c", "k", "m1", "c1", "k1", "m2", "c2", "k2")
