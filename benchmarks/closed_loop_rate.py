"""Closed-loop FRF evaluation rate: hsiloop's batch vs python-control one draw at a time.

Both sides do the same work per draw: the PI occupant on configuration A's
SDOF structure, eq. 2.8, evaluated at 25 frequencies in 28-38 rad/s (the
thesis' fitting band). Run from the repository root:

    python benchmarks/closed_loop_rate.py [--draws 100000] [--control-draws 2000]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from hsiloop import PI, SDOF, ClosedLoop


def _theta(rng: np.random.Generator, n: int) -> np.ndarray:
    # Around the Table 4.5 PI posterior means.
    return np.column_stack(
        [
            rng.normal(350.8, 0.9, n),
            rng.normal(28.9, 0.5, n),
            rng.normal(383e3, 1008, n),
            rng.normal(33.7, 1.8, n),
            rng.normal(0.036, 0.003, n),
        ]
    )


def _best_of(repeats: int, fn) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=100_000)
    parser.add_argument("--control-draws", type=int, default=2_000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    import control

    rng = np.random.default_rng(0)
    omega = np.linspace(28.0, 38.0, 25)
    loop = ClosedLoop(SDOF(), [PI()])
    theta = _theta(rng, args.draws)

    # check=False is what the likelihood uses (draws are masked beforehand);
    # the checked call is shown too.
    t_batch = _best_of(args.repeats, lambda: loop.frequency_response(omega, theta, check=False))
    t_checked = _best_of(args.repeats, lambda: loop.frequency_response(omega, theta))
    buffer = np.empty((args.draws, omega.size), dtype=complex)
    t_reused = _best_of(args.repeats, lambda: loop.frequency_response(omega, theta, check=False, out=buffer))
    ours_rate = args.draws * omega.size / t_batch
    checked_rate = args.draws * omega.size / t_checked
    reused_rate = args.draws * omega.size / t_reused

    sub = theta[: args.control_draws]
    s = 1j * omega

    def per_draw() -> np.ndarray:
        out = np.empty((sub.shape[0], omega.size), dtype=complex)
        for i, (m, c, k, kp, ti) in enumerate(sub):
            g = control.tf([1.0, 0.0, 0.0], [m, c, k])
            h = control.tf([kp * ti, kp], [ti, 0.0])
            out[i] = control.feedback(g, h)(s)
        return out

    t_control = _best_of(1, per_draw)
    control_rate = sub.shape[0] * omega.size / t_control
    # The two agree (the test suite checks this to 1e-9 on random loops).
    np.testing.assert_allclose(per_draw()[:50], loop.frequency_response(omega, sub[:50]), rtol=1e-9)

    print(
        f"machine: {platform.machine()} {platform.processor() or ''}, python {platform.python_version()}, "
        f"numpy {np.__version__}, control {control.__version__}"
    )
    print(
        f"hsiloop batch ({args.draws} draws x {omega.size} freq), fresh output array: {ours_rate:,.0f} evaluations/s "
        f"({t_batch * 1e3:.1f} ms; with input checks {checked_rate:,.0f}/s)"
    )
    print(
        f"hsiloop batch, output buffer reused as a sampler does (out=): {reused_rate:,.0f} evaluations/s "
        f"({t_reused * 1e3:.1f} ms)"
    )
    print(f"python-control per draw ({sub.shape[0]} draws): {control_rate:,.0f} evaluations/s")
    print(
        f"ratio, fresh output: {ours_rate / control_rate:,.0f}x; reused buffer: {reused_rate / control_rate:,.0f}x "
        f"(targets: >= 2,000,000/s and >= 500x)"
    )


if __name__ == "__main__":
    main()
