"""The verdict's wording: evidence and prediction, ties, and every provisional case."""

from __future__ import annotations

import pytest

from hsiloop.study.report import _verdict
from hsiloop.study.summary_types import StudySummary
from hsiloop.study.verdict import condition_verdict, width_overturn


def _moment(mean: float) -> dict:
    return {"mean": mean, "sd": 0.01, "hdi_95": [mean - 0.02, mean + 0.02]}


def _calibration(converged: bool = True) -> dict:
    return {
        "parameters": {"x": {**_moment(1.0), "ess_bulk": 800.0, "rhat": 1.0, "geweke_z": 0.5}},
        "diagnostics": {
            "max_abs_geweke_z": 0.5,
            "min_ess": 800.0 if converged else 40.0,
            "max_rhat": 1.0 if converged else 1.2,
            "converged": converged,
            "reasons": [] if converged else ["max R-hat 1.2 > 1.01"],
        },
        "ppc_coverage": 0.95,
        "preliminary_fit": {"rmse": 1e-3, "theta": {"x": 1.0}},
        "n_draws": 4000,
        "predictive_scores": {"heldout_d3": None, "loo": None},
    }


def _ranking(kind: str, elpd: dict[str, float], pair_se: dict[frozenset, float]) -> dict:
    """A predictive ranking (summary.json's layout) from each model's elpd and each pair's paired standard error."""
    order = sorted(elpd, key=lambda m: -elpd[m])
    best = order[0]

    def se(a: str, b: str) -> float:
        return pair_se[frozenset((a, b))]

    return {
        "kind": kind,
        "order": order,
        "models": {
            m: {
                "elpd": elpd[m],
                "se": 3.0,
                "difference_from_best": elpd[best] - elpd[m],
                "difference_se": 0.0 if m == best else se(best, m),
                "differences": {o: {"difference": elpd[m] - elpd[o], "se": se(m, o)} for o in order if o != m},
            }
            for m in order
        },
    }


def _pairs(pi_pid: float, pi_pd: float, pid_pd: float) -> dict[frozenset, float]:
    return {frozenset(("PI", "PID")): pi_pid, frozenset(("PI", "PD")): pi_pd, frozenset(("PID", "PD")): pid_pd}


def _document(
    *,
    two_ln_k: float = 8.0,
    converged: bool = True,
    other_best: str = "PI",
    heldout_gap: float = 5.0,
    heldout_se: float = 1.0,
    sensitivity_change: float = 1.0,
    agree: bool = True,
    normalisation: str = "renormalised",
    scope: str = "occupants",
    cut: tuple[str, ...] = (),
    evidence: dict[str, dict[str, float]] | None = None,
) -> dict:
    """A complete study summary (summary.json's layout) with three candidates on condition A."""
    models = {
        m: {
            **_calibration(converged or m != "PI"),
            "occupant": m,
            "occupant_name": "P1",
            "condition": "A",
            "status": "ok",
            "log_evidence": {
                method: {
                    "value": value,
                    "error": 0.01,
                    "normalisation": normalisation,
                    "n_evaluations": 1000,
                    **dict.fromkeys(
                        ("log_prior_mass", "log_prior_mass_error", "value_thesis_normalisation", "value_renormalised")
                    ),
                }
                for method, value in (evidence or {}).get(m, {}).items()
            },
            "evidence_methods_agree": agree or m != "PI",
            "occupied_modes": [{"frequency_hz": _moment(5.0), "damping_ratio": _moment(0.04)}],
            "occupant_modes": [],
        }
        for m in ("PI", "PID", "PD")
    }
    other_order = ["PI", "PID", "PD"] if other_best == "PI" else [other_best, "PI", "PD"]
    matrix = {
        "PI": {"PI": 0.0, "PID": two_ln_k, "PD": 40.0},
        "PID": {"PI": -two_ln_k, "PID": 0.0, "PD": 32.0},
        "PD": {"PI": -40.0, "PID": -32.0, "PD": 0.0},
    }
    selection = {
        "order": ["PI", "PID", "PD"],
        "best": "PI",
        "method": "vegas",
        "best_over_next": {"two_ln_k": two_ln_k, "label": "strong"},
        "posterior_probability": {"PI": 0.98, "PID": 0.02, "PD": 0.0},
        "other_normalisation": {
            "normalisation": "renormalised" if normalisation == "thesis" else "thesis",
            "order": other_order,
            "bayes_factors_2lnK": {},
            "best_over_next": {"two_ln_k": 12.0, "label": "very strong"},
        },
        "prediction": {
            "heldout_d3": _ranking(
                "heldout_d3", {"PI": 100.0, "PID": 100.0 - heldout_gap, "PD": 50.0}, _pairs(heldout_se, 4.0, 4.0)
            ),
            "loo": _ranking("loo", {"PI": 90.0, "PID": 89.0, "PD": 40.0}, _pairs(1.0, 4.0, 4.0)),
        },
        "prior_sensitivity": {
            factor: {
                "change_2lnK": {"PI": {"PI": 0.0, "PID": sign * sensitivity_change, "PD": change_pd}},
                "scaled_parameters": {"PI": ["occupant1.kp"]},
                "posterior_cut": list(cut if factor == "10" else ()),
                "cut_reasons": {
                    m: "a scaled box cannot hold the posterior's draws" for m in (cut if factor == "10" else ())
                },
                "pareto_k": {"PI": None},
                "change_log_z": {"PI": 0.0},
                "change_log_z_error": {"PI": 0.0},
                "method": {"PI": "importance"},
                "scope": scope,
            }
            for factor, sign, change_pd in (("0.1", 1.0, 0.5), ("10", -1.0, None))
        },
    }
    return {
        "description": "",
        "source": "test.toml",
        "seed": 1,
        "error_form": "magnitude",
        "evidence_normalisation": normalisation,
        "evidence_normalisation_note": normalisation,
        "conditions": {},
        "structure": {
            **_calibration(),
            "model": "SDOF",
            "condition": "empty",
            "modes": [{"frequency_hz": _moment(5.3), "damping_ratio": _moment(0.01)}],
            "priors": {},
        },
        "models": models,
        "bayes_factors_2lnK": matrix,
        "model_selection": {"A": selection},
        "groups": {},
        "people": {},
        "failures": {},
        "between_hits": "",
        "warnings": [],
        "run_times_s": {},
    }


def _summary(**options) -> StudySummary:
    return StudySummary.model_validate(_document(**options))


def test_a_clear_verdict_names_both_criteria_and_is_not_provisional():
    v = condition_verdict(_summary(), "A")
    text = v.text()
    assert (
        "By evidence (prior renormalised over the stable region) the best model is PI: 2 ln K = 8.0 over PID (strong)."
        in text
    )
    assert (
        "By prediction (log score of the held-out hits D3) the best model is PI, 5.0 ± 1.0 nats ahead of PID." in text
    )
    assert "The data tell the leaders apart." in text
    assert not v.provisional and "Provisional" not in text


def test_an_unconverged_winner_makes_it_provisional():
    v = condition_verdict(_summary(converged=False), "A")
    text = v.text()
    assert "PI [NOT CONVERGED]: 2 ln K = 8.0" in text and "(strong, provisional)" in text
    assert "Provisional: PI's chains did not converge." in text


def test_normalisations_that_disagree_make_it_provisional():
    text = condition_verdict(_summary(other_best="PID"), "A").text()
    assert "(strong, provisional)" in text
    assert "the thesis' reading of the stability constraint picks PID instead (2 ln K = 12.0 over PI)" in text


@pytest.mark.parametrize("scope", ["occupants", "controllers"])
def test_a_prior_width_that_changes_the_winner_makes_it_provisional(scope):
    text = condition_verdict(_summary(sensitivity_change=9.0, scope=scope), "A").text()
    assert f"scaling the {scope}' prior widths by 10 makes PID beat PI" in text and "(strong, provisional)" in text
    assert (
        "Provisional" not in condition_verdict(_summary(sensitivity_change=7.0), "A").text()
    )  # 8 - 7 > 0: same winner


def test_evidence_methods_that_disagree_make_it_provisional():
    text = condition_verdict(_summary(agree=False), "A").text()
    assert "the two evidence methods disagree on PI's ln Z" in text and "(strong, provisional)" in text


def test_evidence_methods_apart_by_less_than_could_change_the_winner_leave_it_standing():
    # The demo's configuration A (2026-12-21): PI by Vegas 376.01 +- 0.002, by TMCMC 376.15 +- 0.035, four
    # combined errors apart, against a 14-nat lead over PID: at their least favourable 2 ln K is still 28.3.
    apart = {"PI": {"vegas": 376.01, "tmcmc": 376.15}, "PID": {"vegas": 361.60, "tmcmc": 361.86}}
    text = condition_verdict(_summary(agree=False, two_ln_k=28.8, evidence=apart), "A").text()
    assert "evidence methods disagree" not in text and "Provisional" not in text
    # A gap that could tie them: 2 ln K = 3.0 by Vegas, 2 (376.01 - 375.30) = 1.4 < 2 at the least favourable.
    close = {"PI": {"vegas": 376.01, "tmcmc": 376.15}, "PID": {"vegas": 374.51, "tmcmc": 375.30}}
    text = condition_verdict(_summary(agree=False, two_ln_k=3.0, evidence=close), "A").text()
    assert "Provisional: the two evidence methods disagree on PI's ln Z." in text and "(positive, provisional)" in text


def test_tied_predictions_say_the_data_cannot_tell():
    v = condition_verdict(_summary(heldout_gap=1.5, heldout_se=1.0), "A")
    text = v.text()
    assert v.prediction_tied
    assert "PI and PID cannot be told apart (PI ahead by 1.5 ± 1.0 nats, within 2 standard errors)" in text
    assert "The held-out data cannot tell PI from PID" in text and "rests on the priors" in text


def test_tied_evidence_is_not_called_strong():
    text = condition_verdict(_summary(two_ln_k=1.2), "A").text()
    assert "PI and PID cannot be told apart (2 ln K = 1.2)" in text and "strong" not in text


def test_evidence_and_prediction_that_pick_different_models_are_both_named():
    s = _document()
    s["model_selection"]["A"]["prediction"]["heldout_d3"] = _ranking(
        "heldout_d3", {"PID": 100.0, "PI": 95.0, "PD": 50.0}, _pairs(1.0, 4.0, 4.0)
    )
    text = condition_verdict(StudySummary.model_validate(s), "A").text()
    assert (
        "By prediction (log score of the held-out hits D3) the best model is PID, 5.0 ± 1.0 nats ahead of PI." in text
    )
    assert "Evidence and prediction disagree" in text


@pytest.mark.parametrize(
    "runner, evidence_best, third, beaten_by",
    [
        # the prediction leaders tie with each other, yet both lie 4 standard errors ahead of the evidence winner
        ((1.0, 1.0), (4.0, 1.0), 1.0, "PID"),
        # the leaders are told apart, but the evidence winner is within two standard errors of the best
        ((5.0, 1.0), (3.0, 2.0), 2.0, None),
        # the best predictor is uncertain against the evidence winner (1.5 se), the runner-up is clearly ahead of
        # it (2.5 se): a rule that looks only at the best misses this
        ((0.5, 1.0), (3.0, 2.0), 1.0, "PD"),
    ],
)
def test_prediction_rejects_the_evidence_winner_against_every_candidate(runner, evidence_best, third, beaten_by):
    s = _document()
    elpd = {"PID": 100.0, "PD": 100.0 - runner[0], "PI": 100.0 - evidence_best[0]}
    pairs = {
        frozenset(("PID", "PD")): runner[1],
        frozenset(("PID", "PI")): evidence_best[1],
        frozenset(("PD", "PI")): third,
    }
    s["model_selection"]["A"]["prediction"]["heldout_d3"] = _ranking("heldout_d3", elpd, pairs)
    v = condition_verdict(StudySummary.model_validate(s), "A")
    assert v.evidence_best == "PI" and v.evidence_best_beaten_by == beaten_by
    assert v.prediction_rejects_evidence_best is (beaten_by is not None)
    if beaten_by is None:
        assert "Evidence and prediction disagree" not in v.text()
    else:
        gap, se = elpd[beaten_by] - elpd["PI"], pairs[frozenset((beaten_by, "PI"))]
        sentence = (
            "Evidence and prediction disagree: PI's advantage in evidence comes from its prior, not from predicting "
            f"a new hit better than {beaten_by} ({gap:.1f} ± {se:.1f} nats behind)."
        )
        assert sentence in v.text()


@pytest.mark.parametrize("heldout_rejects", [False, True])
def test_psis_loo_that_puts_another_model_clearly_ahead_also_says_evidence_and_prediction_disagree(heldout_rejects):
    """The benchmark's PID persons: the held-out hit does not reject the SDOF body that wins by evidence, PSIS-LOO does."""
    s = _document()
    s["model_selection"]["A"]["prediction"]["loo"] = _ranking(
        "loo", {"PID": 100.0, "PI": 88.0, "PD": 40.0}, _pairs(4.0, 6.0, 6.0)
    )
    if heldout_rejects:
        s["model_selection"]["A"]["prediction"]["heldout_d3"] = _ranking(
            "heldout_d3", {"PID": 100.0, "PI": 95.0, "PD": 50.0}, _pairs(1.0, 4.0, 4.0)
        )
    v = condition_verdict(StudySummary.model_validate(s), "A")
    assert v.loo_beaten_by == "PID" and (v.loo_shortfall, v.loo_shortfall_se) == (12.0, 4.0)
    assert v.prediction_rejects_evidence_best
    assert v.evidence_best_beaten_by == ("PID" if heldout_rejects else None)
    loo_part = "predicting the calibration points, each left out, better than PID (12.0 ± 4.0 nats behind) (PSIS-LOO)"
    if heldout_rejects:
        expected = (
            "Evidence and prediction disagree: PI's advantage in evidence comes from its prior, not from predicting a "
            f"new hit better than PID (5.0 ± 1.0 nats behind) or from {loo_part}."
        )
    else:
        expected = (
            f"Evidence and prediction disagree: PI's advantage in evidence comes from its prior, not from {loo_part}."
        )
    assert expected in v.text()
    written = v.summary().model_dump(mode="json")  # what summary.json holds: absent keys left out
    assert written["evidence_best_beaten_by_loo"] == "PID" and written["text"] == v.text()
    assert ("evidence_best_beaten_by" in written) is heldout_rejects
    # 11 nats at 6 se would not do it: the rule is the held-out one, two paired standard errors.
    s["model_selection"]["A"]["prediction"]["loo"] = _ranking(
        "loo", {"PID": 100.0, "PI": 89.0, "PD": 40.0}, _pairs(6.0, 6.0, 6.0)
    )
    assert condition_verdict(StudySummary.model_validate(s), "A").loo_beaten_by is None


def test_psis_loo_rejects_the_evidence_winner_where_no_held_out_hit_was_scored():
    s = _document()
    s["model_selection"]["A"]["prediction"] = {
        "loo": _ranking("loo", {"PID": 100.0, "PI": 88.0, "PD": 40.0}, _pairs(4.0, 6.0, 6.0))
    }
    v = condition_verdict(StudySummary.model_validate(s), "A")
    assert v.prediction_order == () and v.loo_beaten_by == "PID"
    assert "not from predicting the calibration points, each left out, better than PID (12.0 ± 4.0 nats behind)" in (
        v.text()
    )


def test_the_thesis_normalisation_still_names_the_winner():
    # issue 13's report bug: with normalisation = "thesis" the verdict lost the best model and its 2 ln K.
    text = condition_verdict(_summary(normalisation="thesis"), "A").text()
    assert "By evidence (the thesis' normalisation) the best model is PI: 2 ln K = 8.0 over PID (strong)." in text
    text = condition_verdict(_summary(normalisation="thesis", other_best="PID"), "A").text()
    assert "the renormalised reading of the stability constraint picks PID instead" in text


def test_one_model_gives_no_verdict():
    s = _document()
    s["model_selection"]["A"] = {"order": ["PI"], "posterior_probability": {"PI": 1.0}, "method": "vegas"}
    assert condition_verdict(StudySummary.model_validate(s), "A") is None


@pytest.mark.parametrize("gap, se, tied", [(3.9, 2.0, True), (4.1, 2.0, False)])
def test_the_prediction_tie_is_two_standard_errors(gap, se, tied):
    assert condition_verdict(_summary(heldout_gap=gap, heldout_se=se), "A").prediction_tied is tied


@pytest.mark.parametrize("normalisation", ["thesis", "renormalised"])
def test_the_reports_verdict_names_the_winner_under_both_normalisations(normalisation):
    # issue 13: the report's verdict paragraph, from the typed summary, under either reading.
    html = _verdict(_summary(normalisation=normalisation))
    reading = (
        "the thesis&#x27; normalisation" if normalisation == "thesis" else "prior renormalised over the stable region"
    )
    assert f"By evidence ({reading}) the best model is PI: 2 ln K = 8.0 over PID (strong)." in html
    assert "Posterior probability of PI 0.980" in html
    other = "the renormalised reading" if normalisation == "thesis" else "the thesis' reading"
    assert f"Under {other}" in html and "PI by 2 ln K = 12.0" in html


def test_a_summary_with_a_wrong_type_fails_where_it_is_built():
    s = _document()
    s["models"]["PI"]["ppc_coverage"] = "most"
    with pytest.raises(ValueError, match="ppc_coverage"):
        StudySummary.model_validate(s)
    with pytest.raises(ValueError, match="frozen"):
        _summary().seed = 2


@pytest.mark.parametrize(
    "gap, se, doubted",
    [
        (5.0, 1.0, True),  # PID, which is PI at td -> 0, predicts 5 se and 5 nats worse: it missed PI's fit
        (0.8, 0.1, False),  # 8 se, but less than its one extra parameter's price: an extra parameter's spread
        (3.0, 2.0, False),  # more than the price, but within 2 se
    ],
)
def test_a_model_predicting_worse_than_one_it_nests_is_doubted(gap, se, doubted):
    from hsiloop.study.doubts import nesting_doubts

    s = _summary(heldout_gap=gap, heldout_se=se)
    doubts = nesting_doubts(s.models, s.model_selection)
    expected = (
        f"PID (condition A): its log score of the held-out hits D3 is {gap:.1f} ± {se:.1f} nats below that of PI, "
        "which it contains as td -> 0: its chains, or its prior, miss the simpler model's fit"
    )
    assert doubts == ((expected,) if doubted else ())  # PD, far below PID, is nested in it, not nesting it


def test_a_leader_whose_draws_cannot_tell_the_width_sensitivity_is_named():
    text = condition_verdict(_summary(cut=("PID",)), "A").text()
    assert "The prior-width sensitivity cannot check this verdict for PID at x10" in text
    assert "cannot check" not in condition_verdict(_summary(cut=("PD",)), "A").text()  # not a leader
    assert "cannot check" not in condition_verdict(_summary(), "A").text()


def test_width_overturn_names_the_first_candidate_whose_scaled_2lnk_turns_negative():
    two_ln_k = {"PI": 0.0, "PID": 3.0, "PD": 12.0}
    assert width_overturn(two_ln_k, {"PI": 0.0, "PID": -2.9, "PD": -11.0}, "PI") is None
    assert width_overturn(two_ln_k, {"PI": 0.0, "PID": -3.1, "PD": -13.0}, "PI") == "PID"
    # A change the draws cannot tell checks nothing.
    assert width_overturn(two_ln_k, {"PI": 0.0, "PID": None, "PD": -13.0}, "PI") == "PD"
    assert width_overturn(two_ln_k, {"PI": None, "PID": None, "PD": None}, "PI") is None


def test_a_vegas_map_centred_outside_the_support_is_doubted_with_the_other_methods_value():
    from hsiloop.evidence.estimate import EvidenceEstimate
    from hsiloop.study.doubts import _evidence_doubts

    def estimate(method, value, error, **details):
        return EvidenceEstimate(method, value, error, "thesis", details=details)

    off = estimate("vegas", 1155.46, 0.20, centre_in_support=False, agree=False)
    doubts = _evidence_doubts(
        {
            "PID": {"vegas": off, "tmcmc": estimate("tmcmc", 1157.56, 0.17, agree=False)},
            "PI": {"vegas": estimate("vegas", 1180.0, 0.01, centre_in_support=True)},
            "PD": {"tmcmc": estimate("tmcmc", 1150.0, 0.1)},
        }
    )
    expected = (
        "PID: the mean of its posterior draws lies outside the prior's support (draws in several modes, or curved "
        "around an excluded region), where Vegas converges slowly and its error may not hold the miss; TMCMC's "
        "ln Z disagrees (1157.56 +- 0.17 against 1155.46 +- 0.20)"
    )
    assert doubts == [expected]
    assert "was not computed" in _evidence_doubts({"PID": {"vegas": off}})[0]
