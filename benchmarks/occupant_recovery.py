"""Occupied modes recovered on measured-like records: coverage of the true occupied frequency and damping.

For each generating occupant on configuration A's structure (PI with the thesis' means; a PID whose
derivative action matters, kp 60 kg, td 0.02 s, ti 0.03 s; an SDOF body at 5 Hz, damping ratio 0.4,
75 kg; a 75 kg mass) and each replicate: measured-like records (8 % gain scatter, frequency and damping
drift, 3 ms delay, 0.5 N force noise, cleaned zeros; D1 one hit, D2 three, D3 one; exponential window of 1 s
on every record), the empty structure
calibrated (Table 3.1), then the model of the generating kind (Table 4.3 boxes for controllers, the
literature body prior, a lognormal adult mass) with the structure's posterior as prior. Counts the
replicates whose 95 % HPD intervals of the occupied mode's frequency and damping ratio hold the
truth (issue 10, section 5: at least 88 %), and the failed fits.

    python benchmarks/occupant_recovery.py [--replicates 20] [--occupants PI PID body mass] [--test frequency_drift=0]
                                           [--between-hits gain_and_drift] [--noise-floor 1e-3] [--out DIR] [--jobs 2]

With ``--out`` each replicate is cached as JSON (a stopped run continues) and the table is printed from
whatever is there.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from functools import partial
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one replicate per core: BLAS threads would only contend
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import arviz as az
import numpy as np

from hsiloop import PI, PID, SDOF, ClosedLoop, Mass, SDOFBody
from hsiloop.configurations import CONFIGURATION_A_STRUCTURE
from hsiloop.errors import HsiloopError
from hsiloop.inference import UpdateSettings, calibrate, structure_prior_from, thesis_priors
from hsiloop.inference.distributions import LogNormal
from hsiloop.inference.tables import PriorSpec
from hsiloop.measurements import estimate_frf, measured_like, simulate_hits
from hsiloop.models import track_modes

OCCUPANTS = {
    "PI": (PI(kp=33.7, ti=0.036), lambda: thesis_priors("table_4_3", "occupant1", ["kp", "ti"])),
    "PID": (PID(kp=60.0, td=0.02, ti=0.03), lambda: thesis_priors("table_4_3", "occupant1")),
    "body": (SDOFBody.from_modal(75.0, 5.0, 0.4), lambda: thesis_priors("body_sdof_literature", "occupant1")),
    "mass": (Mass(m=75.0), lambda: PriorSpec({"occupant1.m": LogNormal(4.28, 0.21)}, description="adult mass")),
}
SETTINGS = UpdateSettings(n_tmcmc=1000, n_chains=16, n_iterations=3000, burn_in=1500)


#: Overrides of the measured-like test (``--test frequency_drift=0``).
TEST_OVERRIDES: dict[str, float] = {}


def _observations(model, seed: int, tau: float | None):
    hits = simulate_hits(model, rng=seed, n_hits=5, test=measured_like(**TEST_OVERRIDES))
    obs = [estimate_frf([h], exponential_tau_s=tau, force_window_s=0.2).select_peak(25) for h in hits]
    return obs[0], obs[1:4], obs[4:]


def replicate(kind: str, seed: int, settings: UpdateSettings = SETTINGS) -> tuple[bool, bool, str]:
    occupant, prior = OCCUPANTS[kind]
    structure = SDOF(**CONFIGURATION_A_STRUCTURE)
    empty = calibrate(
        ClosedLoop(SDOF()),
        thesis_priors("table_3_1", "structure"),
        *_observations(ClosedLoop(structure), seed, 1.0),
        rng=seed,
        settings=settings,
    )
    truth_loop = ClosedLoop(structure, [occupant])
    truth = track_modes(truth_loop)
    model = ClosedLoop(SDOF(), [type(occupant)()])
    try:
        # The exponential window on the occupied records too: a mass leaves the structure lightly damped,
        # ringing past the record (the model is fitted at the window's shifted s, so the window is exact).
        result = calibrate(
            model,
            structure_prior_from(empty).merged(prior()),
            *_observations(truth_loop, seed + 10_000, 1.0),
            rng=seed,
            settings=settings,
            label=kind,
        )
    except HsiloopError as exc:
        return False, False, str(exc)
    draws = result.model_samples()[
        np.random.default_rng(seed).choice(result.model_samples().shape[0], 2000, replace=False)
    ]
    tracked = track_modes(model, draws, check=False)
    f, z = tracked.occupied.natural_frequency_hz[:, 0], tracked.occupied.damping_ratio[:, 0]
    ok = np.isfinite(f)
    f_lo, f_hi = az.hdi(f[ok], hdi_prob=0.95)
    z_lo, z_hi = az.hdi(z[ok], hdi_prob=0.95)
    f_true, z_true = float(truth.occupied.natural_frequency_hz[0]), float(truth.occupied.damping_ratio[0])
    note = "" if result.convergence.converged else "not converged"
    return bool(f_lo <= f_true <= f_hi), bool(z_lo <= z_true <= z_hi), note


def _run(job: tuple[str, int], *, settings: UpdateSettings, out: Path | None, overrides: dict) -> dict:
    """One replicate, cached in ``out`` when given."""
    kind, seed = job
    TEST_OVERRIDES.update(overrides)  # worker processes do not inherit main()'s assignments under spawn
    start = time.perf_counter()
    f_ok, z_ok, note = replicate(kind, seed, settings)
    entry = {"frequency": f_ok, "damping": z_ok, "note": note, "seconds": time.perf_counter() - start}
    if out is not None:
        (out / f"{kind}_{seed}.json").write_text(json.dumps(entry))
    print(f"{kind} seed {seed}: {entry}", flush=True)
    return entry


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=20)
    parser.add_argument("--occupants", nargs="+", default=list(OCCUPANTS), choices=list(OCCUPANTS))
    parser.add_argument(
        "--test",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="override a measured-like setting, e.g. frequency_drift=0",
    )
    parser.add_argument("--between-hits", default=SETTINGS.between_hits, choices=["gain", "gain_and_drift", "none"])
    parser.add_argument("--noise-floor", type=float, default=SETTINGS.noise_floor)
    parser.add_argument("--max-iterations", type=int, default=None, help="the cap on iterations per chain")
    parser.add_argument("--out", default=None, help="a folder caching each replicate (JSON)")
    parser.add_argument("--jobs", type=int, default=1, help="replicates run at once, one process each")
    args = parser.parse_args()
    settings = replace(
        SETTINGS, between_hits=args.between_hits, noise_floor=args.noise_floor, max_iterations=args.max_iterations
    )
    TEST_OVERRIDES.update({k: float(v) for k, v in (item.split("=", 1) for item in args.test)})
    out = Path(args.out) if args.out else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    jobs = [(kind, 100 + r) for kind in args.occupants for r in range(args.replicates)]
    cached = {}
    for kind, seed in jobs:
        path = None if out is None else out / f"{kind}_{seed}.json"
        if path is not None and path.exists():
            cached[kind, seed] = json.loads(path.read_text())
    todo = [j for j in jobs if j not in cached]
    run = partial(_run, settings=settings, out=out, overrides=dict(TEST_OVERRIDES))
    if args.jobs > 1 and len(todo) > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            for job, entry in zip(todo, pool.map(run, todo)):
                cached[job] = entry
    else:
        for job in todo:
            cached[job] = run(job)
    rows = {kind: [cached[kind, seed] for k, seed in jobs if k == kind] for kind in args.occupants}
    print("\n| generating occupant | replicates | frequency covered | damping covered | failed fits | not converged |")
    print("|---|---|---|---|---|---|")
    for kind, results in rows.items():
        failed = sum(1 for e in results if e["note"] and e["note"] != "not converged")
        unconverged = sum(1 for e in results if e["note"] == "not converged")
        f = np.mean([e["frequency"] for e in results])
        z = np.mean([e["damping"] for e in results])
        print(f"| {kind} | {len(results)} | {f:.2f} | {z:.2f} | {failed} | {unconverged} |", flush=True)


if __name__ == "__main__":
    main()
