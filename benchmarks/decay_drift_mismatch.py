"""How well each decay-drift form reproduces the virtual lab's damping drift of a hit, per generating occupant.

The virtual lab drifts a hit's damping by scaling every pole's and zero's real part (``_drifted``); the
likelihood models the drift as that scaling (``decay_form="scale"``) or as one shift of every decay rate,
H(s + Delta) (``"shift"``, before 2026-12-20). For each of the model-selection benchmark's generating
occupants on configuration A's structure: the drift-free loop's D1 band (measured-like records of seed
10,111 with the drifts off, the benchmark's 1 s window and 25 lines), a hit drifted by +-5 % in damping
(one standard deviation of the measured-like preset), and the best gain, frequency drift and decay drift
of each form (least squares in the likelihood's whitened residuals, ``noise_floor = 1e-3`` as the
benchmark). Prints what is left, in units of the noise variance (the whitened misfit of the truth on the
drift-free hit, per point): what the hit's drifts cannot explain and its other parameters then absorb.

    python benchmarks/decay_drift_mismatch.py
"""

from __future__ import annotations

import numpy as np
from model_selection import GENERATORS, TEST_OVERRIDES, _observations
from scipy.optimize import least_squares

from hsiloop import SDOF, ClosedLoop
from hsiloop.configurations import CONFIGURATION_A_STRUCTURE
from hsiloop.inference import FRFLikelihood
from hsiloop.measurements.virtual_lab import _drifted

SEED = 10_111
DRIFT = 0.05


def _whitened_residual(
    x: np.ndarray, likelihood: FRFLikelihood, theta: np.ndarray, target: np.ndarray, noise_sd: float
) -> np.ndarray:
    """The whitened misfit, in noise standard deviations, of the model with gain 1 + x[0] and drifts x[1], x[2]."""
    s = likelihood.observation_s
    zero = np.zeros(s.size)
    model = (1.0 + x[0]) * np.abs(likelihood._drifted(theta, s, zero + x[1], zero + x[2]))
    return likelihood.whiten(target - model)[0][0] / noise_sd


def mismatch(kind: str) -> dict[str, list[float]]:
    """Whitened misfit left per form, in noise variances, for a hit drifted by +DRIFT and -DRIFT in damping."""
    loop = ClosedLoop(SDOF(**CONFIGURATION_A_STRUCTURE), [GENERATORS[kind]])
    TEST_OVERRIDES.clear()
    TEST_OVERRIDES.update(gain_scatter=0.0, frequency_drift=0.0, damping_drift=0.0)
    d1 = _observations(loop, SEED)[0]
    TEST_OVERRIDES.clear()
    theta = np.asarray(loop.values)[None]
    out: dict[str, list[float]] = {}
    for form in ("shift", "scale"):
        likelihood = FRFLikelihood(loop, [d1], "magnitude", noise_floor=1e-3, decay_form=form)
        zero = np.zeros(d1.s.size)
        truth = np.abs(likelihood._drifted(theta, d1.s, zero, zero))
        noise, _ = likelihood.whiten(np.abs(d1.values)[None] - truth)
        noise_sd = float(np.sqrt(np.mean(noise**2)))
        num, den = loop.polynomials()
        out[form] = []
        for eps in (DRIFT, -DRIFT):
            lab_num, lab_den = _drifted(num, den, 1.0, 1.0 + eps)
            target = np.abs(np.polyval(lab_num, d1.s) / np.polyval(lab_den, d1.s))
            fit = least_squares(
                _whitened_residual,
                [0.0, 0.0, 0.0],
                x_scale=[1e-3, 1e-4, 1e-2],
                args=(likelihood, theta, target, noise_sd),
            )
            out[form].append(float(np.sum(fit.fun**2)))
    return out


def main() -> None:
    print(f"| generating occupant | shift: misfit left, +{DRIFT:g} / -{DRIFT:g} | scale: the same |")
    print("|---|---|---|")
    for kind in ("PI", "PID", "body", "body2", "mass"):
        m = mismatch(kind)
        print(f"| {kind} | {m['shift'][0]:.2f} / {m['shift'][1]:.2f} | {m['scale'][0]:.2g} / {m['scale'][1]:.2g} |")


if __name__ == "__main__":
    main()
