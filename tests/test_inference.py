"""Priors, likelihood, samplers and diagnostics against closed forms."""

from __future__ import annotations

import re

import numpy as np
import pytest
import scipy.stats as st

from hsiloop import PI, SDOF, ClosedLoop, HsiloopError
from hsiloop.configurations import configuration_a
from hsiloop.inference import (
    FRFLikelihood,
    Gamma,
    InverseGamma,
    JointPrior,
    Normal,
    Target,
    Uniform,
    geweke_z,
    load_netcdf,
    metropolis,
    natural_frequency_prior,
    posterior_to_prior,
    preliminary_fit,
    save_netcdf,
    sigma_prior_scale,
    spectral_density_at_zero,
    summarize,
    thesis_priors,
    tmcmc,
    to_inference_data,
)
from hsiloop.measurements import ImpactTest, estimate_frf, simulate_hits


# ----------------------------------------------------------------- a linear-Gaussian problem
class LinearGaussian:
    """y = X theta + e, e ~ N(0, s^2 I), theta ~ N(m0, S0): posterior and evidence in closed form."""

    def __init__(self, rng, dim=3, n=40, noise=0.5):
        self.x = rng.normal(size=(n, dim))
        self.theta_true = rng.normal(size=dim)
        self.noise = noise
        self.y = self.x @ self.theta_true + noise * rng.normal(size=n)
        self.m0, self.s0 = np.zeros(dim), 4.0 * np.eye(dim)
        precision = np.linalg.inv(self.s0) + self.x.T @ self.x / noise**2
        self.cov = np.linalg.inv(precision)
        self.mean = self.cov @ (self.x.T @ self.y / noise**2)
        self.log_z = st.multivariate_normal(
            self.x @ self.m0, self.x @ self.s0 @ self.x.T + noise**2 * np.eye(n)
        ).logpdf(self.y)

    def __call__(self, theta):
        r = self.y[None, :] - theta @ self.x.T
        return -0.5 * np.sum(r * r, axis=1) / self.noise**2 - self.y.size * np.log(self.noise * np.sqrt(2 * np.pi))

    def target(self):
        names = [f"t{i}" for i in range(self.m0.size)]
        return Target(JointPrior(names, {n: Normal(0.0, 2.0) for n in names}), self)


def test_tmcmc_matches_the_conjugate_posterior_and_evidence():
    problem = LinearGaussian(np.random.default_rng(3))
    result = tmcmc(problem.target(), 1, n_samples=4000)
    # Monte Carlo error of a mean from N correlated draws: a few sd / sqrt(N_eff).
    se = np.sqrt(np.diag(problem.cov) / 1000)
    np.testing.assert_allclose(result.samples.mean(axis=0), problem.mean, atol=4 * se.max())
    np.testing.assert_allclose(
        np.cov(result.samples, rowvar=False), problem.cov, rtol=0.15, atol=0.1 * np.abs(problem.cov).max()
    )
    assert abs(result.log_evidence - problem.log_z) < 0.3


def test_metropolis_matches_the_conjugate_posterior():
    problem = LinearGaussian(np.random.default_rng(4))
    target = problem.target()
    start = np.random.default_rng(0).multivariate_normal(problem.mean, problem.cov, size=20)
    result = metropolis(target, start, 2, n_iterations=6000, burn_in=1000)
    flat = result.flat()
    summaries, convergence, _ = summarize(result.samples, result.names)
    ess = min(s.ess_bulk for s in summaries)
    se = np.sqrt(np.diag(problem.cov) / ess)
    np.testing.assert_allclose(flat.mean(axis=0), problem.mean, atol=4 * se.max())
    np.testing.assert_allclose(np.cov(flat, rowvar=False), problem.cov, rtol=0.1, atol=0.05 * np.abs(problem.cov).max())
    assert convergence.converged, convergence.reasons
    assert 0.15 < result.acceptance_rate.mean() < 0.45


def test_samplers_are_reproducible_from_a_seed():
    problem = LinearGaussian(np.random.default_rng(5))
    a = tmcmc(problem.target(), 7, n_samples=500)
    b = tmcmc(problem.target(), 7, n_samples=500)
    np.testing.assert_array_equal(a.samples, b.samples)
    start = np.zeros((4, 3))
    m1 = metropolis(problem.target(), start, 9, n_iterations=300, burn_in=100)
    m2 = metropolis(problem.target(), start, 9, n_iterations=300, burn_in=100)
    np.testing.assert_array_equal(m1.samples, m2.samples)


def test_tmcmc_survives_log_likelihoods_far_below_exp_underflow():
    problem = LinearGaussian(np.random.default_rng(6))
    shifted = lambda theta: problem(theta) - 5000.0
    names = ["t0", "t1", "t2"]
    result = tmcmc(Target(JointPrior(names, {n: Normal(0.0, 2.0) for n in names}), shifted), 1, n_samples=3000)
    assert abs(result.log_evidence - (problem.log_z - 5000.0)) < 0.3


# ----------------------------------------------------------------- Geweke
def test_geweke_on_ar1_chains_is_standard_normal():
    from scipy.signal import lfilter

    rng = np.random.default_rng(0)
    phi, n, n_chains = 0.9, 20_000, 300
    z = []
    for _ in range(n_chains):
        x = lfilter([1.0], [1.0, -phi], rng.normal(size=n + 1000))[1000:]  # stationary after burn-in
        z.append(geweke_z(x))
    z = np.array(z)
    # Under stationarity z ~ N(0, 1): sd within ~3 standard errors (0.04) of 1, |z| > 2 about 4.6 %.
    # (The first 10 % segment holds ~100 effective draws; the AR fit's small-sample bias adds ~2 %.)
    assert 0.88 < z.std() < 1.12
    assert abs(z.mean()) < 0.2
    assert np.mean(np.abs(z) > 2) < 0.1


def test_spectral_density_at_zero_of_ar1():
    rng = np.random.default_rng(1)
    phi = 0.8
    e = rng.normal(size=200_000)
    from scipy.signal import lfilter

    x = lfilter([1.0], [1.0, -phi], e)
    assert spectral_density_at_zero(x) == pytest.approx(1 / (1 - phi) ** 2, rel=0.05)


def test_geweke_flags_a_drifting_chain():
    rng = np.random.default_rng(2)
    x = np.linspace(0, 3, 4000) + rng.normal(size=4000)
    assert abs(geweke_z(x)) > 5


def test_summary_says_not_converged_loudly():
    rng = np.random.default_rng(3)
    stuck = np.stack([rng.normal(loc=i, size=(500, 1)) for i in range(4)])  # chains that disagree
    _, convergence, _ = summarize(stuck, ("a",))
    assert not convergence.converged and any("R-hat" in r for r in convergence.reasons)
    # ... and says where: the worst parameter's chain means, 0 to 3 here, about 3 within-chain sd apart
    (rhat,) = [r for r in convergence.reasons if "R-hat" in r]
    spread = re.search(r"\(a: chain means (\S+) to (\S+), (\S+) within-chain sd apart\)", rhat)
    assert spread is not None, rhat
    lo, hi, apart = map(float, spread.groups())
    assert abs(lo) < 0.2 and abs(hi - 3.0) < 0.2 and abs(apart - 3.0) < 0.3


# ----------------------------------------------------------------- priors
def test_joint_prior_derived_constraint_and_stability():
    loop = ClosedLoop(SDOF(), [PI()])
    names = (*loop.parameter_names, "sigma")
    blocks = {
        "structure.m": Normal(350.9, 12.3),
        "structure.c": Normal(28.9, 4.9),
        "structure.k": Normal(383e3, 13e3),
        "occupant1.kp": Uniform(-1e4, 1e4),
        "occupant1.ti": Uniform(-1e4, 1e4),
        "sigma": InverseGamma(10, 1e-3),
    }
    prior = JointPrior(names, blocks, stability_model=loop)
    draws = prior.sample(np.random.default_rng(0), 5000)
    assert np.all(loop.is_stable(draws[:, :5]))
    theta = np.array([[350.8, 28.9, 383e3, 33.7, 0.036, 1e-4], [350.8, 28.9, 383e3, 33.7, -0.036, 1e-4]])
    lp = prior.log_density(theta)
    expected = sum(d.log_pdf(theta[:1, [i]])[0] for i, d in enumerate(blocks.values()))
    assert lp[0] == pytest.approx(expected, rel=1e-12)
    assert lp[1] == -np.inf  # kp + ti c < 0: unstable (eq. A.2)
    log_p, err = prior.log_normaliser(np.random.default_rng(1), 200_000)
    stable_fraction = np.exp(log_p)
    # Half the (kp, ti) box has ti > 0 ... and then kp > -ti c is nearly always true.
    assert 0.4 < stable_fraction < 0.6 and err < 0.01


def test_the_marginal_of_an_occupant_is_its_blocks_and_derived_priors_alone():
    from hsiloop.inference import MultivariateNormal

    gamma = Gamma(8.143, 1.429)
    names = ("structure.m", "structure.k", "occupant1.m", "occupant1.k", "sigma")
    prior = JointPrior(
        names,
        {
            ("structure.m", "structure.k"): MultivariateNormal(np.array([350.0, 4e5]), np.diag([25.0, 1e8])),
            "occupant1.m": Normal(72, 1),
            "occupant1.k": Uniform(100, 1e5),
            "sigma": InverseGamma(3.0, 1.0),
        },
        derived=[natural_frequency_prior("occupant1.k", "occupant1.m", gamma)],
    )
    marginal = prior.marginal_log_density(["occupant1.m", "occupant1.k"])
    theta = np.array([[72.0, 2000.0], [70.0, 5e4]])
    expected = Normal(72, 1).log_pdf(theta[:, :1]) + Uniform(100, 1e5).log_pdf(theta[:, 1:])
    expected = expected + gamma.log_pdf(np.sqrt(theta[:, 1] / theta[:, 0]))
    np.testing.assert_allclose(marginal(theta), expected, rtol=1e-12)
    # The joint is the marginal plus the rest: the difference does not depend on the occupant's values.
    full = np.array([[350.0, 4e5, *theta[0], 0.1], [350.0, 4e5, *theta[1], 0.1]])
    diff = prior.log_density(full) - marginal(theta)
    assert diff[0] == pytest.approx(diff[1], rel=1e-12)
    # A block over the structure and the occupant ties them: no marginal.
    tied = JointPrior(
        ("structure.k", "occupant1.k"),
        {("structure.k", "occupant1.k"): MultivariateNormal(np.zeros(2), np.eye(2))},
    )
    assert tied.marginal_log_density(["occupant1.k"]) is None
    with pytest.raises(HsiloopError, match="unknown parameter"):
        prior.marginal_log_density(["occupant2.k"])


def test_derived_natural_frequency_prior():
    names = ("occupant1.m", "occupant1.k")
    gamma = Gamma(8.143, 1.429)
    prior = JointPrior(
        names,
        {"occupant1.m": Normal(72, 1), "occupant1.k": Uniform(100, 1e5)},
        derived=[natural_frequency_prior("occupant1.k", "occupant1.m", gamma)],
    )
    theta = np.array([[72.0, 2000.0]])
    expected = (
        Normal(72, 1).log_pdf(theta[:, :1])
        + Uniform(100, 1e5).log_pdf(theta[:, 1:])
        + gamma.log_pdf(np.sqrt([2000 / 72]))
    )
    assert prior.log_density(theta)[0] == pytest.approx(expected[0], rel=1e-12)
    draws = prior.sample(np.random.default_rng(0), 20_000)
    omega = np.sqrt(draws[:, 1] / draws[:, 0])
    # With k uniform, omega = sqrt(k/m) has density ∝ omega; the product with the Gamma is known.
    grid = np.linspace(0.1, 40, 4000)
    density = gamma.log_pdf(grid) + np.log(grid)
    density = np.exp(density - density.max())
    mean_expected = np.sum(grid * density) / np.sum(density)
    assert omega.mean() == pytest.approx(mean_expected, rel=0.02)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"blocks": {"a": Normal(0, 1)}}, r"no prior for parameter\(s\) b"),
        (
            {"blocks": {"a": Normal(0, 1), "b": Normal(0, 1), "c": Normal(0, 1)}},
            "prior given for unknown parameter 'c'",
        ),
        (
            {
                "blocks": {"a": Normal(0, 1), "b": Normal(0, 1)},
                "derived": [natural_frequency_prior("k", "a", Gamma(2, 1))],
            },
            r"uses unknown parameter\(s\) k",
        ),
    ],
)
def test_bad_priors(kwargs, message):
    with pytest.raises(HsiloopError, match=message):
        JointPrior(("a", "b"), **kwargs)


def test_start_outside_the_support_or_unstable():
    loop = ClosedLoop(SDOF(), [PI()])
    blocks = {
        **thesis_priors("table_4_2", "structure").blocks,
        **thesis_priors("table_4_3", "occupant1", ["kp", "ti"]).blocks,
    }
    prior = JointPrior(loop.parameter_names, blocks, stability_model=loop)
    with pytest.raises(HsiloopError, match=r"occupant1.kp = \[20000.0\] lies outside the support of Uniform"):
        prior.check_point(np.array([350, 29, 383e3, 2e4, 0.04]))
    with pytest.raises(HsiloopError, match="makes the ClosedLoop unstable"):
        prior.check_point(np.array([350, 29, 383e3, 30.0, -0.04]))


def test_posterior_to_prior_moment_matching(rng):
    samples = {"a": rng.normal(2.0, 0.5, 10_000), "b": rng.normal(-1.0, 3.0, 10_000)}
    blocks = posterior_to_prior(samples, ["a", "b"])
    assert blocks["a"].mu == pytest.approx(2.0, abs=0.02) and blocks["b"].sigma == pytest.approx(3.0, rel=0.03)
    joint = posterior_to_prior(samples, ["a", "b"], correlated=True)
    ((key, mvn),) = joint.items()
    assert key == ("a", "b") and mvn.dim == 2


def test_thesis_tables_ship():
    spec = thesis_priors("table_3_1", "structure", include_sigma=True)
    assert spec.blocks["structure.k"].lower == 300e3 and spec.blocks["sigma"].alpha == 10.0
    body = thesis_priors("table_4_8", "occupant1")
    assert len(body.derived) == 2 and len(body.constraints) == 1
    with pytest.raises(HsiloopError, match="unknown table 'table_9_9'"):
        thesis_priors("table_9_9", "x")
    with pytest.raises(HsiloopError, match="table_4_3 has no prior for zz"):
        thesis_priors("table_4_3", "occupant1", ["kp", "zz"])


# ----------------------------------------------------------------- likelihood
@pytest.fixture(scope="module")
def empty_observations():
    model = configuration_a(None)
    hits = simulate_hits(model, rng=3, test=ImpactTest(response_noise=0.01, force_noise_n=0.1))
    return [estimate_frf([h], exponential_tau_s=1.0, force_window_s=0.2).select_peak(25) for h in hits]


def test_likelihood_is_the_gaussian_density(empty_observations):
    model = ClosedLoop(SDOF())
    obs = empty_observations[0]
    theta = np.array([[350.8, 28.9, 383e3, 5e-5], [351.0, 29.0, 383.1e3, 7e-5]])
    independent = FRFLikelihood(model, obs, correlated=False)
    r = np.abs(obs.values) - np.abs(model.evaluate(obs.s, theta[:, :3]))
    expected = st.norm.logpdf(r, scale=theta[:, 3:]).sum(axis=1)
    np.testing.assert_allclose(independent(theta), expected, rtol=1e-12)
    correlated = FRFLikelihood(model, obs)
    assert correlated.correlated
    chol = correlated._blocks[0][1]
    cov = chol @ chol.T
    expected = [st.multivariate_normal(np.zeros(r.shape[1]), s**2 * cov).logpdf(ri) for ri, s in zip(r, theta[:, 3])]
    # Neighbouring lines correlate at 0.9+: R's condition number is ~1e5, so two
    # factorisations (Cholesky here, scipy's eigh) agree to ~cond * eps in log density.
    np.testing.assert_allclose(correlated(theta), expected, rtol=0, atol=1e-5)
    np.testing.assert_allclose(correlated.pointwise(theta).sum(axis=1), correlated(theta), rtol=1e-12)


def test_likelihood_never_raises_or_returns_nan_for_bad_draws(empty_observations):
    loop = ClosedLoop(SDOF(), [PI()])
    like = FRFLikelihood(loop, empty_observations[0])
    theta = np.array(
        [
            [350.8, 28.9, 383e3, 33.7, 0.036, 1e-4],  # fine
            [-1.0, 28.9, 383e3, 33.7, 0.036, 1e-4],  # negative mass
            [350.8, 28.9, 383e3, 33.7, -0.036, 1e-4],  # unstable
            [350.8, 28.9, 383e3, 33.7, 0.0, 1e-4],  # ti = 0
            [350.8, 28.9, 383e3, 33.7, 0.036, -1.0],  # negative sigma
            [np.nan, 28.9, 383e3, 33.7, 0.036, 1e-4],
        ]
    )
    values = like(theta)
    assert np.isfinite(values[0]) and np.all(values[1:] == -np.inf)
    with pytest.raises(HsiloopError, match=r"expected 6 parameter column\(s\)"):
        like(theta[:, :5])


def test_no_points_selected_is_an_error():
    from hsiloop.measurements import Observation

    empty = Observation(np.zeros(0), np.zeros(0, complex), np.zeros(0, complex), np.zeros(0, int))
    with pytest.raises(HsiloopError, match="observation 0 has no points selected"):
        FRFLikelihood(ClosedLoop(SDOF()), empty)


def test_preliminary_fit_and_sigma_scale(empty_observations):
    model = ClosedLoop(SDOF())
    like = FRFLikelihood(model, empty_observations[0])
    fit = preliminary_fit(like, np.array([377.0, 31.0, 400e3]), np.array([16.0, 3.1, 50e3]))
    np.testing.assert_allclose(fit.theta[[0, 2]], [350.8, 383e3], rtol=5e-3)
    # tau = 1 s adds damping 2 m / tau ~ 700 N s/m, 24 times the structure's own:
    # c is the parameter one record determines least.
    assert fit.theta[1] == pytest.approx(28.9, rel=0.1)
    assert fit.sigma_beta(10.0) == pytest.approx(9 * fit.rmse)
    assert sigma_prior_scale(2.0, 3.0) == pytest.approx(4.0)
    with pytest.raises(HsiloopError, match="outside the model's domain or unstable"):
        preliminary_fit(like, np.array([-377.0, 31.0, 400e3]))


def test_inference_data_round_trip(tmp_path, empty_observations):
    model = ClosedLoop(SDOF())
    like = FRFLikelihood(model, empty_observations[1])
    names = like.names
    prior = JointPrior(names, {**thesis_priors("table_3_1", "structure").blocks, "sigma": InverseGamma(10, 5e-4)})
    target = Target(prior, like)
    start = np.tile([350.8, 28.9, 383e3, 6e-5], (8, 1)) * (1 + 1e-4 * np.random.default_rng(0).normal(size=(8, 4)))
    result = metropolis(target, start, 1, n_iterations=400, burn_in=200)
    idata = to_inference_data(result, like, prior.sample(np.random.default_rng(0), 100), attrs={"seed": 1})
    path = save_netcdf(idata, tmp_path / "posterior.nc")
    back = load_netcdf(path)
    assert set(back.groups()) >= {"posterior", "sample_stats", "log_likelihood", "prior", "observed_data"}
    np.testing.assert_allclose(back.posterior["structure.m"].values, result.samples[:, :, 0])
    assert back.log_likelihood["frf"].shape == (8, 200, 25)
    assert back.posterior.attrs["seed"] == 1 and not list(tmp_path.glob(".*.tmp"))
