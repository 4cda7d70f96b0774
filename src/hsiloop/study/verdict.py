"""The verdict of one condition: which model wins by evidence, which by prediction, whether the data can tell, how firm it is.

A Bayes factor says how much better a model's *prior* predicted the data;
it moves with prior widths and with the reading of the stability
constraint. The held-out log score says how well the *posterior* predicts
a new hit, PSIS-LOO how well it predicts each calibration point left out.
The verdict reports both, says when the leaders cannot be told
apart (|2 ln K| < 2, or held-out scores within two paired standard
errors), says evidence and prediction disagree when either score puts
another candidate two paired standard errors ahead of the evidence winner
(measured on the model-selection benchmark: the held-out score alone let
the SDOF body stand on four of eight PID persons' records, held-out and
PSIS-LOO on none, and declined no recovered winner of the other 31
datasets), and marks it provisional, with the reasons, when its winner's
chains did not converge, when the two normalisations disagree, when
scaling the prior widths changes the winner, or when the two evidence
methods disagree by enough to tie or reverse the leaders. A Kass–Raftery
label ("strong") never stands alone in those cases.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from ..evidence import kass_raftery
from .summary_types import ScoreRanking, Selection, StudySummary, VerdictSummary

__all__ = ["TIE_N_SE", "TIE_TWO_LN_K", "Verdict", "condition_verdict", "prediction_rejection", "width_overturn"]

#: |2 ln K| below which two models are "not worth more than a bare mention" apart (Table 2.4).
TIE_TWO_LN_K = 2.0
#: Held-out log scores within this many paired standard errors cannot tell two models apart.
TIE_N_SE = 2.0


@dataclass(frozen=True)
class Verdict:
    """The reading of one condition's model comparison.

    Parameters
    ----------
    condition : str
    evidence_order : tuple of str
        Highest evidence first (the study's normalisation).
    two_ln_k : float
        2 ln K of the evidence winner over the runner-up.
    normalisation : str
    prediction_order : tuple of str
        Highest held-out D3 log score first (empty when not computed).
    prediction_difference, prediction_se : float or None
        elpd of the prediction winner minus the runner-up's, and its paired
        standard error [nats].
    loo_best : str or None
        The PSIS-LOO winner on the calibration hits.
    provisional : tuple of str
        Why the verdict is provisional (empty: it is not).
    unconverged : tuple of str
        Leaders whose chains did not converge.
    evidence_best_beaten_by : str or None
        The best held-out predictor that beats the evidence winner by two paired standard errors or more
        (:func:`prediction_rejection`; None: none does).
    evidence_best_shortfall, evidence_best_shortfall_se : float or None
        That model's elpd minus the evidence winner's, and its paired standard error [nats].
    widths_untold : tuple of str
        "model at xfactor" for each of the two evidence leaders whose scaled evidence could not be told in the prior-width
        sensitivity at a factor (``posterior_cut``): there the sensitivity does not check the verdict.
    loo_beaten_by : str or None
        The best PSIS-LOO predictor that beats the evidence winner by two paired standard errors or more (None: none
        does, or no PSIS-LOO ranking).
    loo_shortfall, loo_shortfall_se : float or None
        That model's elpd_loo minus the evidence winner's, and its paired standard error [nats].
    """

    condition: str
    evidence_order: tuple[str, ...]
    two_ln_k: float
    normalisation: str
    prediction_order: tuple[str, ...] = ()
    prediction_difference: float | None = None
    prediction_se: float | None = None
    loo_best: str | None = None
    provisional: tuple[str, ...] = ()
    unconverged: tuple[str, ...] = ()
    evidence_best_beaten_by: str | None = None
    evidence_best_shortfall: float | None = None
    evidence_best_shortfall_se: float | None = None
    widths_untold: tuple[str, ...] = ()
    loo_beaten_by: str | None = None
    loo_shortfall: float | None = None
    loo_shortfall_se: float | None = None

    @property
    def evidence_best(self) -> str:
        """The model with the highest evidence."""
        return self.evidence_order[0]

    @property
    def prediction_best(self) -> str | None:
        """The model whose posterior predicts the held-out hits best."""
        return self.prediction_order[0] if self.prediction_order else None

    @property
    def evidence_tied(self) -> bool:
        """The evidence cannot tell the two leaders apart."""
        return abs(self.two_ln_k) < TIE_TWO_LN_K

    @property
    def prediction_tied(self) -> bool:
        """The held-out hits cannot tell the two best predictors apart."""
        if self.prediction_difference is None or self.prediction_se is None:
            return False
        return self.prediction_difference <= TIE_N_SE * self.prediction_se

    @property
    def prediction_rejects_evidence_best(self) -> bool:
        """Whether some model's held-out score, or PSIS-LOO, beats the evidence winner's by two paired standard errors.

        Judged on the evidence winner's difference from every other candidate, not only from the prediction
        winner: when the best predictor is uncertain itself, another may still lie clearly ahead.
        """
        return self.evidence_best_beaten_by is not None or self.loo_beaten_by is not None

    @property
    def label(self) -> str:
        """The Kass–Raftery label of the evidence winner over the runner-up."""
        return kass_raftery(self.two_ln_k)

    def _name(self, model: str) -> str:
        return f"{model} [NOT CONVERGED]" if model in self.unconverged else model

    def sentences(self) -> list[str]:
        """The verdict as plain sentences: evidence, prediction, whether the data tell, and why it is provisional."""
        best, runner = self.evidence_order[0], self.evidence_order[1]
        reading = (
            "prior renormalised over the stable region"
            if self.normalisation == "renormalised"
            else "the thesis' normalisation"
        )
        out = []
        if self.evidence_tied:
            out.append(
                f"By evidence ({reading}) {self._name(best)} and {self._name(runner)} cannot be told apart "
                f"(2 ln K = {self.two_ln_k:.1f})."
            )
        else:
            firmness = f"{self.label}, provisional" if self.provisional else self.label
            out.append(
                f"By evidence ({reading}) the best model is {self._name(best)}: 2 ln K = {self.two_ln_k:.1f} over "
                f"{self._name(runner)} ({firmness})."
            )
        if self.prediction_order and len(self.prediction_order) > 1:
            p_best, p_runner = self.prediction_order[0], self.prediction_order[1]
            diff = f"{self.prediction_difference:.1f} ± {self.prediction_se:.1f} nats"
            if self.prediction_tied:
                out.append(
                    f"By prediction (log score of the held-out hits D3) {self._name(p_best)} and {self._name(p_runner)} "
                    f"cannot be told apart ({p_best} ahead by {diff}, within {TIE_N_SE:g} standard errors)."
                )
            else:
                out.append(
                    f"By prediction (log score of the held-out hits D3) the best model is {self._name(p_best)}, "
                    f"{diff} ahead of {self._name(p_runner)}."
                )
            if self.loo_best is not None and self.loo_best != p_best:
                out.append(f"PSIS-LOO on the calibration hits prefers {self._name(self.loo_best)}.")
        if self.prediction_rejects_evidence_best:  # PSIS-LOO may reject where no held-out hit was scored
            out.append(self._disagreement(best))
        out.append(self._tell())
        if self.widths_untold:
            out.append(
                "The prior-width sensitivity cannot check this verdict for "
                + ", ".join(self.widths_untold)
                + ": that scaled evidence cannot be told (see the sensitivity table)."
            )
        if self.provisional:
            out.append("Provisional: " + "; ".join(self.provisional) + ".")
        return out

    def _disagreement(self, best: str) -> str:
        """The sentence that says which predictive score rejects the evidence winner, and by how much."""

        def behind(gap: float | None, se: float | None) -> str:
            return f" ({gap:.1f} ± {se:.1f} nats behind)" if gap is not None and se is not None else ""

        parts = []
        if self.evidence_best_beaten_by is not None:
            parts.append(
                f"predicting a new hit better than {self.evidence_best_beaten_by}"
                + behind(self.evidence_best_shortfall, self.evidence_best_shortfall_se)
            )
        if self.loo_beaten_by is not None:
            parts.append(
                f"predicting the calibration points, each left out, better than {self.loo_beaten_by}"
                + behind(self.loo_shortfall, self.loo_shortfall_se)
                + " (PSIS-LOO)"
            )
        return (
            f"Evidence and prediction disagree: {best}'s advantage in evidence comes from its prior, "
            f"not from {' or from '.join(parts)}."
        )

    def _tell(self) -> str:
        best, runner = self.evidence_order[0], self.evidence_order[1]
        if self.prediction_order and len(self.prediction_order) > 1 and self.prediction_tied:
            a, b = self.prediction_order[0], self.prediction_order[1]
            return (
                f"The held-out data cannot tell {a} from {b}: their predicted FRFs agree within the noise over the "
                "measured band (see the apparent masses); a choice between them rests on the priors."
            )
        if self.evidence_tied:
            return f"The data cannot tell {best} from {runner}."
        return "The data tell the leaders apart."

    def text(self) -> str:
        """The sentences as one paragraph, prefixed with the condition."""
        return f"Condition {self.condition}: " + " ".join(self.sentences())

    def summary(self) -> VerdictSummary:
        """The verdict as ``summary.json`` holds it: the paragraph and its parts."""
        return VerdictSummary(
            text=self.text(),
            evidence_best=self.evidence_best,
            prediction_best=self.prediction_best,
            evidence_tied=self.evidence_tied,
            prediction_tied=self.prediction_tied,
            provisional=self.provisional,
            evidence_best_beaten_by=self.evidence_best_beaten_by,
            evidence_best_beaten_by_loo=self.loo_beaten_by,
        )


def prediction_rejection(
    ranking: ScoreRanking, model: str, *, n_se: float = TIE_N_SE
) -> tuple[str, float, float] | None:
    """The best-scoring candidate that predicts clearly better than ``model``, if any.

    Parameters
    ----------
    ranking : ScoreRanking
        One condition's candidates ranked by a predictive score, with their pairwise differences.
    model : str
        The model judged (the evidence winner, for the verdict).
    n_se : float, optional
        Paired standard errors a difference must reach.

    Returns
    -------
    tuple of (str, float, float) or None
        The candidate, its elpd minus ``model``'s and that difference's paired standard error; None when no
        candidate scores ``n_se`` standard errors above ``model``.
    """
    for other in ranking.order:
        if other == model:
            return None  # the rest score below it
        pair = ranking.models[other].differences[model]
        if pair.difference > 0 and pair.difference >= n_se * pair.se:  # > 0: identical scores reject nothing
            return other, float(pair.difference), float(pair.se)
    return None


def width_overturn(two_ln_k: Mapping[str, float], change: Mapping[str, float | None], best: str) -> str | None:
    """The first candidate that beats ``best`` once the prior widths are scaled, if any (the provisional rule).

    Parameters
    ----------
    two_ln_k : mapping of str to float
        2 ln K of ``best`` over each candidate, at the widths given.
    change : mapping of str to float or None
        The change of each of those 2 ln K with the widths scaled (None where the draws cannot tell it).
    best : str
        The evidence winner.

    Returns
    -------
    str or None
        A candidate whose scaled 2 ln K against ``best`` turns negative; None when none does.
    """
    for other, delta in change.items():
        if other != best and delta is not None and two_ln_k[other] + delta < 0:
            return other
    return None


def _sensitivity_reasons(selection: Selection, best: str, matrix: dict) -> list[str]:
    out = []
    for factor, entry in (selection.prior_sensitivity or {}).items():
        other = width_overturn(matrix[best], entry.change_2lnK.get(best, {}), best)
        if other is not None:
            whose = "occupants'" if entry.scope == "occupants" else "controllers'"
            out.append(f"scaling the {whose} prior widths by {factor} makes {other} beat {best}")
    return out


def _methods_could_reorder(calibrated: dict, best: str, runner: str) -> bool:
    """Whether the evidence methods' values, taken at their least favourable, tie or reverse best and runner.

    Two estimates a few of their reported errors apart (a transitional-MCMC error that is too small, say)
    make a verdict provisional only where the gap could change it: 2 ln K from the lowest of the best
    model's values and the highest of the runner's below :data:`TIE_TWO_LN_K`. Without the values of
    both models it could, as far as the summary shows.
    """
    values = {m: [e.value for e in calibrated[m].log_evidence.values()] for m in (best, runner) if m in calibrated}
    if len(values) < 2 or not all(values.values()):
        return True
    return 2.0 * (min(values[best]) - max(values[runner])) < TIE_TWO_LN_K


def condition_verdict(summary: StudySummary, condition: str) -> Verdict | None:
    """The verdict of one condition of a study summary; None with fewer than two models.

    Parameters
    ----------
    summary : StudySummary
        One study's summary.
    condition : str
        An occupied condition.

    Returns
    -------
    Verdict or None
    """
    selection = summary.model_selection.get(condition)
    if selection is None or len(selection.order) < 2 or selection.best_over_next is None:
        return None
    calibrated = summary.calibrated()
    order = tuple(selection.order)
    best, runner = order[0], order[1]
    two_ln_k = float(selection.best_over_next.two_ln_k)
    prediction = (selection.prediction or {}).get("heldout_d3")
    loo = (selection.prediction or {}).get("loo")
    p_order: tuple[str, ...] = tuple(prediction.order) if prediction else ()
    p_diff = p_se = None
    if prediction and len(p_order) > 1:
        second = prediction.models[p_order[1]]
        p_diff, p_se = float(second.difference_from_best), float(second.difference_se)
    rejection = prediction_rejection(prediction, best) if prediction and best in prediction.models else None
    beaten_by, shortfall, shortfall_se = rejection if rejection is not None else (None, None, None)
    loo_rejection = prediction_rejection(loo, best) if loo and best in loo.models else None
    loo_by, loo_gap, loo_se = loo_rejection if loo_rejection is not None else (None, None, None)
    leaders = {best, runner, *p_order[:1], *(m for m in (beaten_by, loo_by) if m)}
    unconverged = tuple(sorted(m for m in leaders if m in calibrated and not calibrated[m].diagnostics.converged))
    reasons = [f"{m}'s chains did not converge" for m in unconverged]
    other = selection.other_normalisation
    if other and other.order[0] != best:
        reading = "the thesis' reading" if other.normalisation == "thesis" else "the renormalised reading"
        reasons.append(
            f"{reading} of the stability constraint picks {other.order[0]} instead "
            f"(2 ln K = {other.best_over_next.two_ln_k:.1f} over {other.order[1]})"
        )
    reasons += _sensitivity_reasons(selection, best, summary.bayes_factors_2lnK)
    untold = tuple(
        f"{m} at x{factor}"
        for factor, entry in (selection.prior_sensitivity or {}).items()
        for m in (best, runner)
        if m in entry.posterior_cut
    )
    split = [m for m in (best, runner) if m in calibrated and calibrated[m].evidence_methods_agree is False]
    if split and _methods_could_reorder(calibrated, best, runner):
        reasons += [f"the two evidence methods disagree on {m}'s ln Z" for m in split]
    return Verdict(
        condition,
        order,
        two_ln_k,
        summary.evidence_normalisation,
        p_order,
        p_diff,
        p_se,
        loo.order[0] if loo else None,
        tuple(reasons),
        unconverged,
        beaten_by,
        shortfall,
        shortfall_se,
        untold,
        loo_by,
        loo_gap,
        loo_se,
    )
