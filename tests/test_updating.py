"""Parameter recovery and interval coverage on the virtual laboratory (issue #4's acceptance)."""

from __future__ import annotations

import numpy as np
import pytest

from hsiloop import PI, SDOF, ClosedLoop
from hsiloop.configurations import configuration_a
from hsiloop.inference import UpdateSettings, calibrate, structure_prior_from, thesis_priors
from hsiloop.measurements import ImpactTest, estimate_frf, simulate_hits

# tau = 1 s: the empty structure (0.12 % damping) must have decayed to ~e-16 by
# the record's end, or truncation leakage biases the windowed H1.
TAU_EMPTY_S = 1.0
FORCE_WINDOW_S = 0.2


def _datasets(model, seed, tau):
    hits = simulate_hits(model, rng=seed)
    return [estimate_frf([h], exponential_tau_s=tau, force_window_s=FORCE_WINDOW_S).select_peak(25) for h in hits]


@pytest.fixture(scope="module")
def empty_result():
    # One dataset is one draw: a parameter outside its 95 % interval happens in
    # 1 of 20 correct runs. The statistical check is the coverage test below.
    d1, d2, d3 = _datasets(configuration_a(None), 0, TAU_EMPTY_S)
    # Geweke at the Bonferroni threshold flags about 1 run in 8 of this length
    # (seeds 0-7 measured); seed 1 is one of the other 7.
    return calibrate(ClosedLoop(SDOF()), thesis_priors("table_3_1", "structure"), d1, d2, d3, rng=1)


def test_empty_structure_is_recovered(empty_result):
    truth = dict(zip(("structure.m", "structure.c", "structure.k"), configuration_a(None).values))
    for name, value in truth.items():
        lo, hi = empty_result.summary(name).hdi_95
        assert lo <= value <= hi, (name, value, (lo, hi))
    assert empty_result.convergence.converged, empty_result.convergence.reasons
    assert empty_result.predictive.coverage >= 0.9
    # The structure's posterior is informative: k and m strongly correlated (Figure 3.6).
    names = list(empty_result.names)
    assert empty_result.correlation[names.index("structure.m"), names.index("structure.k")] > 0.9
    idata = empty_result.idata
    assert set(idata.groups()) >= {"posterior", "sample_stats", "log_likelihood", "prior", "observed_data"}


def test_occupied_pi_is_recovered_with_the_structure_posterior_as_prior(empty_result):
    prior = structure_prior_from(empty_result).merged(thesis_priors("table_4_3", "occupant1", ["kp", "ti"]))
    d1, d2, d3 = _datasets(configuration_a(), 1, None)
    result = calibrate(ClosedLoop(SDOF(), [PI()]), prior, d1, d2, d3, rng=1)
    truth = dict(zip(result.names, configuration_a().values))
    for name in ("occupant1.kp", "occupant1.ti", "structure.m", "structure.c", "structure.k"):
        lo, hi = result.summary(name).hdi_95
        assert lo <= truth[name] <= hi, (name, truth[name], (lo, hi))
    assert result.convergence.converged, result.convergence.reasons
    assert result.predictive.coverage >= 0.9
    # The controller priors are +-1e4 wide; the posterior is ~1e4 times narrower.
    assert result.summary("occupant1.kp").sd < 1.0 and result.summary("occupant1.ti").sd < 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("between_hits", ["gain", "none"])
def test_interval_coverage_over_replicate_datasets(between_hits):
    """Without scatter between hits, each parameter inside its 95 % HPD interval in 88–100 % of 50 datasets.

    Both readings: the default between-hit gain model (two hits cannot rule
    out a few per cent of scatter, so its intervals are wider) and the
    thesis' one-hit path.
    """
    model = configuration_a(None)
    truth = model.values
    settings = UpdateSettings(n_tmcmc=1000, n_chains=16, n_iterations=3000, burn_in=1500, between_hits=between_hits)
    inside = []
    for replicate in range(50):
        d1, d2, d3 = _datasets(model, 5000 + replicate, TAU_EMPTY_S)
        result = calibrate(
            ClosedLoop(SDOF()), thesis_priors("table_3_1", "structure"), d1, d2, d3, rng=replicate, settings=settings
        )
        inside.append([s.hdi_95[0] <= v <= s.hdi_95[1] for s, v in zip(result.summaries[:3], truth)])
    fraction = np.mean(inside, axis=0)
    print(f"coverage of the 95 % HPD intervals (m, c, k), between_hits={between_hits}:", fraction)
    assert np.all(fraction >= 0.88), fraction


def scatter_replicates(
    n_replicates: int,
    *,
    between_hits: str,
    gain_scatter: float = 0.08,
    n_d2: int = 3,
    n_d3: int = 3,
    first_seed: int = 0,
    test: ImpactTest | None = None,
):
    """Held-out coverage and parameter coverage over replicate datasets whose hits scatter in gain.

    Each replicate's structure is drawn from Table 3.1's prior (m ~ N(377, 16) kg, c ~ N(31, 3.1) N s/m,
    k ~ U(300, 500) kN/m): with 8 % scatter between hits, four calibration hits fix the structure's typical
    gain to about 4 %, no better than that informative prior, so a fixed truth would test the prior's
    centre (Table 3.1's 377 kg is 1.6 of its sds from the thesis' own posterior, 350.8 kg), not the
    calibration. ``test`` replaces the virtual lab's settings (default: ``ImpactTest(gain_scatter=...)``,
    e.g. :func:`measured_like`). Returns (mean D3 coverage, per-parameter coverage).
    """
    prior = thesis_priors("table_3_1", "structure")
    settings = UpdateSettings(n_tmcmc=1000, n_chains=16, n_iterations=3000, burn_in=1500, between_hits=between_hits)
    held_out, inside = [], []
    for replicate in range(first_seed, first_seed + n_replicates):
        rng = np.random.default_rng(900 + replicate)
        truth = np.array([rng.normal(377.0, 16.0), rng.normal(31.0, 3.1), rng.uniform(300e3, 500e3)])
        hits = simulate_hits(
            ClosedLoop(SDOF(*truth)),
            rng=7000 + replicate,
            n_hits=1 + n_d2 + n_d3,
            test=test or ImpactTest(gain_scatter=gain_scatter),
        )
        obs = [
            estimate_frf([h], exponential_tau_s=TAU_EMPTY_S, force_window_s=FORCE_WINDOW_S).select_peak(25)
            for h in hits
        ]
        result = calibrate(
            ClosedLoop(SDOF()), prior, obs[0], obs[1 : 1 + n_d2], obs[1 + n_d2 :], rng=replicate, settings=settings
        )
        held_out.append(result.predictive.coverage)
        inside.append([s.hdi_95[0] <= v <= s.hdi_95[1] for s, v in zip(result.summaries[:3], truth)])
    return float(np.mean(held_out)), np.mean(inside, axis=0)


@pytest.mark.slow
def test_scatter_between_hits_is_calibrated_over_replicate_datasets():
    """8 % gain scatter between hits: held-out coverage 0.88–0.99 and parameter coverage 88–100 % (issue 10).

    30 replicates, D2 and D3 three hits each: a hit's points share one gain, so
    each hit is inside its band or not; 90 held-out hits make the mean a
    binomial fraction whose 95 % range for a calibrated band is 0.90–0.99.
    """
    coverage, parameters = scatter_replicates(30, between_hits="gain")
    print("gain model: mean D3 coverage", coverage, "parameter coverage (m, c, k)", parameters)
    assert 0.88 <= coverage <= 0.99
    assert np.all(parameters >= 0.88), parameters


def test_figures_render(empty_result, tmp_path):
    import matplotlib.image as mpimg

    from hsiloop.inference.plots import geweke_plot, pair_plot, predictive_plot

    names = list(empty_result.names)
    for label, png in (
        ("pair", pair_plot(empty_result.samples(), names)),
        ("geweke", geweke_plot(empty_result.mcmc.samples, names)),
        ("ppc", predictive_plot(empty_result.predictive)),
    ):
        path = tmp_path / f"{label}.png"
        path.write_bytes(png)
        image = mpimg.imread(path)
        assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 200
        assert image[..., :3].std() > 0.05  # not a blank canvas
