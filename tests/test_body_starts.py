"""A two-DOF body's own starts for the preliminary fit (hsiloop.inference.body_starts)."""

from __future__ import annotations

import numpy as np

from hsiloop import PI, PID, SDOF, ClosedLoop, TwoDOFBody
from hsiloop.inference import thesis_priors
from hsiloop.inference.body_starts import N_STAGE_FITS, body_columns, body_starts
from hsiloop.inference.prior import JointPrior

GENERATOR = TwoDOFBody(m1=62.0, c1=2300.0, k1=1.1e5, m2=19.0, c2=145.0, k2=1.43e4)


def _prior(model):
    spec = thesis_priors("table_3_1", "structure").merged(thesis_priors("body_2dof_literature", "occupant1"))
    names = tuple(model.parameter_names)
    return spec, JointPrior(names, spec.blocks, spec.derived, spec.constraints, model)


def test_the_bodies_columns_are_found_among_other_occupants():
    loop = ClosedLoop(SDOF(), [PI(), TwoDOFBody(), PI(), TwoDOFBody()])
    assert body_columns(loop) == [3 + 2, 3 + 2 + 6 + 2]
    assert [loop.parameter_names[c] for c in body_columns(loop)] == ["occupant2.m1", "occupant4.m1"]
    assert body_columns(ClosedLoop(SDOF(), [PI()])) == [] and body_columns(SDOF()) == []


def test_no_body_no_starts_and_the_randomness_untouched():
    # Other models' preliminary fits must stay what they were: their stream is not advanced.
    loop = ClosedLoop(SDOF(), [PID()])
    spec = thesis_priors("table_3_1", "structure").merged(thesis_priors("table_4_3", "occupant1"))
    base = JointPrior(tuple(loop.parameter_names), spec.blocks, spec.derived, spec.constraints, loop)
    rng = np.random.default_rng(5)
    before = rng.bit_generator.state

    def objective(theta):
        raise AssertionError("no objective is needed without a body")

    starts = body_starts(loop, base, spec.means(tuple(loop.parameter_names)), objective, rng)
    assert starts.shape == (0, 6) and rng.bit_generator.state == before


def test_the_starts_find_a_narrow_optimum_the_block_draws_miss():
    """An objective with its optimum at the benchmark's generator, as narrow as D1's (10 % in a stage value).

    The generator's k2 and c2 lie in the lowest 1.3 % and 0.7 % of their uniform boxes: of the prior's block
    draws, few come near. The evolution's start lands on it; the ranked draws are admissible and in order.
    """
    loop = ClosedLoop(SDOF(), [TwoDOFBody()])
    spec, base = _prior(loop)
    names = tuple(loop.parameter_names)
    means = spec.means(names)
    target = np.array(GENERATOR.values)

    def objective(theta):
        misfit = np.sum(np.log(theta[:, 3:] / target) ** 2, axis=1) / 0.1**2
        return np.where(np.isfinite(base.log_density(theta)), misfit, np.inf)

    starts = body_starts(loop, base, means, objective, np.random.default_rng(11))
    assert starts.shape == (1 + N_STAGE_FITS, len(names))
    np.testing.assert_allclose(starts[0, 3:], target, rtol=0.01)
    np.testing.assert_array_equal(starts[:, :3], np.tile(means[:3], (starts.shape[0], 1)))  # structure held
    ranked = objective(starts[1:])
    assert np.all(np.isfinite(ranked)) and np.all(np.diff(ranked) >= 0)
    # Against the prior's own block draws: the same budget gets nowhere near.
    blocks = base.sample_blocks(np.random.default_rng(11), 20_000)
    assert np.min(objective(blocks)) > 10 * objective(starts[:1])[0] + 1.0


def test_a_mass_prior_that_reaches_zero_gives_bodies_only():
    # Table 4.8's m2 ~ Normal(16.1, 9.81): 5 % of its draws are negative masses (the demo's 2DOF body).
    loop = ClosedLoop(SDOF(), [TwoDOFBody()])
    spec = thesis_priors("table_3_1", "structure").merged(thesis_priors("table_4_8", "occupant1"))
    names = tuple(loop.parameter_names)
    base = JointPrior(names, spec.blocks, spec.derived, spec.constraints, loop)

    def objective(theta):
        log_prior = base.log_density(theta)
        return np.where(np.isfinite(log_prior), -log_prior, np.inf)

    starts = body_starts(loop, base, spec.means(names), objective, np.random.default_rng(2))
    assert starts.shape[0] == 1 + N_STAGE_FITS
    assert np.all(starts[:, [3, 6]] > 0) and np.all(np.isfinite(objective(starts)))
