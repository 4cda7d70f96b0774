"""FRF estimation rate: 100 impact records of 20 s at 1652 Hz, resampling to 150 Hz included.

hsiloop's path (checks, resample_poly, H1/H2/coherence, exponential and force
windows) against the bare scipy baseline (resample_poly, then csd / welch
with a rectangular window over one segment, no checks, no windows), side by
side. Run from the repository root:

    python benchmarks/frf_rate.py [--records 100]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import scipy
import scipy.signal

from hsiloop.configurations import configuration_a
from hsiloop.measurements import ImpactTest, estimate_frf, resample, simulate_impact


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=int, default=100)
    args = parser.parse_args()

    model = configuration_a()
    raw_test = ImpactTest(resample_to_hz=None)
    t0 = time.perf_counter()
    records = [simulate_impact(model, seed, test=raw_test, source=f"hit {seed}") for seed in range(args.records)]
    t_sim = time.perf_counter() - t0

    t0 = time.perf_counter()
    frfs = [estimate_frf([resample(r, 150.0)], exponential_tau_s=2.0, force_window_s=0.2) for r in records]
    t_ours = time.perf_counter() - t0

    t0 = time.perf_counter()
    for r in records:
        force = scipy.signal.resample_poly(r.force, 75, 826)
        accel = scipy.signal.resample_poly(r.responses[0], 75, 826)
        opts = {"fs": 150.0, "window": "boxcar", "nperseg": force.size, "noverlap": 0, "detrend": False}
        _, pxy = scipy.signal.csd(force, accel, **opts)
        _, pxx = scipy.signal.welch(force, **opts)
        _ = pxy / pxx
    t_scipy = time.perf_counter() - t0

    assert all(f.n_hits == 1 for f in frfs)
    print(
        f"machine: {platform.machine()}, python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}"
    )
    print(f"simulating {args.records} raw records (20 s at 1652 Hz): {t_sim / args.records * 1e3:.1f} ms per record")
    print(
        f"hsiloop (checks + resample + H1/H2/coherence + windows): {t_ours / args.records * 1e3:.2f} ms per record, "
        f"{args.records / t_ours:.0f} records/s"
    )
    print(f"scipy baseline (resample + csd/welch H1 only): {t_scipy / args.records * 1e3:.2f} ms per record")
    print(f"ratio hsiloop / baseline time: {t_ours / t_scipy:.2f} (target: well under 1 s per record)")


if __name__ == "__main__":
    main()
