"""The one error type hsiloop raises for bad input."""

from __future__ import annotations

__all__ = ["HsiloopError"]


class HsiloopError(ValueError):
    """Bad input to hsiloop: a parameter, an array, a file or a setting.

    The message always names the thing at fault (model, parameter, file or
    field), what was expected and what was received, so the command line can
    print it as one line.
    """
