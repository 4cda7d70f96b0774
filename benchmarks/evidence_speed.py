"""Evidence cost per model: Vegas and transitional MCMC to a log-Z error of 0.05, and the thesis' setting.

Models 1-5 of Table 2.3 (PID, PI, PD, SDOF body, two-DOF body) on
configuration A occupied by the PI person (virtual lab). Each model is calibrated first (not timed);
then, from its posterior samples, Vegas' evaluations per iteration and
TMCMC's population are doubled until the reported log-Z error is at most
0.05, and Vegas is run once with the thesis' setting (20 iterations of 1e5
evaluations, after 10 adaptation iterations). The integration error is what
is timed under the thesis' reading of the prior (not renormalised); the cost
of the renormalisation (the prior's stable and constrained mass, by importance
sampling or Vegas) is timed on its own in the last column. Run from the
repository root:

    python benchmarks/evidence_speed.py
"""

from __future__ import annotations

import logging
import platform
import time

import numpy as np

from hsiloop import PD, PI, PID, SDOF, ClosedLoop, HsiloopError, SDOFBody, TwoDOFBody
from hsiloop.configurations import configuration_a
from hsiloop.evidence import tmcmc_evidence, vegas_evidence
from hsiloop.inference import Target, calibrate, structure_prior_from, thesis_priors
from hsiloop.measurements import estimate_frf, simulate_hits

GOAL = 0.05


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def main() -> None:
    logging.disable(logging.WARNING)
    hits = simulate_hits(configuration_a(None), rng=0)
    data = [estimate_frf([h], exponential_tau_s=1.0, force_window_s=0.2).select_peak(25) for h in hits]
    structure = structure_prior_from(
        calibrate(ClosedLoop(SDOF()), thesis_priors("table_3_1", "structure"), *data, rng=0)
    )
    hits = simulate_hits(configuration_a(), rng=1)
    data = [estimate_frf([h], force_window_s=0.2).select_peak(25) for h in hits]
    models = {
        "1 PID": (PID(), thesis_priors("table_4_3", "occupant1", ["kp", "td", "ti"])),
        "2 PI": (PI(), thesis_priors("table_4_3", "occupant1", ["kp", "ti"])),
        "3 PD": (PD(), thesis_priors("table_4_3", "occupant1", ["kp", "td"])),
        "4 SDOF": (SDOFBody(), thesis_priors("table_4_6", "occupant1")),
        "5 2DOF": (TwoDOFBody(), thesis_priors("table_4_8", "occupant1")),
    }
    print(f"machine: {platform.machine()}, python {platform.python_version()}, numpy {np.__version__}")
    print(f"{'model':8} {'method':22} {'log Z':>10} {'error':>7} {'evaluations':>12} {'wall s':>7}")
    total = {"vegas": 0.0, "tmcmc": 0.0, "thesis": 0.0, "mass": 0.0}
    for name, (occupant, prior) in models.items():
        result = calibrate(ClosedLoop(SDOF(), [occupant]), structure.merged(prior), *data, rng=2)
        target = Target(result.prior, result.likelihood)
        rng = np.random.default_rng(3)
        samples = result.samples()[rng.choice(result.samples().shape[0], 4000, replace=False)]
        # Below ~5,000 evaluations per iteration Vegas' reported error is not
        # trustworthy on PID's boundary-truncated posterior (seen: 0.3 low at 1,000).
        neval = 5000
        while True:
            try:
                ev, t = _timed(lambda: vegas_evidence(target, samples, 4, neval=neval, normalisation="thesis"))  # noqa: B023 - timed at once
                if ev.error <= GOAL or neval >= 200_000:
                    break
            except HsiloopError:  # refused: chi-square Q < 0.05
                pass
            neval *= 2
        total["vegas"] += t
        print(
            f"{name:8} {'vegas, neval=' + str(neval):22} {ev.log_evidence:10.3f} {ev.error:7.4f} {ev.n_evaluations:12,} {t:7.2f}"
        )
        n = 250
        while True:
            tm, t = _timed(lambda: tmcmc_evidence(target, samples, 5, n_samples=n, normalisation="thesis"))  # noqa: B023 - timed at once
            if tm.error <= GOAL or n >= 8000:
                break
            n *= 2
        total["tmcmc"] += t
        print(
            f"{name:8} {'tmcmc, 5 runs x ' + str(n):22} {tm.log_evidence:10.3f} {tm.error:7.4f} {tm.n_evaluations:12,} {t:7.2f}"
        )
        th, t = _timed(lambda: vegas_evidence(target, samples, 6, neval=100_000, n_repeats=20, normalisation="thesis"))  # noqa: B023 - timed at once
        total["thesis"] += t
        print(
            f"{name:8} {'vegas, thesis 20x1e5':22} {th.log_evidence:10.3f} {th.error:7.4f} {th.n_evaluations:12,} {t:7.2f}"
        )
        (mass, mass_error), t = _timed(lambda: result.prior.log_normaliser(np.random.default_rng(7)))  # noqa: B023 - timed at once
        total["mass"] += t
        print(f"{name:8} {'prior mass (renorm.)':22} {mass:10.3f} {mass_error:7.4f} {'':>12} {t:7.2f}")
    print(
        f"five-model comparison: Vegas to 0.05 {total['vegas']:.1f} s, TMCMC to 0.05 {total['tmcmc']:.1f} s, "
        f"thesis setting {total['thesis']:.1f} s; renormalisation adds {total['mass']:.1f} s"
    )


if __name__ == "__main__":
    main()
