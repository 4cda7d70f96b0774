"""Prior widths scaled for the evidence's sensitivity: the forms' widths, the boxes' placement, and the
evidence ratio against closed forms (conjugate normal, uniform boxes)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import scipy.stats as st

from hsiloop import PI, SDOF, ClosedLoop, HsiloopError, SDOFBody
from hsiloop.evidence import prior_sensitivity, width_changes
from hsiloop.evidence.sensitivity import _scaled_parameters
from hsiloop.inference import (
    Gamma,
    InverseGamma,
    JointPrior,
    LogNormal,
    MultivariateNormal,
    Normal,
    TruncatedNormal,
    Uniform,
    thesis_priors,
)
from hsiloop.inference.prior import natural_frequency_hz_prior
from hsiloop.inference.prior_scaling import MAX_PARETO_K, evidence_ratio, scale_prior, widened


def _conjugate(prior_sd: float, rng: np.random.Generator, *, n: int = 40, d: int = 2, noise: float = 0.5):
    """y = X b + e with b ~ N(0, prior_sd^2 I): exact posterior draws and ln Z as a function of the prior sd."""
    x = rng.normal(size=(n, d))
    y = x @ (prior_sd * rng.normal(size=d)) + noise * rng.normal(size=n)  # b drawn from its prior

    def log_z(sd: float) -> float:
        return float(st.multivariate_normal(np.zeros(n), sd**2 * x @ x.T + noise**2 * np.eye(n)).logpdf(y))

    cov = np.linalg.inv(x.T @ x / noise**2 + np.eye(d) / prior_sd**2)
    mean = cov @ x.T @ y / noise**2
    names = [f"b{i}" for i in range(d)]
    prior = JointPrior(names, {nm: Normal(0.0, prior_sd) for nm in names})
    return prior, rng.multivariate_normal(mean, cov, 4000), log_z


@pytest.mark.parametrize("factor", [0.5, 2.0, 10.0])
def test_the_evidence_ratio_of_a_scaled_normal_prior_matches_the_conjugate_closed_form(factor):
    # The data inform b (posterior sd about 0.08 against a prior sd of 0.3, b drawn from the prior): the scaled
    # posterior stays where the draws are. Over 30 seeds the error in reported standard errors had sd 1.1-1.2 and
    # at most 2.5 (one-off check, 2026-12-21): 4 of them, and the error itself below 0.1 nats.
    rng = np.random.default_rng(7)
    prior, draws, log_z = _conjugate(0.3, rng)
    scaled = scale_prior(prior, factor, parameters=prior.names, draws=draws)
    assert scaled.scaled == ("b0", "b1") and not scaled.cut
    ratio = evidence_ratio(prior, scaled, draws)
    assert ratio.reliable and ratio.pareto_k <= MAX_PARETO_K
    assert abs(ratio.log_ratio - (log_z(0.3 * factor) - log_z(0.3))) < 4 * ratio.error < 0.1


def test_a_wider_prior_on_a_parameter_the_data_barely_inform_cannot_be_told_from_the_draws():
    # Prior sd 0.01, far below the likelihood's width: the posterior is the prior, and a ten times wider prior's
    # posterior is ten times wider than every draw. The weights' tail says so (k above MAX_PARETO_K): no estimate.
    rng = np.random.default_rng(8)
    prior, draws, _ = _conjugate(0.01, rng)
    ratio = evidence_ratio(prior, scale_prior(prior, 10.0, parameters=prior.names, draws=draws), draws)
    assert not ratio.reliable and ratio.pareto_k > MAX_PARETO_K and np.isnan(ratio.log_ratio)
    assert "Pareto k" in ratio.reason


@pytest.mark.parametrize("factor", [0.1, 10.0])
def test_a_box_that_holds_the_draws_changes_log_z_by_minus_ln_factor_exactly(factor):
    rng = np.random.default_rng(9)
    names = ["kp", "k"]
    prior = JointPrior(names, {"kp": Uniform(-1e4, 1e4), "k": Uniform(1000.0, 1e6)})
    draws = np.column_stack([rng.normal(33.0, 2.0, 3000), rng.normal(75e3, 3e3, 3000)])
    scaled = scale_prior(prior, factor, parameters=names, draws=draws)
    ratio = evidence_ratio(prior, scaled, draws)
    assert ratio.reliable and ratio.pareto_k == -np.inf and ratio.error == 0.0
    assert ratio.log_ratio == pytest.approx(-2 * np.log(factor), rel=1e-12)
    kp, k = scaled.prior.blocks["kp"], scaled.prior.blocks["k"]
    assert kp.upper - kp.lower == pytest.approx(2e4 * factor) and k.upper - k.lower == pytest.approx(999e3 * factor)
    assert 0.5 * (kp.lower + kp.upper) == pytest.approx(0.0)  # a box the draws allow keeps its centre
    assert k.lower >= 0.0 and k.lower <= draws[:, 1].min() and k.upper >= draws[:, 1].max()


def test_a_box_is_moved_to_hold_the_draws_cut_when_it_cannot_and_refused_at_a_widened_edge():
    rng = np.random.default_rng(10)
    prior = JointPrior(["k"], {"k": Uniform(1000.0, 1e6)})
    draws = rng.normal(75e3, 3e3, (2000, 1))
    moved = scale_prior(prior, 0.1, parameters=["k"], draws=draws).prior.blocks["k"]
    assert moved.lower <= draws.min() and moved.upper >= draws.max()  # centred at 500 kN/m it would cut them
    assert scale_prior(prior, 1e-5, parameters=["k"], draws=draws).cut  # 10 N/m wide: no placement holds them
    leaning = np.abs(rng.normal(0.0, 50.0, (2000, 1))) + 1000.0  # a posterior piled on the lower bound
    edge = scale_prior(prior, 10.0, parameters=["k"], draws=leaning)
    assert edge.edge and not evidence_ratio(prior, edge, leaning).reliable


def test_each_form_has_its_width_scaled_and_its_location_kept():
    values = np.ones(10)
    assert widened(LogNormal(4.28, 0.21), 3.0, values).sigma == pytest.approx(0.63)
    t = widened(TruncatedNormal(0.4, 0.15, 0.05, 1.0), 2.0, values)
    assert (t.mu, t.sigma, t.lower, t.upper) == pytest.approx((0.4, 0.3, 0.05, 1.0))
    for dist in (Gamma(8.143, 1.429), InverseGamma(5.0, 2.0), Normal(72.0, 1.0)):
        w = widened(dist, 3.0, values)
        assert w.mean[0] == pytest.approx(dist.mean[0]) and w.std[0] == pytest.approx(3.0 * dist.std[0])
    assert widened(InverseGamma(1.5, 2.0), 3.0, values) is None  # no finite variance: no width to scale
    mvn = widened(MultivariateNormal([1.0, 2.0], [[1.0, 0.3], [0.3, 2.0]]), 2.0, np.ones((10, 2)))
    np.testing.assert_allclose(mvn.covariance, 4.0 * np.array([[1.0, 0.3], [0.3, 2.0]]))
    with pytest.raises(HsiloopError, match="factor must be a finite number > 0, received 0"):
        widened(Normal(0.0, 1.0), 0, values)


def test_an_occupants_priors_and_its_derived_priors_are_scaled_and_the_structures_are_not():
    model = ClosedLoop(SDOF(), [SDOFBody()])
    spec = thesis_priors("table_3_1", "structure").merged(thesis_priors("body_sdof_literature", "occupant1"))
    names = [*model.parameter_names, *[n for n in spec.blocks if n not in model.parameter_names]]
    prior = JointPrior(names, spec.blocks, spec.derived)
    occupant = _scaled_parameters(SimpleNamespace(model=model, prior=prior), "occupants")
    assert occupant == ["occupant1.m", "occupant1.c", "occupant1.k"]
    assert _scaled_parameters(SimpleNamespace(model=model, prior=prior), "controllers") == []
    draws = np.column_stack([prior.blocks[n].sample(np.random.default_rng(1), 50).ravel() for n in names])
    scaled = scale_prior(prior, 2.0, parameters=occupant, draws=draws)
    assert set(scaled.scaled) == {*occupant, *(d.label for d in prior.derived)}
    assert all(scaled.prior.blocks[n] is prior.blocks[n] for n in names if not n.startswith("occupant1."))
    # A derived prior over a parameter left as it is stays as it is.
    tied = JointPrior(
        ["m", "k"],
        {"m": Normal(75.0, 5.0), "k": Uniform(1e4, 1e5)},
        [natural_frequency_hz_prior("k", "m", LogNormal(1.6, 0.2))],
    )
    two = np.column_stack([np.full(20, 75.0), np.linspace(5e4, 6e4, 20)])
    assert scale_prior(tied, 2.0, parameters=["k"], draws=two).scaled == ("k",)


def test_a_numpy_scalar_factor_scales_as_its_float():
    # Factors read from an array are numpy scalars: np.int64 is no Python int, and was refused before numbers.Real.
    prior = JointPrior(["a"], {"a": Uniform(-1.0, 1.0)})
    draws = np.zeros((3, 1))
    as_int = scale_prior(prior, np.int64(2), parameters=["a"], draws=draws)
    as_float = scale_prior(prior, 2.0, parameters=["a"], draws=draws)
    for scaled in (as_int, as_float):
        box = scaled.prior.blocks["a"]
        assert (box.lower, box.upper) == (-2.0, 2.0)
    with pytest.raises(HsiloopError, match=r"received (np\.)?True"):
        scale_prior(prior, np.bool_(True), parameters=["a"], draws=draws)


def test_bad_scaling_input_names_the_field():
    prior = JointPrior(["a"], {"a": Normal(0.0, 1.0)})
    with pytest.raises(HsiloopError, match="scale_prior: factor must be a finite number > 0, received nan"):
        scale_prior(prior, float("nan"), parameters=["a"], draws=np.zeros((3, 1)))
    with pytest.raises(HsiloopError, match="scale_prior: factor must be a finite number > 0, received True"):
        scale_prior(prior, True, parameters=["a"], draws=np.zeros((3, 1)))  # a bool is not a width's scaling
    with pytest.raises(HsiloopError, match=r"parameters must be among the prior's \(a\), received \['b'\]"):
        scale_prior(prior, 2.0, parameters=["b"], draws=np.zeros((3, 1)))
    with pytest.raises(HsiloopError, match=r"draws must be \(n, 1\) with n > 0.*received shape \(3, 2\)"):
        scale_prior(prior, 2.0, parameters=["a"], draws=np.zeros((3, 2)))


def _pi_result(seed: int, *, ti_lo: float = 0.5, ti_hi: float = 2.0):
    """A PI on the thesis' structure (Table 3.1, Table 4.3), with stand-in posterior draws inside its boxes."""
    model = ClosedLoop(SDOF(), [PI()])
    spec = thesis_priors("table_3_1", "structure").merged(thesis_priors("table_4_3", "occupant1", ("kp", "ti")))
    names = list(model.parameter_names)
    prior = JointPrior(names, spec.blocks)
    rng = np.random.default_rng(seed)
    cols = []
    for n in names:
        if n == "occupant1.ti":
            cols.append(rng.uniform(ti_lo, ti_hi, 500))
        elif isinstance(prior.blocks[n], Uniform):
            lo, hi = float(prior.blocks[n].lower), float(prior.blocks[n].upper)
            cols.append(rng.uniform(lo + 0.4 * (hi - lo), lo + 0.6 * (hi - lo), 500))
        else:
            cols.append(prior.blocks[n].sample(rng, 500).ravel())
    draws = np.column_stack(cols)
    return SimpleNamespace(model=model, prior=prior, samples=lambda: draws, likelihood=None)


@pytest.mark.parametrize("scope", ["occupants", "controllers"])
def test_width_changes_of_a_pi_are_its_two_boxes_volume_exactly(scope):
    # kp and ti have uniform boxes (Table 4.3): ln Z moves by -2 ln f wherever the scaled boxes hold the draws.
    changes = width_changes(_pi_result(3), 7, factors=(0.5, 10.0), scope=scope, n_draws=300)
    assert [c.factor for c in changes] == [0.5, 10.0]
    for c in changes:
        assert set(c.scaled) == {"occupant1.kp", "occupant1.ti"} and c.unscaled == ()
        assert c.log_z_change == pytest.approx(-2 * np.log(c.factor), abs=1e-12) and c.reason is None
    # Draws spread over the whole ti box cannot be held by a box half as wide: cut, with the reason.
    box = thesis_priors("table_4_3", "occupant1", ("ti",)).blocks["occupant1.ti"]
    cut = width_changes(_pi_result(3, ti_lo=float(box.lower) + 1e-6, ti_hi=float(box.upper) - 1e-6), 7, factors=(0.5,))
    assert cut[0].log_z_change is None and cut[0].reason


def test_the_sensitivity_reads_a_given_base_and_moves_every_2lnk_by_the_volume_change():
    # With the bases given, no integration is run (the stand-ins carry no likelihood).
    results = {"PI": _pi_result(1), "PI again": _pi_result(2)}
    out = prior_sensitivity(results, 4, factors=(10.0,), base_log_z={"PI": -10.0, "PI again": -13.0})
    assert out["base"].two_ln_k["PI"]["PI again"] == pytest.approx(6.0)
    entry = out[10.0]
    assert entry["change"]["PI"]["PI again"] == pytest.approx(0.0, abs=1e-9)
    assert entry["log_z_change"] == pytest.approx({"PI": -2 * np.log(10.0), "PI again": -2 * np.log(10.0)})
    assert entry["cut"] == [] and entry["scope"] == "occupants"
    with pytest.raises(HsiloopError, match="model_evidence: the calibration result carries no likelihood"):
        prior_sensitivity(results, 4, factors=(10.0,), base_log_z={"PI": -10.0})


def test_bad_sensitivity_input_names_the_field():
    result = _pi_result(1)
    with pytest.raises(HsiloopError, match="width_changes: scope must be 'occupants' or 'controllers', received 'all'"):
        width_changes(result, 1, scope="all")
    with pytest.raises(HsiloopError, match="width_changes: n_draws must be an integer >= 100, received 5"):
        width_changes(result, 1, n_draws=5)
    with pytest.raises(
        HsiloopError, match="prior_sensitivity: each of factors must be a finite number > 0, received -1"
    ):
        prior_sensitivity({"PI": result}, 1, factors=(-1,))
    with pytest.raises(HsiloopError, match="prior_sensitivity: base_log_z must hold finite numbers"):
        prior_sensitivity({"PI": result}, 1, base_log_z={"PI": float("nan")})
    with pytest.raises(HsiloopError, match="prior_sensitivity: normalisation must be 'thesis' or 'renormalised'"):
        prior_sensitivity({"PI": result}, 1, normalisation="stable")


def _conjugate_result(prior_sd: float, seed: int):
    """The conjugate normal as a calibration: its prior, exact posterior draws, its likelihood, and ln Z(sd)."""
    prior, draws, log_z = _conjugate(prior_sd, np.random.default_rng(seed))
    again = np.random.default_rng(seed)  # the same x and y as _conjugate drew
    x = again.normal(size=(40, 2))
    y = x @ (prior_sd * again.normal(size=2)) + 0.5 * again.normal(size=40)

    def log_likelihood(theta):
        residual = y[None, :] - np.atleast_2d(theta) @ x.T
        return -0.5 * np.sum(residual**2, axis=1) / 0.25 - 40 * np.log(0.5 * np.sqrt(2 * np.pi))

    model = SimpleNamespace(parameter_names=("b0", "b1"), parameter_slices=(slice(0, 0), slice(0, 2)))
    return SimpleNamespace(model=model, prior=prior, samples=lambda: draws, likelihood=log_likelihood), log_z


@pytest.mark.parametrize(
    ("prior_sd", "factor", "seed"),
    [(0.01, 10.0, 100), (0.01, 10.0, 106), (0.3, 0.1, 100), (0.3, 0.1, 102), (0.3, 0.1, 107)],
)
def test_where_the_draws_cannot_tell_new_draws_match_the_conjugate_closed_form(prior_sd, factor, seed):
    # A ten times wider prior on a prior-dominated parameter, and a ten times narrower one that conflicts with the
    # data: the importance weights' k is above 0.5, so transitional MCMC makes new draws. Over 8 seeds of each
    # (one-off, 2026-12-21) the error was at most 0.09 nats and 3.3 reported errors (three runs' spread
    # underestimates it a little); 0.15 nats against changes of 0.1-22 nats.
    result, log_z = _conjugate_result(prior_sd, seed)
    change = width_changes(result, seed, factors=(factor,))[0]
    assert change.ratio.pareto_k > MAX_PARETO_K and change.method == "tempered" and change.reason is None
    exact = log_z(prior_sd * factor) - log_z(prior_sd)
    assert abs(change.log_z_change - exact) < 0.15 and 0 < change.error < 0.1
    # Without new draws the change is not told, and the reason says why.
    untold = width_changes(result, seed, factors=(factor,), tempered=False)[0]
    assert untold.log_z_change is None and untold.method is None and "Pareto k" in untold.reason
