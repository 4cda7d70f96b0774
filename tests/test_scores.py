"""Predictive scores: the held-out log score and PSIS-LOO, against closed forms, and a proper score against coverage."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal, norm

from hsiloop import HsiloopError
from hsiloop.configurations import configuration_a
from hsiloop.inference import FRFLikelihood
from hsiloop.inference.distributions import TruncatedNormal
from hsiloop.inference.predictive import posterior_predictive
from hsiloop.inference.scores import compare_scores, heldout_score, loo_score, score_difference
from hsiloop.measurements import ImpactTest, estimate_frf, simulate_hits


@pytest.fixture(scope="module")
def hits():
    records = simulate_hits(configuration_a(None), 21, n_hits=3, test=ImpactTest(gain_scatter=0.05))
    return [estimate_frf([h], exponential_tau_s=1.0, force_window_s=0.2).select_peak(15) for h in records]


def _truth(likelihood: FRFLikelihood) -> np.ndarray:
    theta = configuration_a(None).values
    r = likelihood.residuals(theta[None, :])[0]
    return np.concatenate([theta, [np.sqrt(np.mean(r**2))]])


def test_loo_matches_exact_leave_one_out_of_a_conjugate_normal_mean():
    # y_i ~ N(mu, 1), mu ~ N(0, 10^2): the posterior and every leave-one-out predictive are Gaussian in closed form.
    rng = np.random.default_rng(3)
    y = rng.normal(1.3, 1.0, size=40)
    n, prior_var = y.size, 100.0
    post_var = 1.0 / (1.0 / prior_var + n)
    mu = rng.normal(post_var * y.sum(), np.sqrt(post_var), size=(4, 4000))
    pointwise = norm.logpdf(y[None, None, :], loc=mu[..., None], scale=1.0)
    score = loo_score(pointwise)
    var_minus = 1.0 / (1.0 / prior_var + n - 1)
    mean_minus = var_minus * (y.sum() - y)
    exact = norm.logpdf(y, loc=mean_minus, scale=np.sqrt(1.0 + var_minus))
    # 16,000 draws: PSIS's Monte Carlo error on the sum is ~0.01 nats here; 0.05 leaves room.
    assert score.elpd == pytest.approx(exact.sum(), abs=0.05)
    np.testing.assert_allclose(score.pointwise, exact, atol=0.01)
    assert score.se == pytest.approx(np.sqrt(n * np.var(exact)), rel=0.02)
    # p_loo = lpd - elpd_loo, lpd from the full posterior predictive N(post_mean, 1 + post_var): exact here.
    lpd = norm.logpdf(y, loc=post_var * y.sum(), scale=np.sqrt(1.0 + post_var)).sum()
    assert score.p_eff == pytest.approx(lpd - exact.sum(), abs=0.05)
    assert score.max_pareto_k < 0.5 and score.n_bad_pareto_k == 0


def test_heldout_score_of_one_draw_is_the_likelihood_and_with_scatter_the_dense_gaussian(hits):
    plain = FRFLikelihood(configuration_a(None), hits[2:], correlated=False)
    theta = _truth(plain)
    one = np.repeat(theta[None, :], 10, axis=0)
    score = heldout_score(plain, one)
    assert score.elpd == pytest.approx(plain(theta[None, :])[0], rel=1e-10)
    assert score.joint == pytest.approx(score.elpd, rel=1e-10)
    # With the gain: the hit's density is N(model, sigma^2 I + tau^2 c c^T) (c = |H|), an independent dense check.
    scattered = FRFLikelihood(
        configuration_a(None), hits[2:], correlated=False, gain_scatter=TruncatedNormal(0, 0.1, 0, 0.5)
    )
    tau = 0.07
    score = heldout_score(scattered, one, hit_scales=np.full(10, tau))
    predicted = scattered.predict(theta[None, :-1])[0]
    cov = theta[-1] ** 2 * np.eye(predicted.size) + tau**2 * np.outer(predicted, predicted)
    dense = multivariate_normal(predicted, cov).logpdf(scattered.observed)
    assert score.joint == pytest.approx(dense, rel=1e-9)
    assert score.elpd == pytest.approx(dense, rel=1e-9)  # the chain-rule terms of one draw sum to the joint density


def test_a_wrong_model_with_a_wide_band_covers_well_but_scores_clearly_worse(hits):
    likelihood = FRFLikelihood(configuration_a(None), hits[2:], correlated=False)
    truth = _truth(likelihood)
    rng = np.random.default_rng(5)
    right = truth * (1.0 + 0.002 * rng.standard_normal((4000, truth.size)))
    wrong = right.copy()
    wrong[:, 2] *= 1.01  # the stiffness 1 % off: the peak 0.5 % (about its half-power width) too high ...
    wrong[:, 3] *= 5.0  # ... hidden by a noise estimate five times too large, as a bad fit's sigma grows
    cover = {
        name: posterior_predictive(likelihood, draws, rng).coverage
        for name, draws in (("right", right), ("wrong", wrong))
    }
    assert cover["wrong"] >= 0.95 and cover["wrong"] >= cover["right"] - 0.02  # coverage cannot tell them apart ...
    good, bad = heldout_score(likelihood, right), heldout_score(likelihood, wrong)
    diff, se = score_difference(good, bad)
    assert diff > 10.0 and diff > 4.0 * se  # ... the log score can, by many standard errors


@pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::FutureWarning", "ignore:.*inplace.*")
def test_ranking_matches_arviz_compare():
    # arviz.compare ranks by elpd_loo with dse = sqrt(n var(differences)): a peer for the paired differences.
    import arviz as az

    rng = np.random.default_rng(8)
    y = rng.normal(0.0, 1.0, size=30)
    models, idatas = {}, {}
    for name, (shift, scale) in {"right": (0.0, 1.0), "shifted": (0.4, 1.0), "wide": (0.0, 2.0)}.items():
        mu = rng.normal(shift, 0.1, size=(2, 2000))
        ll = norm.logpdf(y[None, None, :], loc=mu[..., None], scale=scale)
        models[name] = loo_score(ll)
        idatas[name] = az.from_dict(posterior={"mu": mu}, log_likelihood={"y": ll})
    table = compare_scores(models)
    peer = az.compare(idatas, ic="loo", method="stacking")
    assert list(table.models) == list(peer.index)
    # ArviZ estimates the draws' relative efficiency from the chains (we take 1 for thinned draws), which moves
    # the Pareto tail's length a little: agreement to 1e-3 nats, far below any difference a verdict reads.
    for name in table.models:
        assert table.elpd[name] == pytest.approx(peer.loc[name, "elpd_loo"], abs=1e-3)
        assert table.difference[name] == pytest.approx(peer.loc[name, "elpd_diff"], abs=1e-3)
        assert table.difference_se[name] == pytest.approx(peer.loc[name, "dse"], rel=1e-3, abs=1e-6)
    assert table.best == "right" and not table.tied_with_best("wide")
    # every pair, not only each model against the best: arviz.compare of the two alone is the peer
    for a in table.models:
        for b in table.models:
            if a == b:
                continue
            pair = az.compare({a: idatas[a], b: idatas[b]}, ic="loo", method="stacking")
            lower = pair.index[1]
            sign = 1.0 if lower == b else -1.0
            diff, se = table.pairwise[a][b]
            assert diff == pytest.approx(sign * pair.loc[lower, "elpd_diff"], abs=1e-3)
            assert se == pytest.approx(pair.loc[lower, "dse"], rel=1e-3, abs=1e-6)


def test_bad_input_is_refused(hits):
    likelihood = FRFLikelihood(
        configuration_a(None), hits[2:], correlated=False, gain_scatter=TruncatedNormal(0, 0.1, 0, 0.5)
    )
    theta = np.repeat(_truth(likelihood)[None, :], 20, axis=0)
    with pytest.raises(HsiloopError, match="needs hit_scales"):
        heldout_score(likelihood, theta)
    with pytest.raises(HsiloopError, match="columns"):
        heldout_score(likelihood, theta[:, :2], hit_scales=np.zeros(20))
    with pytest.raises(HsiloopError, match="shape"):
        loo_score(np.zeros((4, 10)))
    with pytest.raises(HsiloopError, match="non-finite"):
        loo_score(np.full((2, 20, 5), -np.inf))
