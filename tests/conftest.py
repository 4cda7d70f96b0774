"""Shared fixtures: seeded generators and random model configurations."""

from __future__ import annotations

import numpy as np
import pytest

from hsiloop import MDOF, PD, PI, PID, SDOF, Mass, PolesZeros, RationalOccupant, SDOFBody, TwoDOFBody


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)


def random_structure(rng: np.random.Generator):
    """An SDOF, poles-and-zeros or MDOF structure with physical-scale values."""
    kind = rng.integers(3)
    if kind == 0:
        m = rng.uniform(100, 1000)
        wn = rng.uniform(10, 80)
        return SDOF(m=m, c=2 * rng.uniform(0.001, 0.05) * wn * m, k=wn**2 * m)
    if kind == 1:
        return PolesZeros(
            2,
            1,
            omega1=rng.uniform(15, 25),
            omega2=rng.uniform(26, 40),
            zeta1=rng.uniform(0.001, 0.05),
            zeta2=rng.uniform(0.001, 0.05),
            omega_z1=rng.uniform(20, 30),
            zeta_z1=rng.uniform(-0.01, 0.05),
            K=rng.uniform(1e-3, 1e-2),
        )
    n = int(rng.integers(2, 4))
    masses = rng.uniform(50, 500, n)
    springs = rng.uniform(1e4, 1e6, n)
    dampers = rng.uniform(10, 500, n)
    return MDOF(
        *chain_matrices(masses, dampers, springs), input_dof=int(rng.integers(n)), output_dof=int(rng.integers(n))
    )


def chain_matrices(masses, dampers, springs):
    """M, C, K of masses in a chain, the first tied to ground (eq. 1.2's topology)."""
    n = len(masses)
    M = np.diag(masses)
    C = np.zeros((n, n))
    K = np.zeros((n, n))
    for i in range(n):
        C[i, i] += dampers[i]
        K[i, i] += springs[i]
        if i > 0:
            C[i - 1, i - 1] += dampers[i]
            K[i - 1, i - 1] += springs[i]
            C[i - 1, i] = C[i, i - 1] = -dampers[i]
            K[i - 1, i] = K[i, i - 1] = -springs[i]
    return M, C, K


def random_occupant(rng: np.random.Generator):
    """Any occupant type, with values of the thesis' order of magnitude."""
    kind = rng.integers(7)
    if kind == 0:
        return PD(kp=rng.uniform(-50, 150), td=rng.uniform(-0.01, 0.05))
    if kind == 1:
        return PI(kp=rng.uniform(-50, 150), ti=rng.choice([-1, 1]) * rng.uniform(0.01, 2))
    if kind == 2:
        return PID(kp=rng.uniform(-50, 150), td=rng.uniform(-0.01, 0.05), ti=rng.choice([-1, 1]) * rng.uniform(0.01, 2))
    if kind == 3:
        return Mass(m=rng.uniform(40, 120))
    if kind == 4:
        return SDOFBody.from_modal(rng.uniform(40, 120), rng.uniform(3, 8), rng.uniform(0.1, 0.6))
    if kind == 5:
        return TwoDOFBody(
            m1=rng.uniform(30, 70),
            c1=rng.uniform(500, 3000),
            k1=rng.uniform(5e4, 3e5),
            m2=rng.uniform(5, 30),
            c2=rng.uniform(50, 1000),
            k2=rng.uniform(1e4, 1e5),
        )
    return RationalOccupant(
        ["b1", "b0"],
        [1.0, "a0"],
        values={"b1": rng.uniform(10, 80), "b0": rng.uniform(100, 900), "a0": rng.uniform(5, 20)},
    )
