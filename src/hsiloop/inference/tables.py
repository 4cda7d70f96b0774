"""The thesis' prior tables (3.1, 3.2, 4.2, 4.3, 4.6, 4.8) as data, and a builder of distributions from specs."""

from __future__ import annotations

import difflib
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources

import numpy as np
from numpy.typing import NDArray

from ..errors import HsiloopError
from .distributions import Distribution, Gamma, InverseGamma, LogNormal, Normal, TruncatedNormal, Uniform
from .prior import Constraint, DerivedPrior, body_damping_constraint, natural_frequency_prior, total_mass_prior

__all__ = ["DISTRIBUTIONS", "PriorSpec", "distribution_from_spec", "thesis_priors", "thesis_table_names"]

#: Distribution name -> (class, its parameter names).
DISTRIBUTIONS: dict[str, tuple[type[Distribution], tuple[str, ...]]] = {
    "Normal": (Normal, ("mu", "sigma")),
    "Uniform": (Uniform, ("lower", "upper")),
    "LogNormal": (LogNormal, ("mu", "sigma")),
    "Gamma": (Gamma, ("alpha", "beta")),
    "InverseGamma": (InverseGamma, ("alpha", "beta")),
    "TruncatedNormal": (TruncatedNormal, ("mu", "sigma", "lower", "upper")),
}


def _suggest(word: str, options) -> str:
    close = difflib.get_close_matches(word, list(options), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def distribution_from_spec(spec: Mapping, where: str) -> Distribution:
    """Build a distribution from ``{"distribution": "Normal", "mu": ..., "sigma": ...}``.

    ``where`` names the spec in messages (a file and key path).
    """
    if not isinstance(spec, Mapping) or "distribution" not in spec:
        raise HsiloopError(f"{where}: expected a table with a 'distribution' key, received {spec!r}")
    kind = spec["distribution"]
    if kind not in DISTRIBUTIONS:
        raise HsiloopError(f"{where}: unknown distribution {kind!r}{_suggest(str(kind), DISTRIBUTIONS)}; expected one of {', '.join(DISTRIBUTIONS)}")
    cls, params = DISTRIBUTIONS[kind]
    extra = [k for k in spec if k not in ("distribution", "quantity", *params)]
    if extra:
        raise HsiloopError(f"{where}: unknown key '{extra[0]}' for {kind}{_suggest(extra[0], params)}; expected {', '.join(params)}")
    required = params if kind != "TruncatedNormal" else ("mu", "sigma")
    missing = [p for p in required if p not in spec]
    if missing:
        raise HsiloopError(f"{where}: {kind} needs {', '.join(missing)}")
    values = {}
    for p in params:
        if p in spec:
            v = spec[p]
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise HsiloopError(f"{where}.{p}: expected a number, received {v!r}")
            values[p] = float(v)
    try:
        return cls(**values)
    except HsiloopError as exc:
        raise HsiloopError(f"{where}: {exc}") from exc


@dataclass
class PriorSpec:
    """Blocks, derived priors and constraints, ready for a JointPrior."""

    blocks: dict[str, Distribution] = field(default_factory=dict)
    derived: list[DerivedPrior] = field(default_factory=list)
    constraints: list[Constraint] = field(default_factory=list)
    description: str = ""

    def means(self, names: Sequence[str]) -> NDArray[np.float64]:
        """The blocks' means, in the order of ``names`` (a multivariate block gives each of its names)."""
        means = {}
        for key, dist in self.blocks.items():
            keys = (key,) if isinstance(key, str) else key
            for k, m in zip(keys, np.atleast_1d(dist.mean)):
                means[k] = float(m)
        missing = [n for n in names if n not in means]
        if missing:
            raise HsiloopError(f"PriorSpec: no prior for {', '.join(missing)}")
        return np.array([means[n] for n in names])

    def merged(self, other: "PriorSpec") -> "PriorSpec":
        """Both specs together (names must not overlap)."""
        overlap = set(self.blocks) & set(other.blocks)
        if overlap:
            raise HsiloopError(f"PriorSpec: parameter(s) {', '.join(sorted(overlap))} given twice")
        return PriorSpec({**self.blocks, **other.blocks}, [*self.derived, *other.derived],
                         [*self.constraints, *other.constraints], "; ".join(filter(None, [self.description, other.description])))


def _tables() -> dict:
    return tomllib.loads(resources.files("hsiloop.data").joinpath("thesis_priors.toml").read_text())


def thesis_table_names() -> list[str]:
    """The shipped tables: table_3_1, table_3_2, table_4_2, table_4_3, table_4_6, table_4_8."""
    return list(_tables())


def thesis_priors(table: str, prefix: str, parameters: Sequence[str] | None = None, *, include_sigma: bool = False) -> PriorSpec:
    """Priors of one of the thesis' tables, named for a model component.

    Parameters
    ----------
    table : str
        "table_3_1", "table_3_2", "table_4_2", "table_4_3", "table_4_6" or "table_4_8".
    prefix : str
        The component's name in the closed loop ("structure", "occupant1", "P1").
    parameters : sequence of str, optional
        Keep only these (e.g. ``("kp", "ti")`` from Table 4.3 for a PI).
    include_sigma : bool
        Also return the table's prior of sigma (named "sigma").
    """
    tables = _tables()
    if table not in tables:
        raise HsiloopError(f"thesis_priors: unknown table {table!r}{_suggest(table, tables)}; tables are {', '.join(tables)}")
    data = dict(tables[table])
    spec = PriorSpec(description=str(data.pop("description", table)))
    derived = data.pop("derived", {})
    constraints = data.pop("constraints", {})
    wanted = None if parameters is None else set(parameters)
    if wanted is not None:
        unknown = sorted(wanted - set(data) - {"sigma"})
        if unknown:
            raise HsiloopError(f"thesis_priors: {table} has no prior for {', '.join(unknown)}; it has {', '.join(k for k in data if k != 'sigma')}")
    for name, entry in data.items():
        if name == "sigma":
            if include_sigma:
                spec.blocks["sigma"] = distribution_from_spec(entry, f"{table}.sigma")
            continue
        if wanted is None or name in wanted:
            spec.blocks[f"{prefix}.{name}"] = distribution_from_spec(entry, f"{table}.{name}")
    for label, entry in derived.items():
        dist = distribution_from_spec(entry, f"{table}.derived.{label}")
        quantity = entry["quantity"]
        if quantity.startswith("sqrt("):
            k, m = (x.strip() for x in quantity[5:-1].split("/"))
            spec.derived.append(natural_frequency_prior(f"{prefix}.{k}", f"{prefix}.{m}", dist))
        else:
            spec.derived.append(total_mass_prior([f"{prefix}.{x.strip()}" for x in quantity.split("+")], dist))
    if "damping_ratios" in constraints:
        c = constraints["damping_ratios"]
        spec.constraints.append(body_damping_constraint(prefix, c["lower"], c["upper"]))
    return spec
