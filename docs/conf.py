"""Sphinx configuration of hsiloop's API reference (built from the docstrings; warnings are errors in the test)."""

from importlib.metadata import version as _version

from numpydoc.docscrape import ClassDoc

from hsiloop.evidence.estimate import EVIDENCE_METHODS  # noqa: F401  (the package must import)
from hsiloop.identification import Inventory
from hsiloop.inference.update import UpdateSettings
from hsiloop.measurements.virtual_lab import ImpactTest
from hsiloop.settings import settings_table
from hsiloop.study.config import (
    SAMPLER_KEYS,
    TEST_KEYS,
    CrowdFRFRequest,
    CrowdSpec,
    DelimitedOptions,
    EvidenceSpec,
    GroupSpec,
    ModelSpec,
    OutputsSpec,
    PersonSpec,
    ServiceabilitySpec,
    StructureModel,
    TdmsOptions,
    Uff58Options,
    VirtualLabHits,
    VirtualLabSpec,
)

project = "hsiloop"
author = "hsiloop developers"
release = _version("hsiloop")
extensions = ["sphinx.ext.autodoc", "numpydoc"]
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True}
autodoc_typehints = "none"  # the numpydoc sections give the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
html_theme = "alabaster"
exclude_patterns = ["_build"]

#: The study file's declared sections: (heading, class, keys). Their table is written from the declarations
#: (type, default, bounds: hsiloop.settings) and the classes' numpydoc Parameters (the descriptions).
_SECTIONS = (
    ("[sampler]", UpdateSettings, SAMPLER_KEYS),
    ("[evidence]", EvidenceSpec, None),
    ("[data.virtual_lab.test]", ImpactTest, TEST_KEYS),
    ("[structure]", StructureModel, None),
    ("[structure.inventory]", Inventory, None),
    ("[models.<name>]", ModelSpec, tuple(k for k in ModelSpec.__dataclass_fields__ if k != "name")),
    ("[people.<name>]", PersonSpec, ("mass_kg", "height_m")),
    ("[groups.<name>]", GroupSpec, ("condition", "members")),
    ("[outputs]", OutputsSpec, None),
    ("[data.virtual_lab]", VirtualLabSpec, None),
    ("[data.virtual_lab.hits]", VirtualLabHits, None),
    ('[[data.records]], format = "delimited"', DelimitedOptions, None),
    ('[[data.records]], format = "tdms"', TdmsOptions, None),
    ('[[data.records]], format = "uff58"', Uff58Options, None),
    ("[crowd]", CrowdSpec, None),
    ("[crowd.frf]", CrowdFRFRequest, None),
    (
        "[[serviceability]]",
        ServiceabilitySpec,
        tuple(k for k in ServiceabilitySpec.__dataclass_fields__ if k != "force_n"),
    ),
)


def _descriptions(cls):
    out = {}
    for entry in ClassDoc(cls, config={"show_class_members": False})["Parameters"]:
        for name in entry.name.split(","):
            out[name.strip()] = " ".join(entry.desc)
    return out


#: settings.rst holds this line where the generated tables go (filled in when Sphinx reads it: nothing is written).
_MARKER = ".. generated: settings tables"


def _settings_tables() -> str:
    lines = []
    for heading, cls, keys in _SECTIONS:
        lines += [heading, "-" * len(heading), "", f"Declared by :class:`{cls.__module__}.{cls.__name__}`.", ""]
        lines += [".. list-table::", "   :header-rows: 1", "", "   * - key", "     - type", "     - default"]
        lines += ["     - bounds", "     - meaning"]
        text = _descriptions(cls)
        for name, kind, default, bounds in settings_table(cls, keys):
            cells = [f"``{name}``", kind, f"``{default}``", bounds or "", text.get(name, "")]
            lines += [f"   * - {cells[0]}"] + ["     - " + c.replace("|", "\\|") for c in cells[1:]]
        lines.append("")
    return "\n".join(lines)


def _fill_settings(app, docname, source):
    if docname == "settings":
        source[0] = source[0].replace(_MARKER, _settings_tables())


def _plain_pipes(app, what, name, obj, options, lines):
    """Docstrings are plain text first (``help()``): |H| is a magnitude, not a reST substitution."""
    for i, line in enumerate(lines):
        if "|" in line and not line.lstrip().startswith((">>>", "...")):
            lines[i] = line.replace("|", r"\|")


def setup(app):
    """Escape the pipes before numpydoc reads the sections."""
    app.connect("autodoc-process-docstring", _plain_pipes, priority=100)
    app.connect("source-read", _fill_settings)
