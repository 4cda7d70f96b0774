"""Sampling until converged: reciprocal coordinates for integral times, lost chains restarted, extension to a cap,
and a preliminary fit that fails loudly instead of being sampled."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import scipy.stats as st

from hsiloop import PD, PI, SDOF, ClosedLoop
from hsiloop.configurations import configuration_a
from hsiloop.errors import HsiloopError
from hsiloop.inference import JointPrior, Normal, Target, Uniform, UpdateSettings, calibrate, metropolis, thesis_priors
from hsiloop.inference.target import Reparameterised
from hsiloop.measurements import estimate_frf, simulate_hits


def test_reciprocal_coordinates_keep_the_distribution():
    """Uniform(0.5, 2) x Normal(0, 1) sampled with the first column as 1 / theta: the same distribution back."""
    prior = JointPrior(["a", "b"], {"a": Uniform(0.5, 2.0), "b": Normal(0.0, 1.0)})
    target = Target(prior, lambda theta: np.zeros(theta.shape[0]))
    sampler = Reparameterised(target, [0])
    start = sampler.to_u(np.column_stack([np.linspace(0.6, 1.9, 16), np.linspace(-1.5, 1.5, 16)]))
    chains = metropolis(sampler, start, 1, n_iterations=6000, burn_in=1000)
    theta = sampler.to_theta(chains.flat())
    # 16 x 5000 correlated draws: KS on a thinned subset (every 50th, ~1,600 nearly independent draws).
    thinned = theta[::50]
    assert st.kstest(thinned[:, 0], st.uniform(0.5, 1.5).cdf).pvalue > 0.01
    assert st.kstest(thinned[:, 1], st.norm().cdf).pvalue > 0.01
    # Without the Jacobian the density in u would be flat in 1/a: the mean of a would be ~1.0, not 1.25.
    assert abs(np.mean(theta[:, 0]) - 1.25) < 0.03


def test_lost_chains_restart_from_good_ones():
    """Two narrow modes 40 nats apart, 10 rad apart: chains started in the poor one are moved halfway through burn-in."""

    def log_like(theta):
        x = theta[:, 0]
        return np.logaddexp(-0.5 * ((x - 5.0) / 0.1) ** 2, -0.5 * ((x + 5.0) / 0.1) ** 2 - 40.0)

    target = Target(JointPrior(["x"], {"x": Uniform(-20.0, 20.0)}), log_like)
    start = np.concatenate([np.full(12, 5.0), np.full(4, -5.0)])[:, None] + 1e-3 * np.arange(16)[:, None]
    options = {
        "n_iterations": 2000,
        "burn_in": 1000,
        "differential_evolution": 0.0,
        "adapt": False,
        "proposal_covariance": [[0.01]],
    }
    kept = metropolis(target, start, 2, **options)
    assert np.all(kept.samples[:, :, 0] > 0)  # every chain in the dominant mode
    stuck = metropolis(target, start, 2, reset_outliers=False, **options)
    assert np.sum(np.all(stuck.samples[:, :, 0] < 0, axis=1)) == 4


def _data(model, seed, tau):
    hits = simulate_hits(model, rng=seed)
    return [estimate_frf([h], exponential_tau_s=tau, force_window_s=0.2).select_peak(25) for h in hits]


def test_unconverged_chains_are_extended_and_named_at_the_cap(caplog):
    d1, d2, d3 = _data(configuration_a(None), 0, 1.0)
    prior = thesis_priors("table_3_1", "structure")
    short = UpdateSettings(n_tmcmc=500, n_chains=8, n_iterations=300, burn_in=150, max_iterations=300)
    with caplog.at_level(logging.WARNING, logger="hsiloop"):
        capped = calibrate(ClosedLoop(SDOF()), prior, d1, d2, d3, rng=0, settings=short, label="empty slab")
    assert not capped.convergence.converged and capped.mcmc.n_iterations == 300
    assert any("empty slab: NOT CONVERGED after 300 iterations" in r.getMessage() for r in caplog.records)
    longer = UpdateSettings(
        n_tmcmc=500, n_chains=8, n_iterations=300, burn_in=150, max_iterations=40_000, max_kept=1000
    )
    extended = calibrate(ClosedLoop(SDOF()), prior, d1, d2, d3, rng=0, settings=longer)
    assert extended.convergence.converged, extended.convergence.reasons
    assert 300 < extended.mcmc.n_iterations <= 40_000
    assert extended.mcmc.samples.shape[1] <= 1000  # thinned to stay bounded
    assert extended.hit_scales.shape == (*extended.mcmc.samples.shape[:2], 1)


def test_a_model_that_cannot_fit_the_records_is_a_failed_calibration():
    """A PD controller on a PI person's records: its fit misses by several times the FRF, and says so."""
    empty = calibrate(
        ClosedLoop(SDOF()),
        thesis_priors("table_3_1", "structure"),
        *_data(configuration_a(None), 0, 1.0),
        rng=0,
        settings=UpdateSettings(n_tmcmc=500, n_chains=8, n_iterations=2000, burn_in=1000),
    )
    from hsiloop.inference import structure_prior_from

    occupied = _data(configuration_a(), 1, None)
    prior = structure_prior_from(empty).merged(thesis_priors("table_4_3", "occupant1", ["kp", "td"]))
    with pytest.raises(
        HsiloopError,
        match=r"calibrate: PD: the preliminary fit on D1 failed: its RMS error is \d+ % of the "
        r"measured FRF's",
    ):
        calibrate(
            ClosedLoop(SDOF(), [PD()]),
            prior,
            *occupied,
            rng=1,
            label="PD",
            settings=UpdateSettings(n_tmcmc=500, n_chains=8, n_iterations=2000, burn_in=1000),
        )
    # The PI that made the records fits, in the prior's whitened coordinates, from the same structure posterior.
    prior_pi = structure_prior_from(empty).merged(thesis_priors("table_4_3", "occupant1", ["kp", "ti"]))
    pi = calibrate(
        ClosedLoop(SDOF(), [PI()]),
        prior_pi,
        *occupied,
        rng=1,
        settings=UpdateSettings(n_tmcmc=500, n_chains=8, n_iterations=2000, burn_in=1000),
    )
    assert abs(pi.fit.theta[3] - 33.7) < 2.0 and abs(pi.fit.theta[4] - 0.036) < 0.002


def test_a_collapsed_or_lost_pilot_is_refused_and_a_good_one_kept():
    # The pilot's population starts the chains. Configuration A's PID once collapsed onto one draw 8.4e6 nats
    # below the preliminary fit (a 1e-16 rounding change decided it) and its chains then mixed in a basin of
    # no occupant action (R-hat 1.22); such a pilot is now retried with a narrower reference.
    from hsiloop.inference.tmcmc import TMCMCResult
    from hsiloop.inference.update import _pilot_lost

    rng = np.random.default_rng(3)

    def pilot(samples, log_post):
        n = samples.shape[0]
        return TMCMCResult(("a", "b"), samples, log_post, np.zeros(n), 0.0, 0.1, (0.0, 1.0), (0.3,), n, 0.1)

    good = rng.normal(size=(500, 2))
    assert _pilot_lost(pilot(good, -0.5 * np.sum(good**2, axis=1)), at_fit=0.0) is None
    collapsed = np.repeat(good[:3], [200, 200, 100], axis=0)
    assert "collapsed onto 3 distinct draws of 500" in _pilot_lost(pilot(collapsed, np.zeros(500)), at_fit=0.0)
    far = _pilot_lost(pilot(good, -8.4e6 + 0.0 * good[:, 0]), at_fit=386.0)
    assert far is not None and "lost the mode" in far
    # Within the margin (10 nats plus one per parameter) below the fit: kept.
    assert _pilot_lost(pilot(good, np.full(500, 386.0 - 11.5)), at_fit=386.0) is None


def _gaussian_target(cov):
    """A correlated Gaussian inside wide boxes: the exact posterior is known."""
    dim = cov.shape[0]
    names = [f"x{i}" for i in range(dim)]
    prec = np.linalg.inv(cov)
    prior = JointPrior(names, {n: Uniform(-1e4, 1e4) for n in names})
    return Reparameterised(Target(prior, lambda theta: -0.5 * np.einsum("ni,ij,nj->n", theta, prec, theta)))


def test_pooled_extensions_use_every_kept_draw_and_keep_the_distribution():
    from hsiloop.inference.update import _extension_proposal, _tuned_ratio, _until_converged

    sd = np.array([1.0, 10.0, 100.0])
    cov = 0.8 * np.outer(sd, sd) + 0.2 * np.diag(sd**2)  # correlation 0.8
    target = _gaussian_target(cov)
    rng = np.random.default_rng(5)
    # A first run whose proposal is a tenth of the optimal scale in every direction, started within a tenth of the spread.
    start = rng.multivariate_normal(np.zeros(3), 0.01 * cov, size=16)
    first = metropolis(
        target, start, rng, n_iterations=400, burn_in=200, adapt=False, proposal_covariance=0.01 * cov * 2.38**2 / 3
    )
    ratio = _tuned_ratio(first)
    within = np.mean([np.cov(chain, rowvar=False) for chain in first.samples], axis=0)
    optimal = within * 2.38**2 / 3
    assert ratio == pytest.approx(np.trace(np.linalg.solve(optimal, first.proposal_covariance)) / 3)
    assert np.allclose(_extension_proposal(first, ratio), optimal * ratio)
    assert _extension_proposal(first, None) is first.proposal_covariance  # "fixed": the first run's, as before
    settings = UpdateSettings(
        n_chains=16, n_iterations=400, burn_in=200, max_iterations=20_000, extension_proposal="pooled"
    )
    chains, (_, convergence, _), _ = _until_converged(target, first, rng, settings, "gaussian", None, rng)
    assert convergence.converged, convergence.reasons
    draws = chains.flat()
    # Means within 4 Monte Carlo errors (ESS from the verdict), covariance within 10 % of each entry's scale.
    error = sd / np.sqrt(convergence.min_ess)
    assert np.all(np.abs(draws.mean(axis=0)) < 4 * error)
    assert np.allclose(np.cov(draws, rowvar=False), cov, atol=0.1 * np.outer(sd, sd))


def test_chains_in_separate_modes_do_not_widen_a_pooled_proposal():
    from hsiloop.inference.metropolis import MCMCResult
    from hsiloop.inference.update import _extension_proposal, _tuned_ratio

    rng = np.random.default_rng(0)
    # Two chains 100 sd apart, each with unit spread: the pooled draws' covariance would be ~2500.
    samples = rng.standard_normal((2, 4000, 1)) + np.array([-50.0, 50.0])[:, None, None]
    flat = np.zeros(samples.shape[:2])
    chains = MCMCResult(("x",), samples, flat, flat, np.full(2, 0.3), 4000, 0, 1, 8000, 0.0, np.array([[2.38**2]]))
    ratio = _tuned_ratio(chains)
    assert ratio == pytest.approx(1.0, rel=0.05)  # the proposal is the optimal one for unit spread
    assert _extension_proposal(chains, ratio)[0, 0] == pytest.approx(2.38**2, rel=0.05)
    assert np.cov(chains.flat(), rowvar=False) > 2000.0  # what pooling every draw together would have used
