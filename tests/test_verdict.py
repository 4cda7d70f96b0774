"""The verdict's wording: evidence and prediction, ties, and every provisional case."""

from __future__ import annotations

import copy

import pytest

from hsiloop.study.verdict import condition_verdict


def _summary(
    *,
    two_ln_k: float = 8.0,
    converged: bool = True,
    other_best: str = "PI",
    heldout_gap: float = 5.0,
    heldout_se: float = 1.0,
    sensitivity_change: float = 1.0,
    agree: bool = True,
    normalisation: str = "renormalised",
) -> dict:
    models = {
        m: {"status": "ok", "diagnostics": {"converged": True}, "evidence_methods_agree": True}
        for m in ("PI", "PID", "PD")
    }
    models["PI"]["diagnostics"]["converged"] = converged
    models["PI"]["evidence_methods_agree"] = agree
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
            "best_over_next": {"two_ln_k": 12.0, "label": "very strong"},
        },
        "prediction": {
            "heldout_d3": {
                "order": ["PI", "PID", "PD"],
                "models": {
                    "PI": {"elpd": 100.0, "se": 3.0, "difference_from_best": 0.0, "difference_se": 0.0},
                    "PID": {
                        "elpd": 100.0 - heldout_gap,
                        "se": 3.0,
                        "difference_from_best": heldout_gap,
                        "difference_se": heldout_se,
                    },
                    "PD": {"elpd": 50.0, "se": 3.0, "difference_from_best": 50.0, "difference_se": 4.0},
                },
            },
            "loo": {"order": ["PI", "PID", "PD"], "models": {}},
        },
        "prior_sensitivity": {
            "0.1": {"change_2lnK": {"PI": {"PI": 0.0, "PID": sensitivity_change, "PD": 0.5}}},
            "10": {"change_2lnK": {"PI": {"PI": 0.0, "PID": -sensitivity_change, "PD": None}}},
        },
    }
    return {
        "model_selection": {"A": selection},
        "models": models,
        "bayes_factors_2lnK": matrix,
        "evidence_normalisation": normalisation,
    }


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


def test_a_prior_width_that_changes_the_winner_makes_it_provisional():
    text = condition_verdict(_summary(sensitivity_change=9.0), "A").text()
    assert "scaling the controllers' prior widths by 10 makes PID beat PI" in text and "(strong, provisional)" in text
    assert (
        "Provisional" not in condition_verdict(_summary(sensitivity_change=7.0), "A").text()
    )  # 8 - 7 > 0: same winner


def test_evidence_methods_that_disagree_make_it_provisional():
    text = condition_verdict(_summary(agree=False), "A").text()
    assert "the two evidence methods disagree on PI's ln Z" in text and "(strong, provisional)" in text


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
    s = _summary()
    heldout = s["model_selection"]["A"]["prediction"]["heldout_d3"]
    heldout["order"] = ["PID", "PI", "PD"]
    heldout["models"]["PI"] = {"elpd": 95.0, "se": 3.0, "difference_from_best": 5.0, "difference_se": 1.0}
    text = condition_verdict(s, "A").text()
    assert (
        "By prediction (log score of the held-out hits D3) the best model is PID, 5.0 ± 1.0 nats ahead of PI." in text
    )
    assert "Evidence and prediction disagree" in text


def test_the_thesis_normalisation_still_names_the_winner():
    # issue 13's report bug: with normalisation = "thesis" the verdict lost the best model and its 2 ln K.
    text = condition_verdict(_summary(normalisation="thesis"), "A").text()
    assert "By evidence (the thesis' normalisation) the best model is PI: 2 ln K = 8.0 over PID (strong)." in text
    text = condition_verdict(_summary(normalisation="thesis", other_best="PID"), "A").text()
    assert "the renormalised reading of the stability constraint picks PID instead" in text


def test_one_model_gives_no_verdict():
    s = copy.deepcopy(_summary())
    s["model_selection"]["A"]["order"] = ["PI"]
    assert condition_verdict(s, "A") is None


@pytest.mark.parametrize("gap, se, tied", [(3.9, 2.0, True), (4.1, 2.0, False)])
def test_the_prediction_tie_is_two_standard_errors(gap, se, tied):
    assert condition_verdict(_summary(heldout_gap=gap, heldout_se=se), "A").prediction_tied is tied
