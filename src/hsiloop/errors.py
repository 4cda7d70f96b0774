"""The one error type hsiloop raises for bad input."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["HsiloopError", "shown"]


class HsiloopError(ValueError):
    """Bad input to hsiloop: a parameter, an array, a file or a setting.

    The message always names the thing at fault (model, parameter, file or
    field), what was expected and what was received, so the command line can
    print it as one line.
    """


def shown(value: Any) -> str:
    """A received value as a message shows it: short, never a whole table or list.

    Parameters
    ----------
    value : object
        What was received.

    Returns
    -------
    str
        ``"a table"``, ``"a list of n"``, or its repr cut to 60 characters.
    """
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list | tuple):
        return f"a list of {len(value)}"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
