"""Scatter between hits: the virtual lab's realism and the likelihood that integrates the hits' gains out."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate
from scipy.stats import multivariate_normal

from hsiloop import HsiloopError
from hsiloop.configurations import configuration_a, configuration_b
from hsiloop.inference import FRFLikelihood
from hsiloop.inference.distributions import TruncatedNormal
from hsiloop.measurements import ImpactTest, estimate_frf, measured_like, simulate_hits

PRIOR = TruncatedNormal(0.0, 0.1, 0.0, 0.5)


@pytest.fixture(scope="module")
def two_hits():
    hits = simulate_hits(configuration_a(None), 5, test=ImpactTest(gain_scatter=0.08))
    return [estimate_frf([h], exponential_tau_s=1.0, force_window_s=0.2).select_peak(12) for h in hits[:2]]


def test_without_scatter_the_virtual_lab_is_unchanged():
    model = configuration_a(None)
    plain = simulate_hits(model, 3)
    zero = simulate_hits(model, 3, test=ImpactTest(gain_scatter=0.0, frequency_drift=0.0))
    assert all(
        np.array_equal(a.responses, b.responses) and np.array_equal(a.force, b.force) for a, b in zip(plain, zero)
    )


def test_gain_scatter_scales_each_hit_and_drift_moves_its_peak():
    model = configuration_b(["P1"])
    hits = simulate_hits(
        model, 11, n_hits=40, test=ImpactTest(gain_scatter=0.08, response_noise=0.0, force_noise_n=0.0)
    )
    gains = np.array([h.metadata["gain"] for h in hits])
    # 40 draws of Normal(1, 0.08): the sample sd within 25 % of 0.08 (chi distribution, 39 dof: sd/0.08 in ~[0.78, 1.22]).
    assert abs(np.mean(gains) - 1.0) < 3 * 0.08 / np.sqrt(40)
    assert 0.06 < np.std(gains, ddof=1) < 0.10
    base = simulate_hits(model, 11, n_hits=2, test=ImpactTest(response_noise=0.0, force_noise_n=0.0))
    scaled = simulate_hits(
        model, 11, n_hits=2, test=ImpactTest(gain_scatter=0.08, response_noise=0.0, force_noise_n=0.0)
    )
    for b, s in zip(base, scaled):
        np.testing.assert_allclose(s.responses, s.metadata["gain"] * b.responses, rtol=1e-9, atol=1e-12)
    drifted = simulate_hits(
        configuration_a(None),
        2,
        n_hits=12,
        test=ImpactTest(frequency_drift=0.01, response_noise=0.0, force_noise_n=0.0),
    )
    peaks = []
    for h in drifted:
        frf = estimate_frf([h], exponential_tau_s=1.0)
        peaks.append(frf.omega_rad_s[np.argmax(np.abs(frf.h1) * (frf.omega_rad_s < 60))])
    # 1 % frequency drift of a 33 rad/s mode: peaks spread by ~0.33 rad/s (lines 0.05 rad/s apart at 20 s records).
    assert 0.15 < np.std(peaks, ddof=1) < 0.6


def test_measured_like_records_are_cleaned_delayed_and_cut():
    test = measured_like()
    assert test.gain_scatter == 0.08 and test.delay_s == 0.003
    hit = simulate_hits(configuration_a(None), 4, n_hits=1, test=test)[0]
    t = np.arange(hit.force.size) / hit.sampling_rate_hz
    before = t < test.pretrigger_s - test.zero_before_impact_s
    after = t >= test.cutoff_s
    assert np.all(hit.force[before] == 0) and np.all(hit.responses[:, before] == 0)
    assert np.all(hit.force[after] == 0) and np.all(hit.responses[:, after] == 0)
    assert np.any(hit.responses[0, (t > test.cutoff_s - 1.0) & (t < test.cutoff_s)] != 0)  # cut while still ringing
    # The delay is a phase lag omega * delay between the channels.
    clean = ImpactTest(response_noise=0.0, force_noise_n=0.0)
    plain = estimate_frf(simulate_hits(configuration_a(None), 4, n_hits=1, test=clean), exponential_tau_s=1.0)
    lagged = estimate_frf(
        simulate_hits(
            configuration_a(None), 4, n_hits=1, test=ImpactTest(response_noise=0.0, force_noise_n=0.0, delay_s=0.003)
        ),
        exponential_tau_s=1.0,
    )
    band = (plain.omega_rad_s > 20) & (plain.omega_rad_s < 50)
    phase = np.angle(lagged.h1[band] / plain.h1[band])
    np.testing.assert_allclose(phase, -plain.omega_rad_s[band] * 0.003, atol=0.01)
    with pytest.raises(HsiloopError, match="measured_like: ImpactTest has no setting 'gain'"):
        measured_like(gain=0.1)
    with pytest.raises(HsiloopError, match="gain_scatter: at most 0.3"):
        ImpactTest(gain_scatter=0.5)


def _drift_column(likelihood, model_theta):
    """d/d delta of the transformed H(s / (1 + delta)), by a forward-backward difference of another step (1e-6)."""
    s = likelihood.observation_s
    up = likelihood._transform(likelihood.model.evaluate(s / (1 + 1e-6), model_theta[None], check=False))
    down = likelihood._transform(likelihood.model.evaluate(s / (1 - 1e-6), model_theta[None], check=False))
    return likelihood._layout((up - down) / 2e-6)[0]


def _lab_drifted(model, theta, s, delta, eps):
    """H at ``s`` with the virtual lab's own drift of a hit (``_drifted``: numpy's roots and poly of the polynomials)."""
    from hsiloop.measurements.virtual_lab import _drifted

    num, den = _drifted(*model.polynomials(theta), 1.0 + delta, 1.0 + eps)
    return np.polyval(num, s) / np.polyval(den, s)


def _decay_column(likelihood, model_theta):
    """d/d of the transformed drifted H in the decay drift, by a central difference of another step.

    ``decay_form="shift"``: H(s + Delta), step 1e-4 rad/s. ``"scale"``: the virtual lab's root scaling, step 1e-4.
    """
    s = likelihood.observation_s
    if likelihood.decay_form == "shift":
        up, down = (likelihood.model.evaluate(s + h, model_theta[None], check=False) for h in (1e-4, -1e-4))
    else:
        up, down = (_lab_drifted(likelihood.model, model_theta, s, 0.0, h)[None] for h in (1e-4, -1e-4))
    return likelihood._layout((likelihood._transform(up) - likelihood._transform(down)) / 2e-4)[0]


def _dense(likelihood, theta, tau, kappa=0.0, nu=0.0):
    """log N(r; 0, sigma^2 R_h + tau^2 c c^T + kappa^2 d d^T + nu^2 e e^T) summed over hits, from dense matrices."""
    model_theta, sigma = theta[:-1], theta[-1]
    r = likelihood._layout(likelihood.residuals(model_theta[None]))[0]
    pred = likelihood._layout(likelihood.predict(model_theta[None]))[0]
    c = np.ones_like(pred) if likelihood.error == "log_magnitude" else pred
    d = _drift_column(likelihood, model_theta) if kappa else np.zeros_like(pred)
    total = 0.0
    for k, hit in enumerate(likelihood._hits):
        size = hit.stop - hit.start
        R = likelihood._blocks[k][1] @ likelihood._blocks[k][1].T if likelihood.correlated else np.eye(size)
        S = sigma**2 * R + tau**2 * np.outer(c[hit], c[hit]) + kappa**2 * np.outer(d[hit], d[hit])
        if nu:
            e = _decay_column(likelihood, model_theta)
            S = S + nu**2 * np.outer(e[hit], e[hit])
        if likelihood.correlated:  # near-singular window correlations: a dense Cholesky, not scipy's eigen-cutoff
            chol = np.linalg.cholesky(S)
            z = np.linalg.solve(chol, r[hit])
            total += -0.5 * z @ z - np.sum(np.log(np.diag(chol))) - 0.5 * size * np.log(2 * np.pi)
        else:
            total += multivariate_normal(np.zeros(size), S).logpdf(r[hit])
    return total


@pytest.mark.parametrize("error", ["magnitude", "log_magnitude", "complex"])
@pytest.mark.parametrize("correlated", [False, True])
def test_scatter_likelihood_is_the_dense_gaussian_and_its_prior_integral(two_hits, error, correlated):
    likelihood = FRFLikelihood(configuration_a(None), two_hits, error, correlated=correlated, gain_scatter=PRIOR)
    sigma = 0.01 if error == "log_magnitude" else 2e-4
    theta = np.array([350.8 * 1.01, 28.9, 383e3 * 1.01, sigma])
    taus = np.array([0.05, 0.0])
    rows = np.repeat(theta[None], 2, axis=0)
    conditional = likelihood.conditional(rows, taus)
    # Sherman-Morrison and the determinant lemma against dense matrices: the correlated case is
    # limited by the window correlation's condition number (~1e8), the dense path's round-off.
    dense = np.array([_dense(likelihood, theta, t) for t in taus])
    np.testing.assert_allclose(conditional, dense, atol=1e-4 if correlated else 1e-9, rtol=0)
    # The pointwise terms (sequential conditionals) sum to the total exactly.
    np.testing.assert_allclose(likelihood.pointwise(rows, taus).sum(axis=1), conditional, atol=1e-9)
    # The marginal over tau: 64 prior quantiles against adaptive quadrature of the prior integral.
    marginal = likelihood(theta[None])[0]
    peak = conditional[1]
    value, _ = integrate.quad(
        lambda t: (
            np.exp(likelihood.conditional(theta[None], np.array([t]))[0] - peak)
            * np.exp(PRIOR.log_pdf(np.array([t]))[0])
        ),
        0.0,
        0.5,
        points=[0.01, 0.05, 0.1],
        limit=200,
    )
    assert abs(marginal - (peak + np.log(value))) < 2e-3


def test_scatter_draws_follow_the_conditional_posterior(two_hits):
    likelihood = FRFLikelihood(configuration_a(None), two_hits, gain_scatter=PRIOR, n_scatter_nodes=64)
    theta = np.array([350.8, 28.9, 383e3, 2e-4])
    grid = np.linspace(1e-5, 0.5, 20001)
    log_post = likelihood.conditional(np.repeat(theta[None], grid.size, 0), grid) + PRIOR.log_pdf(grid)
    weights = np.exp(log_post - log_post.max())
    exact_mean = np.sum(grid * weights) / np.sum(weights)
    draws = likelihood.scatter_draws(np.random.default_rng(3), np.repeat(theta[None], 20000, 0))
    # Monte Carlo error of the mean of 20,000 draws is ~sd/141; the quantile cells add a little more.
    assert abs(np.mean(draws) - exact_mean) < 0.05 * exact_mean
    assert abs(likelihood.scatter_mean(theta[None])[0] - exact_mean) < 0.03 * exact_mean


DRIFT = TruncatedNormal(0.0, 0.005, 0.0, 0.05)


@pytest.mark.parametrize("error", ["magnitude", "complex"])
@pytest.mark.parametrize("correlated", [False, True])
def test_gain_and_drift_likelihood_is_the_dense_gaussian(two_hits, error, correlated):
    likelihood = FRFLikelihood(  # the linear-Gaussian algebra, at the first-order expansion it is exact for
        configuration_a(None),
        two_hits,
        error,
        correlated=correlated,
        gain_scatter=PRIOR,
        frequency_drift=DRIFT,
        drift_expansion="first_order",
    )
    assert likelihood.effects == ("gain_scatter", "frequency_drift")
    theta = np.array([350.8 * 1.01, 28.9, 383e3 * 1.01, 2e-4])
    scales = np.array([[0.05, 0.002], [0.0, 0.004], [0.05, 0.0]])
    rows = np.repeat(theta[None], 3, axis=0)
    conditional = likelihood.conditional(rows, scales)
    dense = np.array([_dense(likelihood, theta, t, k) for t, k in scales])
    # Rank-two Woodbury against dense matrices. Independent errors: limited by the two drift columns'
    # different difference steps (1e-5 against 1e-6, ~1e-7 nats); correlated: by the dense path's round-off
    # with a window correlation of condition number ~1e8 (the gain-only test's bound, scaled to the larger terms).
    np.testing.assert_allclose(conditional, dense, atol=5e-4 if correlated else 1e-6, rtol=0)
    # Point by point (a Kalman filter on the hit's two effects), the terms sum to the total.
    np.testing.assert_allclose(likelihood.pointwise(rows, scales).sum(axis=1), conditional, atol=1e-8)


def test_gain_and_drift_marginal_is_the_prior_integral(two_hits):
    likelihood = FRFLikelihood(
        configuration_a(None), two_hits, correlated=False, gain_scatter=PRIOR, frequency_drift=DRIFT
    )
    theta = np.array([350.8 * 1.003, 28.9, 383e3 * 1.01, 3e-4])
    one = theta[None]
    peak = likelihood.conditional(one, np.array([[0.05, 0.003]]))[0]

    def density(x):  # vectorised over the cubature's points (n, 2): (gain scatter, frequency drift)
        rows = np.repeat(one, x.shape[0], axis=0)
        return np.exp(likelihood.conditional(rows, x) - peak + PRIOR.log_pdf(x[:, 0]) + DRIFT.log_pdf(x[:, 1]))

    # Adaptive cubature (Genz-Malik), vectorised: the same integral as dblquad point by point, in 2 s instead of 200.
    result = integrate.cubature(density, [0.0, 0.0], [0.5, 0.05], rtol=1e-6, atol=1e-12)
    assert result.status == "converged" and result.error < 1e-5 * result.estimate
    value = result.estimate
    # 256 scrambled Sobol points of the priors' quantile square against adaptive quadrature of the double integral.
    assert abs(likelihood(one)[0] - (peak + np.log(value))) < 2e-2


def test_drift_draws_follow_a_drifting_structure(two_hits):
    """Hits that drift by 0.4 %: the drift scale's draws sit well away from zero, the gain alone cannot explain them."""
    hits = simulate_hits(
        configuration_a(None),
        12,
        n_hits=4,
        test=ImpactTest(frequency_drift=0.004, response_noise=0.0005, force_noise_n=0.1),
    )
    obs = [estimate_frf([h], exponential_tau_s=1.0, force_window_s=0.2).select_peak(12) for h in hits]
    both = FRFLikelihood(configuration_a(None), obs, correlated=False, gain_scatter=PRIOR, frequency_drift=DRIFT)
    gain = FRFLikelihood(configuration_a(None), obs, correlated=False, gain_scatter=PRIOR)
    theta = np.concatenate([configuration_a(None).values, [1e-4]])[None]
    mean = both.scatter_mean(theta)[0]
    assert 0.0015 < mean[1] < 0.012
    assert both(theta)[0] > gain(theta)[0] + 10.0  # the drift model explains the records far better
    draws = both.scatter_draws(np.random.default_rng(1), np.repeat(theta, 4000, 0))
    assert draws.shape == (4000, 2) and np.all(draws >= 0)
    assert abs(np.mean(draws[:, 1]) - mean[1]) < 0.1 * mean[1]


DECAY = TruncatedNormal(0.0, 0.05, 0.0, 0.5)


@pytest.mark.parametrize("decay_form", ["scale", "shift"])
@pytest.mark.parametrize("error", ["magnitude", "complex"])
def test_gain_frequency_and_decay_drift_likelihood_is_the_dense_gaussian(two_hits, error, decay_form):
    likelihood = FRFLikelihood(
        configuration_a(None),
        two_hits,
        error,
        correlated=False,
        gain_scatter=PRIOR,
        frequency_drift=DRIFT,
        decay_drift=DECAY,
        drift_expansion="first_order",
        decay_form=decay_form,
    )
    assert likelihood.effects == ("gain_scatter", "frequency_drift", "decay_drift")
    theta = np.array([350.8 * 1.01, 28.9, 383e3 * 1.01, 2e-4])
    scales = np.array([[0.05, 0.002, 0.03], [0.0, 0.004, 0.0], [0.05, 0.0, 0.1]])
    rows = np.repeat(theta[None], 3, axis=0)
    conditional = likelihood.conditional(rows, scales)
    dense = np.array([_dense(likelihood, theta, t, k, n) for t, k, n in scales])
    # Rank-three Woodbury (cofactors) against dense matrices; the columns' difference steps differ (~1e-7 nats).
    np.testing.assert_allclose(conditional, dense, atol=1e-5, rtol=0)
    np.testing.assert_allclose(likelihood.pointwise(rows, scales).sum(axis=1), conditional, atol=1e-8)
    draws = likelihood.scatter_draws(np.random.default_rng(0), rows)
    assert draws.shape == (3, 3) and np.all(draws >= 0)


@pytest.mark.parametrize("error", ["magnitude", "complex"])
def test_draws_evaluated_in_blocks_are_the_draws_evaluated_at_once(two_hits, error):
    # The blocks of draws (cache-sized, _NODE_BLOCK and _DRAW_BLOCK) must leave every draw's arithmetic as it is:
    # any block size gives bit for bit the same values, where a coupling between draws would show at once.
    likelihood = FRFLikelihood(
        configuration_a(None), two_hits, error, gain_scatter=PRIOR, frequency_drift=DRIFT, decay_drift=DECAY
    )
    rng = np.random.default_rng(3)
    theta = np.array([350.8, 28.9, 383e3, 2e-4]) * np.exp(0.02 * rng.standard_normal((150, 4)))
    theta[7, 2] = -1.0  # an invalid draw among them
    defaults = FRFLikelihood._NODE_BLOCK, FRFLikelihood._DRAW_BLOCK
    values = {}
    for node_block, draw_block in ((10**6, 10**6), (7, 5), defaults):
        likelihood._NODE_BLOCK, likelihood._DRAW_BLOCK = node_block, draw_block  # on this instance only
        values[node_block, draw_block] = (likelihood(theta), likelihood.scatter_mean(theta))
    reference = values[10**6, 10**6]
    assert np.isneginf(reference[0][7]) and np.isfinite(np.delete(reference[0], 7)).all()
    for total, mean in values.values():
        np.testing.assert_array_equal(total, reference[0])
        np.testing.assert_array_equal(mean, reference[1])


def test_the_peak_drift_doubt_separates_drifting_hits_from_noise():
    from hsiloop.study.doubts import PEAK_DRIFT_LIMIT, peak_drift

    def spread(test):
        hits = simulate_hits(configuration_a(None), 7, n_hits=5, test=test)
        return peak_drift([estimate_frf([h], exponential_tau_s=1.0, force_window_s=0.2).select_peak(25) for h in hits])

    assert spread(ImpactTest()) < 0.3 * PEAK_DRIFT_LIMIT  # noise alone: ~0.005 per mille
    assert (
        spread(measured_like(frequency_drift=0.0, damping_drift=0.0)) < 0.3 * PEAK_DRIFT_LIMIT
    )  # a gain moves no peak
    assert spread(measured_like()) > 2 * PEAK_DRIFT_LIMIT  # 0.2 % drift
    assert peak_drift([]) is None


@pytest.mark.parametrize("error", ["magnitude", "log_magnitude", "complex"])
def test_a_free_gain_profiles_each_hit_s_gain_out_of_the_residuals(two_hits, error):
    # Exact model FRFs at two hits' points, scaled by gains of their own: with each hit's gain free
    # the residuals vanish, while the plain residuals show the gains.
    from dataclasses import replace

    model = configuration_a(None)
    theta = np.array([[350.8, 28.9, 383000.0]])
    exact = [replace(o, values=model.evaluate(o.s, theta)[0], noise_covariance=None) for o in two_hits]
    scaled = [replace(o, values=g * o.values) for o, g in zip(exact, (0.74, 1.13))]
    free = FRFLikelihood(model, scaled, error, free_gain=True)
    plain = FRFLikelihood(model, scaled, error)
    size = np.max(np.abs(plain.observed))
    assert np.max(np.abs(free.residuals(theta))) < 1e-9 * size
    assert np.max(np.abs(plain.residuals(theta))) > 0.05 * size
    # For a wrong model, no gain (offset) per hit does better than the profiled one.
    wrong = theta * np.array([[1.0, 1.3, 1.02]])
    best = np.sum(free.residuals(wrong) ** 2)
    y, p = plain.observed, plain.predict(wrong)[0]
    n1, n2 = (o.values.size for o in scaled)
    if error == "complex":  # residuals [re of both hits, im of both hits]
        columns = [np.r_[0:n1, n1 + n2 : 2 * n1 + n2], np.r_[n1 : n1 + n2, 2 * n1 + n2 : 2 * (n1 + n2)]]
    else:
        columns = [np.arange(n1), np.arange(n1, n1 + n2)]
    for g in np.linspace(0.5, 1.5, 41):
        moved = p.copy()
        for c in columns[:1]:  # the first hit's gain moved, the second's at its best
            moved[c] = p[c] + np.log(g) if error == "log_magnitude" else g * p[c]
        for c in columns[1:]:
            moved[c] = y[c] - free.residuals(wrong)[0][c]
        assert np.sum((y - moved) ** 2) >= best * (1 - 1e-12)
    with pytest.raises(HsiloopError, match="free_gain"):
        free(np.column_stack([theta, [[1e-3]]]))


def _exact_drift_marginal(model, observation, theta, sigma, tau, kappa, nu, decay_form="shift"):
    """log p(y | theta) of one hit with its drifts integrated on an adaptive grid, its gain exactly.

    The exact model (1 + g) H_drifted(s) with g ~ N(0, tau), delta ~ N(0, kappa), the decay drift ~ N(0, nu):
    H(s / (1 + delta) + Delta) (``"shift"``) or the virtual lab's own drifted polynomials (``"scale"``). Given
    the drifts the gain is linear, so y ~ N(t, sigma^2 I + tau^2 t t^T); the drifts by a 61 x 61 grid of +-7
    local standard deviations about their mode.
    """
    from scipy.optimize import minimize

    y = np.abs(observation.values)

    def log_joint(z):
        if decay_form == "shift":
            t = np.abs(model.evaluate(observation.s / (1 + z[0] * kappa) + z[1] * nu, theta))
        else:
            t = np.abs(_lab_drifted(model, theta, observation.s, z[0] * kappa, z[1] * nu))
        cov = sigma**2 * np.eye(t.size) + tau**2 * np.outer(t, t)
        return multivariate_normal(t, cov).logpdf(y) - 0.5 * z @ z - np.log(2 * np.pi)

    best = min(
        (
            minimize(lambda z: -log_joint(z), z0, method="Nelder-Mead", options={"xatol": 1e-9, "fatol": 1e-9})
            for z0 in ([0.0, 0.0], [1.0, 1.0], [-1.0, 1.0])
        ),
        key=lambda r: r.fun,
    )
    h = 1e-4
    hess = np.array(
        [
            [
                -(
                    log_joint(best.x + h * (np.eye(2)[i] + np.eye(2)[j]))
                    - log_joint(best.x + h * (np.eye(2)[i] - np.eye(2)[j]))
                    - log_joint(best.x - h * (np.eye(2)[i] - np.eye(2)[j]))
                    + log_joint(best.x - h * (np.eye(2)[i] + np.eye(2)[j]))
                )
                / (4 * h * h)
                for j in range(2)
            ]
            for i in range(2)
        ]
    )
    sd = np.sqrt(np.diag(np.linalg.inv(hess)))
    grid = np.linspace(-7.0, 7.0, 61)
    values = np.array([[log_joint(best.x + sd * np.array([a, b])) for b in grid] for a in grid])
    top = values.max()
    return top + np.log(np.exp(values - top).sum() * (grid[1] - grid[0]) ** 2 * sd[0] * sd[1])


@pytest.mark.parametrize(
    ("damping", "decay_form"), [(12.7, "shift"), (28.0, "shift"), (12.7, "scale"), (28.0, "scale")]
)
def test_recentred_drifts_match_the_exact_integral_where_first_order_misses(damping, decay_form):
    # A measured-like hit on configuration A's lightly damped structure, with a 1 s window: at 4e-6
    # noise, a 0.1 % frequency and a 0.01 rad/s (shift) or 25 % (scale, of the 0.02-0.04 rad/s decay
    # rate) decay drift are far from linear. The exact integral above is what the likelihood
    # approximates; first order misses it by more than a nat, the recentred form (exact at each
    # hit's likely drifts) must come within 0.01.
    hit = simulate_hits(configuration_a(None), 100, n_hits=2, test=measured_like())[1]  # drifted by -0.17 %
    observation = estimate_frf([hit], exponential_tau_s=1.0, force_window_s=0.2).select_peak(25)
    model = configuration_a(None)
    theta = np.array([355.0, damping, 355.0 * (2 * np.pi * 5.2487) ** 2])
    priors = {
        "gain_scatter": PRIOR,
        "frequency_drift": TruncatedNormal(0.0, 0.005, 0.0, 0.05),
        "decay_drift": TruncatedNormal(0.0, 0.05, 0.0, 0.5)
        if decay_form == "shift"
        else TruncatedNormal(0.0, 0.1, 0.0, 0.9),
    }
    scales = np.array([[0.05, 0.001, 0.01 if decay_form == "shift" else 0.25]])
    sigma = 4e-6
    exact = _exact_drift_marginal(model, observation, theta, sigma, *scales[0], decay_form=decay_form)
    errors = {}
    for expansion in ("first_order", "recentred"):
        likelihood = FRFLikelihood(
            model,
            [observation],
            "magnitude",
            correlated=False,
            drift_expansion=expansion,
            decay_form=decay_form,
            **priors,
        )
        row = np.r_[theta, sigma][None, :]
        errors[expansion] = float(likelihood.conditional(row, scales)[0]) - exact
        # The recentred form is the same linear-Gaussian algebra: its points' terms sum to the total.
        np.testing.assert_allclose(likelihood.pointwise(row, scales).sum(axis=1), likelihood.conditional(row, scales))
    assert abs(errors["recentred"]) < 0.01, errors
    assert abs(errors["first_order"]) > 1.0, errors  # the check can tell the two apart


def test_a_free_gain_stays_within_its_bound(two_hits):
    from dataclasses import replace

    from hsiloop.inference.likelihood import MAX_FREE_GAIN

    model = configuration_a(None)
    theta = np.array([[350.8, 28.9, 383000.0]])
    exact = replace(two_hits[0], values=3.0 * model.evaluate(two_hits[0].s, theta)[0], noise_covariance=None)
    free = FRFLikelihood(model, [exact], "magnitude", free_gain=True)
    assert free.hit_gains(theta)[0, 0] == pytest.approx(MAX_FREE_GAIN)
    # The residual keeps what the bound leaves of the level's error: 3 / 1.5 = 2 times the model.
    np.testing.assert_allclose(free.residuals(theta)[0], (3.0 - MAX_FREE_GAIN) * np.abs(exact.values) / 3.0)


def test_the_benchmarks_runaway_point_is_not_a_likelihood_peak():
    # Configuration A with the thesis' PI on measured-like records (the model-selection benchmark's PI_100):
    # all 16 chains of the PI candidate ended at this point (m 445 kg, k 446 kN/m, kp 4.7, ti 1.2 ms), with
    # log-likelihood +1.2e16 against 1188 at the truth, and R-hat 5.7. Its value is -5.2e6.
    from hsiloop import PI, SDOF, ClosedLoop
    from hsiloop.configurations import CONFIGURATION_A_STRUCTURE

    truth = ClosedLoop(SDOF(**CONFIGURATION_A_STRUCTURE), [PI(kp=33.7, ti=0.036)])
    hits = simulate_hits(truth, rng=10_100, n_hits=5, test=measured_like())
    records = [estimate_frf([h], exponential_tau_s=1.0, force_window_s=0.2).select_peak(25) for h in hits]
    from hsiloop.inference import UpdateSettings
    from hsiloop.inference.update import _likelihoods

    runaway = np.array([445.2771, 108.04179, 446401.1, 4.663844, 1.2481357e-3, 7.508732e-6])
    near_truth = np.array([350.1, 29.36, 380757.7, 33.63, 0.0328, 6e-6])
    settings = UpdateSettings(between_hits="gain_and_drift", noise_floor=1e-3)
    # calibrate's own calibration likelihood today (D1 + D2, its between-hit priors from the settings): the
    # point is no peak of it either.
    today = _likelihoods(
        ClosedLoop(SDOF(), [PI()]), records[0], records[1:4], records[4:], settings, "magnitude", True
    )[1]
    assert today.decay_form == "scale"
    value = today(np.vstack([runaway, near_truth]))
    assert np.isfinite(value).all() and value[0] < value[1] - 1e5
    # The one the benchmark ran then (a decay shift in rad/s), against which the digits below were computed.
    likelihood = FRFLikelihood(
        ClosedLoop(SDOF(), [PI()]),
        records[:4],
        "magnitude",
        require_stable=False,
        gain_scatter=PRIOR,
        frequency_drift=TruncatedNormal(0.0, 0.005, 0.0, 0.05),
        decay_drift=TruncatedNormal(0.0, 0.05, 0.0, 0.5),
        decay_form="shift",
        noise_floor=1e-3,
    )
    value = likelihood(np.vstack([runaway, near_truth]))
    assert np.isfinite(value).all() and value[0] < value[1] - 1e5
    # The total at given scales against the dense per-hit Gaussians evaluated with mpmath at 60 digits at this
    # point (as the 50-digit test below does for synthetic hits): -5165139.1835.
    scales = np.array([[0.08, 0.002, 0.3]])
    assert likelihood.conditional(runaway[None], scales)[0] == pytest.approx(-5165139.1835, rel=1e-9)
    # Near the data the point-by-point terms (LOO's) sum to the same total. (Far from it, where the effects
    # explain a huge misfit, the filter's terms lose their digits: pointwise's docstring.)
    np.testing.assert_allclose(
        likelihood.pointwise(near_truth[None], scales).sum(),
        likelihood.conditional(near_truth[None], scales),
        rtol=1e-9,
    )


@pytest.mark.parametrize("case", ["typical", "huge misfit nearly explained", "nearly collinear effects"])
def test_the_hits_effects_integral_holds_its_digits_against_50_digit_arithmetic(two_hits, case):
    # The model-selection benchmark's PI chains sat at a point where hit 0 misfit by |w|^2 / sigma^2 = 5e19 and
    # its three drift columns explained all but a little of it; the expanded Woodbury form (|w|^2 - B^T (D^-1 +
    # A)^-1 B, with a 3x3 inverse of condition 1e9) lost every digit and gave +1.2e16 where the value is -5e6.
    # Each hit's log N(w_h; 0, sigma^2 I + V_h D V_h^T), our QR-projected form against mpmath at 50 digits.
    import mpmath

    likelihood = FRFLikelihood(
        configuration_a(None),
        two_hits,
        "magnitude",
        gain_scatter=PRIOR,
        frequency_drift=DRIFT,
        decay_drift=TruncatedNormal(0.0, 0.5, 0.0, 5.0),
    )
    rng = np.random.default_rng(7)
    n, sigma = likelihood.n_points, 1e-5
    v = rng.normal(size=(n, 3)) * np.array([1e-3, 1e-1, 1e-4])
    effects = np.array([0.05, 0.002, 0.3])
    if case != "typical":
        v = v * 1e6
    if case == "nearly collinear effects":
        v[:, 2] = v[:, 1] * 1e-3 * (1 + 1e-7 * rng.normal(size=n))
    w = v @ effects * (1e3 if case != "typical" else 1.0) + sigma * rng.normal(size=n)
    scales = np.array([0.08, 0.003, 0.5])
    unexplained, p, g = likelihood._projected(w[None], [v[None, :, i] for i in range(3)], np.array([sigma]))
    ours = float(
        likelihood._base(w[None], 0.0, np.array([sigma]), unexplained)[0]
        + likelihood._scatter_terms(p, g, scales[None, None, :])[0, 0]
    )
    mpmath.mp.dps = 50
    exact = mpmath.mpf(0)
    for hit in likelihood._hits:
        vh = mpmath.matrix(v[hit].tolist())
        cov = (
            mpmath.eye(vh.rows) * mpmath.mpf(sigma) ** 2 + vh * mpmath.diag([mpmath.mpf(x) ** 2 for x in scales]) * vh.T
        )
        chol = mpmath.cholesky(cov)
        z = mpmath.lu_solve(chol, mpmath.matrix(w[hit].tolist()))
        exact += -sum(zi**2 for zi in z) / 2 - sum(mpmath.log(chol[i, i]) for i in range(vh.rows))
        exact -= vh.rows * mpmath.log(2 * mpmath.pi) / 2
    # 1e-8: |w| / sigma reaches 1e11 in the harder cases, so the float64 inputs' own rounding moves the exact
    # value by about that share. The expanded form gave +5.2e5 (exact -1.19e6) in the second case and -1.7e20
    # (exact -1.08e6) in the third.
    assert ours == pytest.approx(float(exact), rel=1e-8, abs=1e-6)


@pytest.mark.parametrize("occupant", ["PI", "PID", "body", "body2", "mass", "configuration B"])
def test_the_scaled_decay_drift_is_the_virtual_labs_own(occupant):
    # decay_form="scale" evaluates the model from its roots with their real parts scaled; the virtual lab
    # drifts a hit by numpy's roots and poly of the polynomials. The two must agree to rounding (relative
    # 1e-12: roots of polynomials of degree <= 8 in double precision, well conditioned here), and with no
    # drift the roots must give the model's own FRF.
    from hsiloop import PI, PID, SDOF, ClosedLoop, Mass, SDOFBody, TwoDOFBody
    from hsiloop.configurations import CONFIGURATION_A_STRUCTURE

    occupants = {
        "PI": PI(kp=33.7, ti=0.036),
        "PID": PID(kp=250.0, td=0.07, ti=0.02),
        "body": SDOFBody.from_modal(75.0, 5.0, 0.4),
        "body2": TwoDOFBody(m1=62.0, c1=2300.0, k1=1.1e5, m2=19.0, c2=145.0, k2=1.43e4),
        "mass": Mass(m=75.0),
    }
    if occupant == "configuration B":
        model = configuration_b(["P1", "P2"])
    else:
        model = ClosedLoop(SDOF(**CONFIGURATION_A_STRUCTURE), [occupants[occupant]])
    hit = simulate_hits(model, 3, n_hits=1, test=measured_like())[0]
    observation = estimate_frf([hit], exponential_tau_s=1.0, force_window_s=0.2).select_peak(25)
    likelihood = FRFLikelihood(model, [observation], "complex", decay_drift=TruncatedNormal(0.0, 0.1, 0.0, 0.9))
    theta = np.asarray(model.values)
    s, zero = observation.s, np.zeros(observation.s.size)
    np.testing.assert_allclose(likelihood._drifted(theta[None], s, zero, zero)[0], model.evaluate(s, theta), rtol=1e-12)
    for delta, eps in ((0.003, 0.05), (-0.002, -0.3)):
        lab = _lab_drifted(model, theta, s, delta, eps)
        shared = likelihood._drifted(theta[None], s, zero + delta, zero + eps)[0]
        own = likelihood._drifted(theta[None], s, np.full((1, s.size), delta), np.full((1, s.size), eps))[0]
        np.testing.assert_allclose(shared, lab, rtol=1e-12)
        np.testing.assert_allclose(own, lab, rtol=1e-12)
    with pytest.raises(HsiloopError, match="decay_form must be 'scale' or 'shift'"):
        FRFLikelihood(model, [observation], decay_form="relative")
