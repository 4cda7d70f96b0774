"""Natural frequencies and damping ratios from poles."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ModalProperties", "modal_properties"]

# A pole whose imaginary part is below this fraction of its modulus is real.
_REAL_POLE_RTOL = 1e-10


@dataclass(frozen=True)
class ModalProperties:
    """Modes of a batch of systems, one per complex-conjugate pole pair.

    Arrays are (n_draws, n_modes) for a batch and (n_modes,) for one system,
    sorted by natural frequency; a draw with fewer complex pairs than the
    widest one is padded with nan.

    Parameters
    ----------
    natural_frequency_hz : ndarray
        Undamped natural frequency |p| / (2 pi) [Hz].
    damping_ratio : ndarray
        -Re(p) / |p| (a fraction: 0.04 is 4 %).
    pole : ndarray, complex
        The pole of each pair with positive imaginary part [rad/s].
    """

    natural_frequency_hz: NDArray[np.float64]
    damping_ratio: NDArray[np.float64]
    pole: NDArray[np.complex128]

    @property
    def natural_frequency_rad_s(self) -> NDArray[np.float64]:
        """Undamped natural frequency [rad/s]."""
        return 2.0 * np.pi * self.natural_frequency_hz

    @property
    def damped_frequency_hz(self) -> NDArray[np.float64]:
        """Damped natural frequency Im(p) / (2 pi) [Hz]."""
        return self.pole.imag / (2.0 * np.pi)


def modal_properties(poles: ArrayLike) -> ModalProperties:
    """Group poles into complex-conjugate pairs and return their modal properties.

    Parameters
    ----------
    poles : array_like, complex, shape (n_poles,) or (n_draws, n_poles)
        nan entries (from draws of lower degree) are ignored.

    Returns
    -------
    ModalProperties
        Natural frequency [Hz], damping ratio and pole of each pair, by increasing frequency.
    """
    p = np.asarray(poles, dtype=complex)
    single = p.ndim == 1
    p = np.atleast_2d(p)
    modulus = np.abs(p)
    upper = np.isfinite(p) & (p.imag > _REAL_POLE_RTOL * modulus)
    n_modes = int(upper.sum(axis=1).max()) if p.size else 0
    freq = np.where(upper, modulus, np.inf)
    order = np.argsort(freq, axis=1)[:, :n_modes]
    chosen = np.take_along_axis(p, order, axis=1)
    valid = np.take_along_axis(upper, order, axis=1)
    chosen = np.where(valid, chosen, np.nan + 0j)
    wn = np.abs(chosen)
    with np.errstate(invalid="ignore"):
        zeta = -chosen.real / wn
    out = ModalProperties(wn / (2.0 * np.pi), zeta, chosen)
    if single:
        out = ModalProperties(out.natural_frequency_hz[0], out.damping_ratio[0], out.pole[0])
    return out
