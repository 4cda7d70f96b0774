"""Evidence against analytic values, Bayes factors against the thesis' Tables 4.11–4.13."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.stats as st

from hsiloop import HsiloopError
from hsiloop.evidence import agreement, bayes_factor_table, kass_raftery, tmcmc_evidence, vegas_evidence
from hsiloop.inference import Constraint, InverseGamma, JointPrior, Normal, Target, Uniform

DIMENSIONS = (3, 6, 10)


def _correlation(d, rho=0.95):
    return np.array([[rho ** abs(i - j) for j in range(d)] for i in range(d)])


def correlated_gaussian_in_a_box(d, rng):
    """Normalised Gaussian likelihood (correlation up to 0.95, widths 0.01–1) in a uniform box: log Z = -d ln(2W)."""
    widths = np.geomspace(0.01, 1.0, d)
    cov = _correlation(d) * np.outer(widths, widths)
    mvn = st.multivariate_normal(np.zeros(d), cov)
    width = 5.0
    names = [f"x{i}" for i in range(d)]
    target = Target(
        JointPrior(names, {n: Uniform(-width, width) for n in names}), lambda th: np.atleast_1d(mvn.logpdf(th))
    )
    return target, rng.multivariate_normal(np.zeros(d), cov, 4000), -d * np.log(2 * width)


def linear_model_unknown_variance(d, rng):
    """y = X b + e, e ~ N(0, s2), b | s2 ~ N(0, s2 V0), s2 ~ IG(a0, b0): y is multivariate Student-t.

    The conditional prior of b enters the integrand (times the flat box's
    volume), so that the integrators see b under a flat box prior and s2
    under its Inverse-Gamma prior.
    """
    p = d - 1
    n = 30
    x = rng.normal(size=(n, p))
    y = x @ rng.normal(size=p) + 0.3 * rng.normal(size=n)
    v0, a0, b0 = 4.0 * np.eye(p), 3.0, 0.5
    box = 20.0
    true = st.multivariate_t(np.zeros(n), (b0 / a0) * (np.eye(n) + x @ v0 @ x.T), df=2 * a0).logpdf(y)

    def log_like(theta):
        b, s2 = theta[:, :p], theta[:, p]
        r = y[None, :] - b @ x.T
        ll = -0.5 * np.sum(r * r, axis=1) / s2 - 0.5 * n * np.log(2 * np.pi * s2)
        lb = -0.5 * np.sum(b * b, axis=1) / (4.0 * s2) - 0.5 * p * np.log(2 * np.pi * 4.0 * s2)
        return ll + lb + p * np.log(2 * box)

    names = [f"b{i}" for i in range(p)] + ["s2"]
    prior = JointPrior(names, {**{f"b{i}": Uniform(-box, box) for i in range(p)}, "s2": InverseGamma(a0, b0)})
    # Exact posterior: s2 | y ~ IG(a_n, b_n), b | s2, y ~ N(m_n, s2 V_n).
    vn = np.linalg.inv(np.linalg.inv(v0) + x.T @ x)
    mn = vn @ x.T @ y
    an, bn = a0 + n / 2, b0 + 0.5 * (y @ y - mn @ np.linalg.solve(vn, mn))
    s2 = bn / rng.gamma(an, size=4000)
    b = mn + np.sqrt(s2)[:, None] * rng.multivariate_normal(np.zeros(p), vn, 4000)
    return Target(prior, log_like), np.column_stack([b, s2]), true


def wide_normal_prior(d, rng):
    """Linear-Gaussian model whose Normal prior is 10,000 times wider than the posterior."""
    n, noise = 50, 0.1
    x = rng.normal(size=(n, d))
    y = x @ rng.normal(size=d) + noise * rng.normal(size=n)
    post_cov = np.linalg.inv(x.T @ x / noise**2)
    prior_sd = 1e4 * np.sqrt(np.diag(post_cov)).max()
    true = st.multivariate_normal(np.zeros(n), prior_sd**2 * x @ x.T + noise**2 * np.eye(n)).logpdf(y)

    def log_like(theta):
        r = y[None, :] - theta @ x.T
        return -0.5 * np.sum(r * r, axis=1) / noise**2 - n * np.log(noise * np.sqrt(2 * np.pi))

    names = [f"t{i}" for i in range(d)]
    prior = JointPrior(names, {nm: Normal(0.0, prior_sd) for nm in names})
    cov = np.linalg.inv(x.T @ x / noise**2 + np.eye(d) / prior_sd**2)
    mean = cov @ x.T @ y / noise**2
    return Target(prior, log_like), rng.multivariate_normal(mean, cov, 4000), true


def half_space(d, rng):
    """Gaussian likelihood at the origin, N(0, I) prior cut by t0 > 0 (a constraint through the mode).

    The renormalised prior has mass 1/2 in the half-space and Z equals the
    unconstrained Z; the thesis' reading gives half of it.
    """
    widths = np.full(d, 0.1)
    like_cov = np.diag(widths**2)
    mvn = st.multivariate_normal(np.zeros(d), like_cov)
    names = [f"t{i}" for i in range(d)]
    prior = JointPrior(
        names,
        {nm: Normal(0.0, 1.0) for nm in names},
        constraints=[Constraint("t0 > 0", ("t0",), lambda p: p["t0"] > 0)],
    )
    full = st.multivariate_normal(np.zeros(d), np.eye(d) + like_cov).logpdf(np.zeros(d))
    post_cov = np.linalg.inv(np.eye(d) + np.linalg.inv(like_cov))
    draws = rng.multivariate_normal(np.zeros(d), post_cov, 8000)
    draws = draws[draws[:, 0] > 0][:4000]
    return Target(prior, lambda th: np.atleast_1d(mvn.logpdf(th))), draws, full


PROBLEMS = {
    "correlated Gaussian in a box": correlated_gaussian_in_a_box,
    "linear model, unknown variance (Normal-Inverse-Gamma)": linear_model_unknown_variance,
    "Normal prior 1e4 x wider": wide_normal_prior,
    "half-space through the mode": half_space,
}


@pytest.mark.parametrize("d", DIMENSIONS)
@pytest.mark.parametrize("problem", PROBLEMS)
def test_vegas_and_tmcmc_recover_analytic_evidence(problem, d):
    rng = np.random.default_rng(d)
    target, samples, true = PROBLEMS[problem](d, rng)
    vegas = vegas_evidence(target, samples, rng=1, neval=20_000)
    assert abs(vegas.log_evidence - true) < 0.02
    assert abs(vegas.log_evidence - true) < 3 * vegas.error + 1e-12 or abs(vegas.log_evidence - true) < 0.002
    tm = tmcmc_evidence(target, samples, rng=2)
    assert abs(tm.log_evidence - true) < 0.1
    assert abs(tm.log_evidence - true) < 3 * tm.error
    ok, _ = agreement(vegas, tm)
    assert ok
    # The simple per-run formula is not the error that is reported.
    assert tm.details["per_run_formula_error"] > 0 and tm.details["run_sd"] > 0


def test_half_space_normalisation_options():
    rng = np.random.default_rng(0)
    target, samples, full = half_space(3, rng)
    renormalised = vegas_evidence(target, samples, rng=1)
    thesis = vegas_evidence(target, samples, rng=1, normalisation="thesis")
    assert renormalised.log_prior_mass == pytest.approx(np.log(0.5), abs=0.01)
    assert thesis.log_evidence == pytest.approx(full + np.log(0.5), abs=0.02)
    assert renormalised.normalisation == "renormalised" and thesis.normalisation == "thesis"


# ----------------------------------------------------------------- the thesis' numbers
TABLE_4_11 = {"1 (PID)": 8.68e-18, "2 (PI)": 1.39e-17, "3 (PD)": 3.76e-40, "4 (SDOF)": 4.54e-19, "5 (TDOF)": 6.74e-20}
TABLE_4_12 = {
    ("2 (PI)", "1 (PID)"): 0.94,
    ("2 (PI)", "4 (SDOF)"): 6.84,
    ("2 (PI)", "5 (TDOF)"): 10.68,
    ("2 (PI)", "3 (PD)"): 103.93,
    ("1 (PID)", "4 (SDOF)"): 5.90,
    ("1 (PID)", "5 (TDOF)"): 9.716,
    ("1 (PID)", "3 (PD)"): 102.99,
    ("4 (SDOF)", "5 (TDOF)"): 3.82,
    ("4 (SDOF)", "3 (PD)"): 97.09,
    ("5 (TDOF)", "3 (PD)"): 93.27,
}
# Table 4.13 in the words of Table 2.4 ("negligible" is the thesis' shorthand for the first class).
TABLE_4_13 = {
    ("2 (PI)", "1 (PID)"): "not worth more than a bare mention",
    ("2 (PI)", "4 (SDOF)"): "strong",
    ("2 (PI)", "5 (TDOF)"): "very strong",
    ("2 (PI)", "3 (PD)"): "very strong",
    ("1 (PID)", "4 (SDOF)"): "positive",
    ("1 (PID)", "5 (TDOF)"): "strong",
    ("1 (PID)", "3 (PD)"): "very strong",
    ("4 (SDOF)", "5 (TDOF)"): "positive",
    ("4 (SDOF)", "3 (PD)"): "very strong",
    ("5 (TDOF)", "3 (PD)"): "very strong",
}


def test_table_4_11_gives_tables_4_12_and_4_13():
    table = bayes_factor_table({k: np.log(v) for k, v in TABLE_4_11.items()})
    assert table.models == ("2 (PI)", "1 (PID)", "4 (SDOF)", "5 (TDOF)", "3 (PD)")
    for (row, column), printed in TABLE_4_12.items():
        # Table 4.11 prints three significant digits: each 2 ln K is known to
        # +-2 (0.005/1.39 + 0.005/3.76) < 0.01, and Table 4.12 rounds to 0.005.
        tolerance = 0.015
        if (row, column) == ("2 (PI)", "5 (TDOF)"):
            # The thesis prints 10.68; its own Table 4.11 gives 2 ln(1.39e-17 / 6.74e-20) = 10.66,
            # beyond that rounding (it was presumably computed from unrounded evidences).
            assert table.two_ln_k[row][column] == pytest.approx(10.658, abs=0.001)
        else:
            assert table.two_ln_k[row][column] == pytest.approx(printed, abs=tolerance), (row, column)
        assert table.label(row, column) == TABLE_4_13[(row, column)], (row, column)
    assert sum(table.posterior_probability.values()) == pytest.approx(1.0)
    assert table.posterior_probability["2 (PI)"] == pytest.approx(1.39e-17 / sum(TABLE_4_11.values()), rel=1e-9)
    assert "| 2 (PI) |" in table.markdown()


def test_kass_raftery_scale():
    assert kass_raftery(1.0) == "not worth more than a bare mention"
    assert kass_raftery(3.0) == "positive" and kass_raftery(8.0) == "strong" and kass_raftery(12.0) == "very strong"
    assert kass_raftery(-8.0) == "strong (against)"


def test_bad_evidence_input():
    rng = np.random.default_rng(0)
    target, samples, _ = wide_normal_prior(3, rng)
    with pytest.raises(HsiloopError, match="neval must be > 0"):
        vegas_evidence(target, samples, rng=1, neval=0)
    half_space_target, half_samples, _ = half_space(3, rng)
    with pytest.raises(HsiloopError, match="not finite at any of the posterior samples"):
        vegas_evidence(half_space_target, half_samples * np.array([-1.0, 1.0, 1.0]), rng=1)
    with pytest.raises(HsiloopError, match="at least two models"):
        bayes_factor_table({"PI": -3.0})
    with pytest.raises(HsiloopError, match="log evidence of 'PD' must be finite"):
        bayes_factor_table({"PI": -3.0, "PD": -np.inf})


def two_modes_around_a_cut(d, rng):
    """Two Gaussian modes at t0 = +-2.5 (sd 0.2) in a uniform box, the prior cut by |t0| > 1: the mean is cut out.

    Each mode lies 7.5 sd from the cut, so the likelihood (normalised) has mass 1 inside: log Z = -d ln(2W)
    (the thesis' reading); the cut leaves 8 / 10 of t0's box, so the renormalised log Z is that minus ln 0.8.
    """
    width, centre, sd = 5.0, 2.5, 0.2
    widths = np.linspace(0.2, 0.5, d)
    widths[0] = sd
    names = [f"t{i}" for i in range(d)]
    prior = JointPrior(
        names,
        {nm: Uniform(-width, width) for nm in names},
        constraints=[Constraint("|t0| > 1", ("t0",), lambda p: np.abs(p["t0"]) > 1)],
    )

    def log_like(theta):
        first = np.logaddexp(
            st.norm.logpdf(theta[:, 0], -centre, sd), st.norm.logpdf(theta[:, 0], centre, sd)
        ) - np.log(2.0)
        return first + np.sum(st.norm.logpdf(theta[:, 1:], 0.0, widths[1:]), axis=1)

    draws = rng.normal(0.0, widths, size=(4000, d))
    draws[:, 0] += np.where(rng.uniform(size=4000) < 0.5, -centre, centre)
    return Target(prior, log_like), draws, -d * np.log(2 * width)


@pytest.mark.parametrize("d", (2, 4))
def test_vegas_integrates_a_posterior_whose_mean_is_cut_out(d):
    # Until 2026-12-21 a centre outside the support was refused outright: a PID on a mass's records (the
    # model-selection benchmark's mass seed 110, ti at both ends of its box) had no evidence. The map still covers
    # both modes, and Vegas' grid (separable here) adapts to them.
    rng = np.random.default_rng(d)
    target, samples, true = two_modes_around_a_cut(d, rng)
    assert not np.isfinite(target.prior.log_density(samples.mean(axis=0)[None, :])[0])
    thesis = vegas_evidence(target, samples, rng=1, neval=20_000, normalisation="thesis")
    renormalised = vegas_evidence(target, samples, rng=1, neval=20_000)
    assert thesis.details["centre_in_support"] is False
    # Within four reported errors (seeds 1-3 in 2, 4 and 6 dimensions: at most 2.3), and a floor of 0.002
    # nats for the thesis' reading, whose error is a few 1e-4.
    assert abs(thesis.log_evidence - true) < 4 * thesis.error + 0.002
    assert abs(renormalised.log_prior_mass - np.log(0.8)) < 4 * renormalised.error
    assert abs(renormalised.log_evidence - (true - np.log(0.8))) < 4 * renormalised.error


@pytest.mark.parametrize("d", DIMENSIONS)
@pytest.mark.parametrize("spread", [10.0, 30.0])
def test_vegas_from_an_unconverged_chain_recovers_or_refuses(d, spread):
    # Samples 10-30 times too wide and off-centre by 50 of the narrowest widths,
    # as an unconverged chain gives: the pilot's best misses the peak by up to
    # 4000 nats. Before, the capped integrand overflowed Vegas' sums, its grid
    # turned NaN and the benchmark died in a scipy ValueError. Now the shift
    # follows the peak: the estimate either holds the exact value or is refused
    # with our error, never wrong by hundreds of nats. In 3 and 6 dimensions the
    # adaptation recovers the peak and the value is required.
    rng = np.random.default_rng(d)
    target, samples, true = correlated_gaussian_in_a_box(d, rng)
    wide = samples.mean(axis=0) + spread * (samples - samples.mean(axis=0)) + 0.5
    try:
        estimate = vegas_evidence(target, wide, rng=1, neval=10_000)
    except HsiloopError as exc:
        assert d == 10 and "misses part of the posterior" in str(exc)
        return
    assert abs(estimate.log_evidence - true) < 4 * estimate.error + 0.01


@pytest.mark.slow
@pytest.mark.parametrize("problem", ["correlated Gaussian in a box", "Normal prior 1e4 x wider"])
def test_dynesty_agrees_on_the_analytic_problems(problem):
    dynesty = pytest.importorskip("dynesty")
    rng = np.random.default_rng(3)
    target, samples, true = PROBLEMS[problem](3, rng)
    blocks = [dist for _, dist in target.prior._columns]

    def transform(u):
        return np.concatenate([b.from_unit(u[None, [i]])[0] for i, b in enumerate(blocks)])

    sampler = dynesty.NestedSampler(
        lambda th: float(target.log_likelihood(th[None, :])[0]),
        transform,
        3,
        nlive=500,
        rstate=np.random.default_rng(4),
    )
    sampler.run_nested(dlogz=0.01, print_progress=False)
    result = sampler.results
    log_z, err = result.logz[-1], result.logzerr[-1]
    assert abs(log_z - true) < 4 * err + 0.05
    vegas = vegas_evidence(target, samples, rng=1)
    assert abs(vegas.log_evidence - log_z) < 4 * err + 0.05


# ----------------------------------------------------------------- model selection on the virtual laboratory
def _selection(generating_occupant, seed):
    from hsiloop import PD, PI, PID, SDOF, ClosedLoop, SDOFBody
    from hsiloop.configurations import configuration_a
    from hsiloop.evidence import model_evidence
    from hsiloop.inference import calibrate, structure_prior_from, thesis_priors
    from hsiloop.measurements import estimate_frf, simulate_hits

    hits = simulate_hits(configuration_a(None), rng=seed)
    data = [estimate_frf([h], exponential_tau_s=1.0, force_window_s=0.2).select_peak(25) for h in hits]
    structure = structure_prior_from(
        calibrate(ClosedLoop(SDOF()), thesis_priors("table_3_1", "structure"), *data, rng=seed)
    )
    hits = simulate_hits(configuration_a(generating_occupant), rng=seed + 1)
    data = [estimate_frf([h], force_window_s=0.2).select_peak(25) for h in hits]
    candidates = {
        "PID": (PID(), thesis_priors("table_4_3", "occupant1", ["kp", "td", "ti"])),
        "PI": (PI(), thesis_priors("table_4_3", "occupant1", ["kp", "ti"])),
        "PD": (PD(), thesis_priors("table_4_3", "occupant1", ["kp", "td"])),
        "SDOF": (SDOFBody(), thesis_priors("table_4_6", "occupant1")),
    }
    log_z, failed = {}, []
    for name, (occupant, prior) in candidates.items():
        try:
            result = calibrate(ClosedLoop(SDOF(), [occupant]), structure.merged(prior), *data, rng=seed + 2, label=name)
        except HsiloopError as exc:  # a model that cannot follow the records is a failed fit, not a ranked one
            assert "preliminary fit on D1 failed" in str(exc)
            failed.append(name)
            continue
        log_z[name] = model_evidence(result, seed + 3)["vegas"].log_evidence
    return bayes_factor_table(log_z), failed


@pytest.mark.slow
def test_model_selection_recovers_an_sdof_body():
    from hsiloop import SDOFBody

    table, failed = _selection(SDOFBody.from_modal(72.0, 5.0, 0.4), seed=0)  # UK grandstand guidance's passive person
    assert table.models[0] == "SDOF"
    assert "PD" in failed or table.two_ln_k["SDOF"]["PD"] > 10


@pytest.mark.slow
def test_model_selection_recovers_a_pi_occupant():
    from hsiloop import PI

    table, failed = _selection(PI(kp=33.7, ti=0.036), seed=0)
    assert table.models[0] in ("PI", "PID")
    assert "PD" in failed or table.two_ln_k[table.models[0]]["PD"] > 10


@pytest.mark.slow
def test_prior_width_sensitivity_matches_the_box_volume():
    # Was a strict xfail (issue 10: with Table 4.2's independent structure prior and the between-hit gain model
    # PI and PID did not converge, and 2 ln K moved by 4.20, not 2 ln 10 = 4.61). It passed on 2026-12-13's code
    # (after the free-gain preliminary fit, the recentred drifts and the noise floor; which of them fixed it is
    # not established).
    """Under the thesis' normalisation a uniform box scaled by s changes log Z by -n ln s (posterior inside)."""
    from hsiloop import PI, PID, SDOF, ClosedLoop
    from hsiloop.configurations import configuration_a
    from hsiloop.evidence import prior_sensitivity
    from hsiloop.inference import calibrate, thesis_priors
    from hsiloop.measurements import estimate_frf, simulate_hits

    hits = simulate_hits(configuration_a(), rng=4)
    data = [estimate_frf([h], force_window_s=0.2).select_peak(25) for h in hits]
    structure = thesis_priors("table_4_2", "structure")
    results = {
        "PI": calibrate(
            ClosedLoop(SDOF(), [PI()]),
            structure.merged(thesis_priors("table_4_3", "occupant1", ["kp", "ti"])),
            *data,
            rng=4,
        ),
        "PID": calibrate(
            ClosedLoop(SDOF(), [PID()]),
            structure.merged(thesis_priors("table_4_3", "occupant1", ["kp", "td", "ti"])),
            *data,
            rng=4,
        ),
    }
    study = prior_sensitivity(results, rng=5, factors=(10.0,), normalisation="thesis")
    change = study[10.0]["change"]
    # PI has two controller parameters, PID three: 2 ln K(PI / PID) grows by 2 ln 10. Since 2026-12-21 the change
    # is the importance ratio of the scaled prior over the same draws, exact for boxes that hold them (before, two
    # Vegas runs with common random numbers: within 0.3).
    assert change["PI"]["PID"] == pytest.approx(2 * np.log(10.0), abs=1e-9)
    assert study[10.0]["pareto_k"] == {"PI": -np.inf, "PID": -np.inf}
    assert study[10.0]["scaled"]["PID"] == ["occupant1.kp", "occupant1.td", "occupant1.ti"]


def test_pd_stable_prior_mass_matches_its_closed_form():
    """The renormalisation's stable mass for a PD on an SDOF structure, against an exact integral.

    With m s^2 + c s + k and a PD apparent mass kp (1 + td s), the loop's
    denominator is kp td s^3 + (m + kp) s^2 + c s + k; Routh-Hurwitz: kp > -m,
    kp td > 0 and (m + kp) c > kp td k. In (kp, td) the stable set is the strip
    0 < kp td < (m + kp) c / k, whose area in the +-W box has the closed form
    below (a td band that widens as 1/kp near kp = 0 and saturates at W).
    """
    from hsiloop import PD, SDOF, ClosedLoop
    from hsiloop.inference import JointPrior, Normal, Uniform

    m, c, k, width = 350.9, 28.9, 383245.2, 1e4
    a, b = m * c / k, c / k
    kp0 = a / (width - b)
    positive = width * kp0 + a * np.log(width / kp0) + b * (width - kp0)
    u0 = a / (width + b)
    negative = width * u0 + a * np.log(m / u0) - b * (m - u0)
    exact = np.log((positive + negative) / (2 * width) ** 2)  # -19.187
    loop = ClosedLoop(SDOF(), [PD()])
    blocks = {
        "structure.m": Normal(m, 1e-9 * m),
        "structure.c": Normal(c, 1e-9 * c),
        "structure.k": Normal(k, 1e-9 * k),
        "occupant1.kp": Uniform(-width, width),
        "occupant1.td": Uniform(-width, width),
    }
    prior = JointPrior(loop.parameter_names, blocks, stability_model=loop)
    estimate, error = prior.log_normaliser(np.random.default_rng(0))
    assert 0 < error < 0.05
    assert abs(estimate - exact) < 4 * error, (estimate, error, exact)


def test_convergence_study_errors_shrink_with_evaluations_and_cover_the_truth():
    """The data of Figure 4.20: log Z against evaluations per iteration, on an analytic problem."""
    from hsiloop.evidence import convergence_study

    rng = np.random.default_rng(7)
    target, samples, true = correlated_gaussian_in_a_box(6, rng)
    study = convergence_study(target, samples, rng=3, nevals=(1000, 4000, 16000), n_repeats=10)
    errors = [e.error for e in study]
    assert [e.details["neval"] for e in study] == [1000, 4000, 16000]
    # Monte Carlo: error ~ 1 / sqrt(evaluations); 4x the evaluations halves it (within the
    # error's own sampling noise over 10 iterations, about 25 %).
    for before, after in itertools.pairwise(errors):
        assert 0.3 < after / before < 0.8
    for e in study:
        assert abs(e.log_evidence - true) < 4 * e.error
