"""The blind check's case draws and scores (studies/blind_check.py), on hand-made rows."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from cohesion_sa.gap.features import FEATURES

_PATH = Path(__file__).parents[3] / "studies" / "blind_check.py"
_spec = importlib.util.spec_from_file_location("blind_check", _PATH)
blind = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(blind)

EFFECTS = ["weibull", "compliance"]


def test_draws_are_seeded_balanced_and_inside_the_space():
    a = blind.draw_cases(9, 7, EFFECTS)
    assert a == blind.draw_cases(9, 7, EFFECTS)
    assert a != blind.draw_cases(9, 8, EFFECTS)
    kinds = [c["effect"] for c in a]
    assert kinds.count("none") == 3 and kinds.count("weibull") == 3
    for c in a:
        assert 20 <= c["params"]["YM"] <= 60 and 1e8 <= c["params"]["NS"] <= 1e10
        assert c["params"]["TS"] == 1e9 and c["params"]["TSL"] == 500.0
        assert c["seed"] >= 1000  # never the emulators' training seed 0
        if c["effect"] != "none":
            lo, hi = blind.MAGNITUDES[c["effect"]]
            assert lo <= c["magnitude"] <= hi
    assert len({c["seed"] for c in a}) == 9


def test_the_resolvable_draw_keeps_only_draws_the_test_could_see():
    # a stand-in for the emulated power: only a Weibull magnitude above 0.7 can be seen, a
    # compliance never
    def power(spec):
        return 0.95 if spec["effect"] == "weibull" and spec["magnitude"] > 0.7 else 0.1

    a = blind.draw_cases(9, 7, EFFECTS, power)
    assert a == blind.draw_cases(9, 7, EFFECTS, power)  # seeded
    plain = blind.draw_cases(9, 7, EFFECTS)
    assert [c["effect"] for c in a] == [c["effect"] for c in plain]  # the same kinds
    for c, p in zip(a, plain, strict=True):
        if c["effect"] == "none":
            assert c == p and "draw_tries" not in c  # effect-free cases are not redrawn
        elif c["effect"] == "weibull":
            assert c["magnitude"] > 0.7 and c["draw_power"] == 0.95 and not c["unresolvable"]
            assert 20 <= c["params"]["YM"] <= 60
            if c["draw_tries"] == 1:  # the first try is the range draw's own case
                assert {k: c[k] for k in p} == p
        else:
            assert c["unresolvable"] and c["draw_tries"] == blind.MAX_TRIES
    acc = blind.draw_acceptance(a)
    assert acc["compliance"] == {"cases": 3, "unresolvable": 3, "draws": 3 * blind.MAX_TRIES,
                                 "resolvable_share": 0.0}
    # Weibull is drawn on (0.4, 0.8): about a quarter of the draws lie above 0.7
    assert acc["weibull"]["cases"] == 3 and 0.0 < acc["weibull"]["resolvable_share"] <= 1.0


def test_predicted_power_with_the_emulators_error_is_lower():
    import numpy as np

    from cohesion_sa.gap.pipeline import EmulatorLibrary

    from .test_fracture import FlawEmulator

    class Scattered(FlawEmulator):  # a specimen-to-specimen sd of its own, as a DEM emulator
        replicate_sd = np.full(len(FEATURES), 5.0)

    class Uncertain(FlawEmulator):  # a baseline emulator unsure by 2 in every feature
        def predict_features(self, X):
            F, sd = super().predict_features(X)
            return F, sd + 2.0

    lib = EmulatorLibrary("analytic", Uncertain(), {"flaw": Scattered("flaw")})
    spec = {"effect": "flaw", "magnitude": 0.1, "params": {"k": 10.0, "f_p": 15.0,
                                                            "soft": 0.4}}
    exact = blind.predicted_power(spec, lib, 5)
    counted = blind.predicted_power(spec, lib, 5, emulator_error=True)
    assert 0.1 < counted < exact < 0.9  # (0.28 and 0.58)
    exact_ = FlawEmulator()  # an exact baseline emulator: nothing to count
    lib0 = EmulatorLibrary("analytic", exact_, {"flaw": Scattered("flaw")})
    assert blind.predicted_power(spec, lib0, 5, emulator_error=True) == pytest.approx(
        blind.predicted_power(spec, lib0, 5), rel=1e-9)
    assert blind.predicted_power({**spec, "effect": "none"}, lib, 5) is None


def test_pool_packings_are_distinct_within_a_case_and_never_training_seeds():
    seeds = [blind.pool_packing_seeds(c, 5, 20) for c in range(8)]
    assert seeds[0] == [1000, 1001, 1002, 1003, 1004] and seeds[3] == [1015, 1016, 1017, 1018,
                                                                        1019]
    assert seeds[4] == seeds[0]  # the pool wraps after P / K cases
    assert all(len(set(s)) == 5 and min(s) >= 1000 and max(s) < 1020 for s in seeds)
    assert len(set(blind.pool_packing_seeds(1, 5, 7))) == 5  # wraps inside a case: distinct
    with pytest.raises(ValueError, match=r"packing pool = 4; need an integer >= replicates"):
        blind.pool_packing_seeds(0, 5, 4)


def test_the_random_pool_draw_repeats_no_group_of_specimens():
    """--pool-draw random: distinct pool packings within a case, the same for the same seed,
    and no case's specimens those of another (rotate gives case c and c + 8 the same five)."""
    draws = [blind.pool_packing_seeds(c, 5, 40, "random", 2066) for c in range(24)]
    assert all(len(set(s)) == 5 and 1000 <= min(s) and max(s) < 1040 for s in draws)
    assert draws == [blind.pool_packing_seeds(c, 5, 40, "random", 2066) for c in range(24)]
    assert draws != [blind.pool_packing_seeds(c, 5, 40, "random", 2067) for c in range(24)]
    groups = [frozenset(s) for s in draws]
    assert len(set(groups)) == 24
    rotate = [frozenset(blind.pool_packing_seeds(c, 5, 40)) for c in range(24)]
    assert len(set(rotate)) == 8
    # pairs of cases share K^2 / P = 0.625 specimens on average; allow the draw's spread
    shared = [len(a & b) for i, a in enumerate(groups) for b in groups[i + 1:]]
    assert 0.4 < np.mean(shared) < 0.85
    with pytest.raises(ValueError, match=r"pool draw = 'shuffle'; allowed: random, rotate"):
        blind.pool_packing_seeds(0, 5, 40, "shuffle", 1)
    with pytest.raises(ValueError, match=r"needs the set's integer seed"):
        blind.pool_packing_seeds(0, 5, 40, "random")


def test_a_case_made_with_other_specimens_is_not_reused(tmp_path):
    import json

    cases = tmp_path / "cases"
    cases.mkdir()
    (cases / "case000.csv").write_text("displacement_mm,force_N,replicate\n")
    (cases / "case000.json").write_text(json.dumps({"packing_seeds": [1000, 1001],
                                                    "config": "quick"}))
    same = {"name": "case000", "seed": 1000}
    assert blind._make_case(same, tmp_path, 2, "quick")[1] == 0.0  # reused as it is
    pooled = {**same, "packing_seeds": [1004, 1005]}
    with pytest.raises(SystemExit, match=r"made with other specimens or another preset"):
        blind._make_case(pooled, tmp_path, 2, "quick")
    with pytest.raises(SystemExit, match=r"another preset"):
        blind._make_case(same, tmp_path, 2, "standard")


def _row(case, variant, effect, verdict, best=None, top=None, shrink=None):
    return {"case": case, "variant": variant, "effect": effect, "magnitude": 0.5,
            "verdict": verdict, "best": best, "top_ranked": top, "shrink_dem": shrink,
            "seconds": 10.0}


def test_scores_count_what_the_issue_asks():
    rows = [
        _row("a", "full", "none", "no_gap"),
        _row("b", "full", "none", "unexplained", top="weibull"),
        _row("c", "full", "weibull", "explained", "weibull", "weibull", 0.9),
        _row("d", "full", "weibull", "explained", "compliance", "compliance", 0.5),
        _row("e", "full", "compliance", "no_gap", top="compliance"),
        _row("f", "full", "compliance", "explained", "compliance", "compliance", 0.7),
        _row("c", "removed", "weibull", "unexplained"),
        _row("d", "removed", "weibull", "explained", "compliance"),
        _row("e", "removed", "compliance", "no_gap"),
        _row("f", "removed", "compliance", "unexplained"),
    ]
    s = blind.score(rows)
    assert s["no_false_alarm"] == pytest.approx(0.5)
    assert s["top1_accuracy"] == pytest.approx(2 / 4)
    assert s["top_ranked_by_evidence"] == pytest.approx(3 / 4)
    assert s["gap_detected"] == pytest.approx(3 / 4)
    assert s["top1_accuracy_where_gap_detected"] == pytest.approx(2 / 3)
    assert s["unexplained_when_removed"] == pytest.approx(2 / 4)
    assert s["unexplained_when_removed_where_gap"] == pytest.approx(2 / 3)
    # the median shrink is over the correctly explained cases only
    assert s["median_shrink_dem"] == pytest.approx(0.8) and s["shrink_cases"] == 2
    assert s["by_effect"]["compliance"]["verdicts"] == ["no_gap", "explained:compliance"]


def test_identifiable_scores_keep_only_cases_the_test_can_see():
    rows = [
        {**_row("a", "full", "weibull", "explained", "weibull", "weibull"), "predicted_power": 1.0},
        {**_row("b", "full", "residual", "no_gap"), "predicted_power": 0.2},
        {**_row("c", "full", "compliance", "unexplained"), "predicted_power": 0.95},
        {**_row("a", "removed", "weibull", "unexplained"), "predicted_power": 1.0},
        {**_row("b", "removed", "residual", "no_gap"), "predicted_power": 0.2},
        {**_row("d", "full", "none", "no_gap"), "predicted_power": None},
    ]
    s = blind.identifiable_scores(rows)
    assert s["identifiable_cases"] == 2
    assert s["top1_accuracy_identifiable"] == 0.5
    assert s["gap_detected_identifiable"] == 1.0
    assert s["unexplained_when_removed_identifiable"] == 1.0
    # the expected share of in-library cases the test can see: mean power of a, b, c
    assert s["detectable_share"] == pytest.approx((1.0 + 0.2 + 0.95) / 3)



FEATS = {f: {} for f in ("log_stiffness", "nonlinearity", "drops", "log_F_max", "log_energy",
                         "log_ductility", "fracture_offset")}


def _result(verdict, best, baseline_p, p_before, p_after, veto=None, candidates=(), k=20,
            gap=0.8):
    """A diagnosis record; by default K = 20 replicates, 24 DEM specimens and an emulated gap
    of 0.8, which that DEM check would see (dem_check_power ~1): the veto may act."""
    res = {"verdict": verdict, "best": best, "replicates": k, "gap_before": gap,
           "baseline": {"p_value": baseline_p, "features": FEATS},
           "dem_confirmation": {"p_before": p_before, "p_after": p_after, "gap_after": 0.3,
                                "shrink": 0.7, "seeds": list(range(min(max(2 * k, 6), 24)))},
           "candidates": [{"name": n, "supported": s, "p_value": p} for n, s, p in candidates]}
    if veto:
        res["dem_veto"] = veto
    return res


def test_rescoring_at_other_levels_starts_from_the_emulated_answer():
    # vetoed at 0.1 (DEM p_before 0.15 >= 0.1): no veto or a 0.2 veto -> the emulated answer
    r = _result("no_gap", None, 0.001, 0.15, 0.5,
                veto={"emulated_verdict": "explained", "emulated_best": "weibull"})
    assert blind.at_levels(r, None)["verdict"] == "explained"
    assert blind.at_levels(r, 0.2)["best"] == "weibull"
    assert blind.at_levels(r, 0.1)["verdict"] == "no_gap"
    # the same at K = 5 (10 DEM specimens: power 0.50 for a gap of 0.5): no veto at any level
    weak = _result("no_gap", None, 0.001, 0.15, 0.5, k=5, gap=0.5,
                   veto={"emulated_verdict": "explained", "emulated_best": "weibull"})
    assert [blind.at_levels(weak, v)["verdict"] for v in (None, 0.1, 0.2)] == ["explained"] * 3
    # a DEM closing rule: the named effect's own DEM runs miss the lab at p_after 0.004
    c = _result("explained", "viscosity", 0.001, 0.01, 0.004)
    assert blind.at_levels(c, 0.1)["best"] == "viscosity"
    assert blind.at_levels(c, 0.1, 0.001)["verdict"] == "explained"
    assert blind.at_levels(c, 0.1, 0.01)["verdict"] == "unexplained"
    # the emulated closing level: the best (by LR) closes at p 0.03, the second at 0.2
    e = _result("explained", "residual", 0.001, 0.01, 0.3,
                candidates=[("residual", True, 0.03), ("weak_plane", True, 0.2),
                            ("weibull", False, 0.9)])
    assert blind.at_levels(e, 0.1, None, 0.01)["best"] == "residual"
    moved = blind.at_levels(e, 0.1, None, 0.05)
    assert moved["best"] == "weak_plane"  # the next supported candidate that closes
    assert moved["dem_confirmation"]["shrink"] is None  # the DEM ran residual, not weak_plane
    assert blind.at_levels(e, 0.1, None, 0.5)["verdict"] == "unexplained"


def test_rescoring_reads_the_gap_level_the_diagnosis_ran_at():
    """A baseline misfit p of 0.03 with a supported candidate that closes: a gap at a levelled
    library's 5 %, none at 1 % (and records before session 36 carry no level: 1 %). Where the
    baseline fits, the candidate still answers "explained" (supported), so the level is read
    through the effect-free case: nothing supported."""
    free = _result("no_gap", None, 0.03, 0.5, 0.5)
    assert blind.emulated_answer(free, 0.05) == ("no_gap", None)
    free["baseline"]["level"] = 0.05
    assert blind.emulated_answer(free, 0.05) == ("unexplained", None)
    free["baseline"]["level"] = 0.01
    assert blind.emulated_answer(free, 0.05) == ("no_gap", None)


def test_rescoring_applies_the_refutation_rule_also_to_older_diagnoses():
    # a diagnosis JSON from before the rule: "explained" whose DEM gap grew 1.24 -> 2.9
    old = _result("explained", "compliance", 0.001, 0.005, 0.0002)
    old["dem_confirmation"].update(gap_before=1.24, gap_after=2.9)
    assert blind.at_levels(old, 0.1)["verdict"] == "unexplained"
    # as the diagnosis writes it now: the refuted candidate is the emulated answer
    new = _result("unexplained", None, 0.001, 0.005, 0.0002)
    new["dem_confirmation"].update(gap_before=1.24, gap_after=2.9)
    new["dem_refuted"] = {"emulated_best": "compliance", "gap_before": 1.24, "gap_after": 2.9}
    assert blind.at_levels(new, 0.1)["verdict"] == "unexplained"
    # another candidate than the refuted one (an emulated closing level): its DEM is not known
    new["candidates"] = [{"name": "compliance", "supported": True, "p_value": 0.03},
                         {"name": "weibull", "supported": True, "p_value": 0.3}]
    moved = blind.at_levels(new, 0.1, None, 0.05)
    assert (moved["verdict"], moved["best"]) == ("explained", "weibull")
    # the baseline fits (emulated): whether a gap stands is the DEM check's, at the rescoring's
    # own veto level (p_before 0.05: a gap at 0.1, none at 0.01)
    fit = _result("unexplained", None, 0.5, 0.05, 0.0002)
    fit["dem_confirmation"].update(gap_before=0.4, gap_after=1.9)
    fit["dem_refuted"] = {"emulated_best": "compliance", "gap_before": 0.4, "gap_after": 1.9}
    assert blind.at_levels(fit, 0.1)["verdict"] == "unexplained"
    assert blind.at_levels(fit, 0.01)["verdict"] == "no_gap"
    # worse than the baseline but its runs fit the lab (p_after 0.3): it stands
    fits = _result("explained", "compliance", 0.001, 0.005, 0.3)
    fits["dem_confirmation"].update(gap_before=1.24, gap_after=1.5)
    assert blind.at_levels(fits, 0.1)["best"] == "compliance"
    shrunk = _result("explained", "compliance", 0.001, 0.005, 0.3)
    shrunk["dem_confirmation"].update(gap_before=1.24, gap_after=0.3)
    assert blind.at_levels(shrunk, 0.1)["best"] == "compliance"


def test_rescoring_refutes_a_candidate_at_its_ranges_end_whose_dem_runs_miss():
    """The saturation part of the refutation rule read from a diagnosis JSON: residual cohesion
    calibrated against the top of its 0 - 0.5 range, its DEM gap smaller than the baseline's
    but still a gap (p_after 0.005)."""
    def named(interval, p_after):
        r = _result("explained", "residual", 0.001, 0.0003, p_after)
        r["dem_confirmation"].update(gap_before=0.65, gap_after=0.49)
        r["candidates"] = [{"name": "residual", "supported": True, "p_value": 0.3,
                            "params": {"YM": 34.0, "NS": 8.9e8, "NSL": 430.0,
                                       "residual_fraction": 0.49},
                            "params_interval": {"residual_fraction": list(interval)}}]
        return r

    assert blind.at_levels(named((0.357, 0.5), 0.005), 0.1)["verdict"] == "unexplained"
    assert blind.at_levels(named((0.357, 0.49), 0.005), 0.1)["best"] == "residual"  # interior
    assert blind.at_levels(named((0.357, 0.5), 0.02), 0.1)["best"] == "residual"  # runs fit
    # no interval (flat misfit): the point itself, 0.49 of 0.5, is not at the bound
    assert blind.at_levels(named((None, None), 0.005), 0.1)["best"] == "residual"


def test_a_second_look_that_overturned_a_refutation_is_kept_and_scored_both_ways():
    """A candidate pinned at its range's end whose first DEM runs missed (p_after 0.005) but
    whose refined runs fit: the diagnosis kept it (dem_second_look overturns), so rescoring at
    its own levels keeps it too; without the overturn the same record is refuted. The rows
    carry the first check's answer, and the scores give both."""
    r = _result("explained", "residual", 0.001, 0.0003, 0.005)
    r["dem_confirmation"].update(gap_before=0.65, gap_after=0.49)
    r["candidates"] = [{"name": "residual", "supported": True, "p_value": 0.3,
                        "likelihood_ratio": 30.0, "evidence_p": 0.0001,
                        "params": {"YM": 34.0, "NS": 8.9e8, "NSL": 430.0,
                                   "residual_fraction": 0.5},
                        "params_interval": {"residual_fraction": [0.4, 0.5]}}]
    r["dem_second_look"] = {"rule": "refutation", "candidate": "residual", "overturns": True,
                            "gap_before": 0.7, "gap_after": 0.2, "p_after": 0.3}
    r["first_check"] = {"verdict": "unexplained", "best": None}
    again = blind.at_levels(r, 0.1)
    assert again["best"] == "residual"
    assert again["first_check"] == {"verdict": "unexplained", "best": None}  # rescored too
    # judged by the current rule from the refined runs' numbers: a miss at the gap level
    # (p 0.004) does not overturn, whatever the record says
    missed = {**r, "dem_second_look": {**r["dem_second_look"], "p_after": 0.004}}
    assert blind.second_look_candidate(missed) is None
    assert blind.at_levels(missed, 0.1)["verdict"] == "unexplained"
    assert blind.second_look_candidate(r) == "residual"
    # an arbiter's look is judged as the arbiter judges (fit at 0.05 and nearer)
    arb = {"rule": "arbiter", "candidate": "weibull", "gap_before": 0.9, "gap_after": 0.4}
    assert blind.second_look_candidate({"dem_second_look": {**arb, "p_after": 0.2}}) == "weibull"
    assert blind.second_look_candidate({"dem_second_look": {**arb, "p_after": 0.02}}) is None
    spec = {"name": "a", "effect": "residual", "magnitude": 0.5,
            "params": {"YM": 40, "NS": 1e9, "NSL": 500}}
    full = {**r, "effects_tried": ["residual"], "gap_after": 0.3,
            "baseline": {**r["baseline"], "significant_regions": []}}
    full["baseline"]["params"] = {"YM": 33.0, "NS": 9e8, "NSL": 420.0}
    full["baseline"]["features"] = {**FEATS, "fracture_offset": {"z": -2.5}}
    full["dem_detection"] = {"p_refined": 0.03}
    row = blind._row(spec, "full", full)
    assert (row["verdict"], row["verdict_first_check"]) == ("explained", "unexplained")
    # the fields the offline analysis of session 22 asked for
    assert row["fracture_z"] == -2.5
    assert row["top_extra_params"] == "residual_fraction=0.5"
    assert row["p_refined_detection"] == 0.03
    assert row["second_look"] == "refutation"
    assert row["second_look_p_after"] == 0.3
    assert row["arbiter_candidate"] is None and row["arbiter_p_after"] is None  # no arbiter
    judged = blind._row(spec, "full", {**full, "dem_arbiter": {
        "candidate": "weibull", "gap_before": 2.58, "gap_after": 0.61, "p_after": 0.032}})
    assert (judged["arbiter_candidate"], judged["arbiter_p_after"]) == ("weibull", 0.032)
    assert (judged["arbiter_gap_before"], judged["arbiter_gap_after"]) == (2.58, 0.61)
    assert row["arbiter_unsupported"] is False and judged["arbiter_unsupported"] is False
    top = blind._row(spec, "full", {**full, "dem_arbiter": {"candidate": "weibull",
                                                            "unsupported": True}})
    assert top["arbiter_unsupported"] is True
    rows = [row, blind._row({**spec, "name": "b", "effect": "none"}, "full",
                            {**full, "verdict": "no_gap", "best": None,
                             "first_check": {"verdict": "no_gap", "best": None}})]
    sc = blind.score(rows)
    assert sc["top1_accuracy"] == 1.0 and sc["first_check"]["top1_accuracy"] == 0.0
    assert sc["first_check"]["no_false_alarm"] == 1.0
    assert sc["first_check"]["changed_by_second_look"] == [
        "a:full:residual:unexplained->explained:residual"]
    # a diagnosis made before the second look: its verdict is its first check's
    old = {k: v for k, v in full.items() if k not in ("first_check", "dem_second_look")}
    assert blind._row(spec, "full", old)["verdict_first_check"] == "explained"


def test_rescoring_keeps_an_answer_the_dem_arbiter_gave():
    """A grey-band candidate (emulated misfit p 0.034, short of the 0.05 closing level) whose
    DEM runs fit the lab: the diagnosis says "explained", and rescoring at the diagnosis' own
    closing level keeps it although the emulated answer alone is "unexplained"."""
    r = _result("explained", "compliance", 0.0003, 0.002, 0.14,
                candidates=[("compliance", True, 0.034), ("weibull", True, 0.0002)])
    r["dem_confirmation"].update(gap_before=0.86, gap_after=0.37)
    r["dem_arbiter"] = {"candidate": "compliance", "emulated_p": 0.034, "gap_before": 0.86,
                        "gap_after": 0.37, "p_after": 0.14, "level": 0.05, "explains": True}
    assert blind.emulated_answer(r, 0.05) == ("unexplained", None)
    out = blind.at_levels(r, 0.1, None, 0.05)
    assert (out["verdict"], out["best"]) == ("explained", "compliance")
    assert out["dem_confirmation"]["gap_after"] == 0.37
    r["dem_arbiter"]["explains"] = False  # its runs missed: the verdict stays "unexplained"
    r.update(verdict="unexplained", best=None)
    assert blind.at_levels(r, 0.1, None, 0.05)["verdict"] == "unexplained"


def test_rescoring_a_vetoed_arbiter_answer_at_other_veto_levels():
    """The arbiter's runs fit (explains), the baseline's DEM p 0.15 >= 0.1 vetoed it: at the
    0.1 veto it stays "no gap", with no veto or a 0.2 one the arbiter's answer comes back."""
    r = _result("no_gap", None, 0.0003, 0.15, 0.3,
                veto={"emulated_verdict": "unexplained", "emulated_best": None},
                candidates=[("compliance", True, 0.034)])
    r["dem_arbiter"] = {"candidate": "compliance", "explains": True}
    assert blind.at_levels(r, 0.1, None, 0.05)["verdict"] == "no_gap"
    for level in (None, 0.2):
        out = blind.at_levels(r, level, None, 0.05)
        assert (out["verdict"], out["best"]) == ("explained", "compliance")
        assert out["dem_confirmation"]["gap_after"] == 0.3  # its DEM runs are the ones kept


def test_rescoring_keeps_a_gap_only_the_dem_saw_and_drops_a_refinement_not_its_own():
    from cohesion_sa.gap.pipeline import CONFIRM_LEVEL

    # the emulators saw no gap (baseline p 0.3); the DEM did, twice: "unexplained" stands at
    # every veto level (the veto acts only on emulated gaps)
    res = _result("unexplained", None, 0.3, 0.02, None)
    res["dem_detection"] = {"p_before": 0.02, "p_refined": 0.01, "detects": True,
                            "verdict": "unexplained", "best": None}
    for level in (None, CONFIRM_LEVEL, 0.2):
        assert blind.at_levels(res, level)["verdict"] == "unexplained"
        # also where the emulated answer is recomputed at a closing level (as --rescore does)
        assert blind.at_levels(res, level, None, 0.05)["verdict"] == "unexplained"
    assert blind.at_levels({**res, "dem_detection": {"detects": False}}, CONFIRM_LEVEL, None,
                           0.05)["verdict"] == "no_gap"
    # a detected gap whose candidate's DEM runs did not fit: "unexplained" also when the
    # emulated answer is recomputed (the candidate supported and closing, emulated)
    tried = _result("unexplained", None, 0.3, 0.02, 0.01,
                    candidates=[("weibull", True, 0.4)])
    tried["dem_detection"] = {"detects": True, "candidate": "weibull", "explains": False}
    assert blind.at_levels(tried, CONFIRM_LEVEL, None, 0.05)["verdict"] == "unexplained"
    tried["dem_detection"]["explains"] = True
    assert blind.at_levels(tried, CONFIRM_LEVEL, None, 0.05)["best"] == "weibull"
    # a refined gap after belongs to the answer it was run for: kept for it, dropped when a
    # rescoring at another level changes the answer (here: the veto removes the gap)
    ex = _result("explained", "weibull", 0.001, 0.15, 0.3)
    ex["dem_refined"] = {"gap_before": 0.8, "gap_after": 0.1, "shrink": 0.875}
    assert "dem_refined" in blind.at_levels(ex, None)
    vetoed = blind.at_levels(ex, CONFIRM_LEVEL)
    assert vetoed["verdict"] == "no_gap" and "dem_refined" not in vetoed
    assert blind._row({"name": "a", "effect": "weibull", "magnitude": 0.5,
                       "params": {"YM": 40, "NS": 1e9, "NSL": 500}}, "full",
                      {**ex, "effects_tried": ["weibull"], "gap_after": 0.3,
                       "baseline": {**ex["baseline"], "significant_regions": []}}
                      )["shrink_refined"] == 0.875


def test_a_resumed_check_redoes_a_diagnosis_made_with_another_directed_mode(tmp_path,
                                                                             monkeypatch):
    """A stored diagnosis records its ``directed`` mode (session 40, when blind_check's default
    became "decide"): a resumed set keeps it only where the mode asked is the same, so that
    no set mixes them; one from before the field keeps its packings' check alone."""
    import json

    import cohesion_sa.gap.pipeline as pl
    from reference_dem.tensile.curves import write_curves

    calls = []
    monkeypatch.setattr(pl.EmulatorLibrary, "load", staticmethod(lambda path: "lib"))
    monkeypatch.setattr(pl, "diagnose_lab", lambda lab, lib, **kw: calls.append(
        kw["directed"]) or {"verdict": "no_gap", "directed": kw["directed"]})
    u = np.linspace(0, 1, 20)
    (tmp_path / "cases").mkdir()
    write_curves(tmp_path / "cases" / "case000.csv",
                 {f"r{i}": np.column_stack([u, u * (1 + 0.01 * i)]) for i in range(3)})
    done = tmp_path / "diagnoses" / "case000_full"
    done.mkdir(parents=True)
    spec = {"name": "case000"}

    def stored(record):
        (done / "diagnosis.json").write_text(json.dumps(record))
        return blind._diagnose(spec, tmp_path, tmp_path / "lib.joblib", "full", None,
                               directed="decide")

    assert stored({"replicates": 3, "verdict": "no_gap", "directed": "decide"})["verdict"] \
        == "no_gap" and calls == []
    assert stored({"replicates": 3, "verdict": "unexplained"})["verdict"] == "unexplained"
    assert calls == []  # made before the mode was recorded: kept, as before
    assert stored({"replicates": 3, "verdict": "unexplained", "directed": "off"})[
        "directed"] == "decide" and calls == ["decide"]


def test_a_resumed_check_redoes_a_diagnosis_whose_dem_check_ran_on_other_packings():
    """Up to session 14 the DEM check ran on seeds 0 .. m - 1 (among them the emulators'
    training packings 0..7), up to session 32 on 8 .. for every lab; a resumed set keeps a
    stored diagnosis only if its check ran on the packings the current rule gives its lab
    (drawn from the lab's curves)."""
    import numpy as np

    from cohesion_sa.gap.pipeline import confirm_seeds, lab_packing_base

    rng = np.random.default_rng(3)
    curves = {f"r{i}": np.column_stack([np.linspace(0, 1, 20), rng.random(20)])
              for i in range(5)}
    base = lab_packing_base(curves, 10)
    now = {"replicates": 5, "dem_confirmation": {"seeds": list(confirm_seeds(5, base))}}
    old = {"replicates": 5, "dem_confirmation": {"seeds": list(range(10))}}
    assert blind.checked_as_now(now, curves) and not blind.checked_as_now(old, curves)
    other = base + 1 if base < 70 else base - 1  # the window of another lab
    assert not blind.checked_as_now({"replicates": 5, "dem_confirmation": {
        "seeds": list(confirm_seeds(5, other))}}, curves)
    assert blind.checked_as_now({"replicates": 5}, curves)  # no DEM check: nothing to redo
    assert not blind.checked_as_now({"replicates": 20, "dem_confirmation": {
        "seeds": list(confirm_seeds(5, base))}}, curves)  # the check sized for another lab


def test_the_refined_clearance_is_scored_beside_and_changes_nothing_else():
    """#6 session 19's lead, scored only: an "explained" answer whose DEM check confirmed the
    gap marginally (0.01 <= p < 0.05) falls to "no gap" where the refined baseline fits
    (p >= 0.05); a clear DEM gap, a refined baseline that misses, or a row without the refined
    p keep their answer. Session 20's broader lead, scored beside it, clears the clear DEM gap
    too."""
    def row(case, variant, effect, best, p_check, p_refined):
        return {**_row(case, variant, effect, "explained", best, best, 0.8),
                "p_before_dem": p_check, "p_before_refined": p_refined}

    rows = [
        row("a", "full", "none", "viscosity", 0.048, 0.22),          # the false alarm: cleared
        row("b", "full", "none", "viscosity", 0.005, 0.50),          # a clear DEM gap: kept
        row("c", "full", "weibull", "weibull", 0.02, 0.30),          # a right answer: cleared
        row("d", "full", "compliance", "compliance", 0.03, 0.02),    # refined misses: kept
        row("e", "full", "compliance", "compliance", 0.03, None),    # no refined p: kept
        row("c", "removed", "weibull", "compliance", 0.02, 0.30),    # removed twin: cleared
        _row("e", "removed", "compliance", "unexplained"),
    ]
    s = blind.score(rows)
    assert s["no_false_alarm"] == 0.0 and s["top1_accuracy"] == pytest.approx(3 / 3)
    assert s["unexplained_when_removed"] == pytest.approx(1 / 2)
    alt = s["if_cleared_by_refined_baseline"]
    assert alt["no_false_alarm"] == pytest.approx(1 / 2)
    assert alt["top1_accuracy"] == pytest.approx(2 / 3)
    assert alt["unexplained_when_removed"] == pytest.approx(1 / 2)  # no_gap is not "unexplained"
    assert alt["cleared"] == ["a:full:none:explained:viscosity->no_gap",
                              "c:full:weibull:explained:weibull->no_gap",
                              "c:removed:weibull:explained:compliance->no_gap"]
    assert blind.cleared_by_refined_baseline({"verdict": "no_gap", "p_before_dem": 0.03,
                                              "p_before_refined": 0.9}) is False
    # session 20's broader lead: the DEM check's p is not asked, so b is cleared too
    wide = s["if_cleared_by_refined_baseline_any_p"]
    assert wide["no_false_alarm"] == 1.0 and wide["top1_accuracy"] == pytest.approx(2 / 3)
    assert wide["cleared"] == ["a:full:none:explained:viscosity->no_gap",
                               "b:full:none:explained:viscosity->no_gap",
                               "c:full:weibull:explained:weibull->no_gap",
                               "c:removed:weibull:explained:compliance->no_gap"]


@pytest.mark.parametrize("p_after, overturns", [(0.0145, False), (0.048, False), (0.05, True)])
def test_rescoring_reads_the_second_looks_bar_of_the_pipeline(p_after, overturns):
    """A refutation's second look overturns at refined p >= SECOND_LOOK_LEVEL in the rescoring
    as in the diagnosis (0.01 before session 26)."""
    look = {"rule": "refutation", "candidate": "viscosity", "p_after": p_after}
    assert blind.second_look_candidate({"dem_second_look": look}) == (
        "viscosity" if overturns else None)


def test_rescoring_keeps_the_name_a_dem_runoff_gave():
    """The emulators named viscosity, a runoff's runs named weak_plane (whose emulated LR was
    the lower): rescoring at the diagnosis' own closing level keeps weak_plane and its runs' gap
    after; at a level where the emulated answer is another, the runoff does not apply."""
    r = _result("explained", "weak_plane", 0.007, 0.01, 0.81,
                candidates=[("viscosity", True, 0.35), ("weak_plane", False, 0.47)])
    r["dem_confirmation"].update(gap_before=0.49, gap_after=0.0)
    r["dem_runoff"] = {"emulated_best": "viscosity", "winner": "weak_plane", "margin": 2.0,
                       "runs": [{"candidate": "viscosity", "gap_after": 0.28, "p_after": 0.41},
                                {"candidate": "weak_plane", "gap_after": 0.0, "p_after": 0.81}]}
    assert blind.emulated_answer(r, 0.05) == ("explained", "weak_plane")
    out = blind.at_levels(r, 0.1, None, 0.05)
    assert (out["verdict"], out["best"]) == ("explained", "weak_plane")
    assert out["dem_confirmation"]["gap_after"] == 0.0
    assert blind.emulated_answer(r, 0.4) == ("unexplained", None)  # viscosity short of 0.4


def test_rescoring_applies_the_refined_clearance_unless_the_named_effects_runs_overrule_it():
    """The diagnosis named weak_plane, its refined baseline fitted the lab (p 0.111 >= 0.1) and
    cleared it to "no gap" (set 2062 case018): rescored from the emulated answer, the clearance
    clears it again in the headline (since session 29; before, only the side score
    ``if_cleared_by_refined_baseline_any_p`` did, and the headline counted the emulated name);
    where weak_plane's DEM check runs fit the lab closing most of its gap (1.2 -> 0.2, p 0.4)
    they overrule it (pipeline.effect_runs_overrule) and the refined runs stay with weak_plane,
    the side score leaving it alone too."""
    r = _result("no_gap", None, 0.0009, 0.018, 0.4,
                candidates=[("weak_plane", True, 0.3), ("viscosity", False, 0.2)])
    r["dem_confirmation"].update(gap_before=1.2, gap_after=0.9, shrink=0.25)
    r["dem_refined"] = {"p_before": 0.111, "gap_before": 0.4, "gap_after": 0.1,
                        "p_after": 0.6, "shrink": 0.75, "seeds": list(range(24, 48))}
    r["dem_refined_clearance"] = {"emulated_best": "weak_plane", "gap_before_refined": 0.4,
                                  "p_before_refined": 0.111, "level": 0.1}
    out = blind.at_levels(r, 0.1, None, 0.05)
    assert (out["verdict"], out["best"]) == ("no_gap", None)
    r["dem_confirmation"].update(gap_after=0.2, shrink=1 - 0.2 / 1.2)
    out = blind.at_levels(r, 0.1, None, 0.05)
    assert (out["verdict"], out["best"]) == ("explained", "weak_plane")
    assert out["dem_refined"]["p_before"] == 0.111


@pytest.mark.parametrize("shrink, refined, want", [
    (0.05, None, "unexplained"), (0.05, 0.1, "unexplained"), (0.05, 0.4, "explained"),
    (0.3, -0.2, "explained")])
def test_rescoring_applies_the_shrink_bar_also_to_older_diagnoses(shrink, refined, want):
    """A diagnosis JSON from before the bar: "explained", the named effect's DEM runs nearer
    the lab than the baseline's (no refutation) by ``shrink`` of the gap, its refined runs by
    ``refined`` (None: none stored). Rescored, below pipeline.SHRINK_BAR by both it is
    "unexplained" (the baseline misses the lab) with the bar's record; a diagnosis written
    with the bar rescores to the same; at another emulated closing level the bar judges the
    candidate the DEM ran only."""
    old = _result("explained", "viscosity", 0.001, 0.002, 0.02,
                  candidates=[("viscosity", True, 0.2), ("weibull", True, 0.5)])
    old["dem_confirmation"].update(gap_before=1.0, gap_after=1.0 - shrink, shrink=shrink)
    if refined is not None:
        old["dem_refined"] = {"p_before": 0.001, "gap_before": 1.0, "gap_after": 1.0 - refined,
                              "p_after": 0.04, "shrink": refined, "seeds": list(range(24, 48))}
    out = blind.at_levels(old, 0.1)
    assert out["verdict"] == want
    if want == "explained":
        assert out["best"] == "viscosity" and "dem_shrink_bar" not in out
        return
    assert out["best"] is None
    assert out["dem_shrink_bar"] == {"emulated_best": "viscosity", "shrink": shrink,
                                     "shrink_refined": refined}
    # as the diagnosis writes it now: the set-aside candidate is the emulated answer
    new = {**old, "verdict": "unexplained", "best": None,
           "dem_shrink_bar": out["dem_shrink_bar"]}
    assert blind.at_levels(new, 0.1)["verdict"] == "unexplained"
    # an emulated closing level that names another candidate: its DEM runs are not known
    moved = blind.at_levels(new, 0.1, None, 0.3)
    assert (moved["verdict"], moved["best"]) == ("explained", "weibull")
    assert "dem_shrink_bar" not in moved


def test_rescoring_lets_the_named_effects_runs_overrule_the_veto():
    """pipeline.effect_runs_overrule in the rescoring: a diagnosis vetoed before the rule (K20,
    the check could see the gap; DEM p_before 0.15 >= 0.1) whose named viscosity's runs fit
    the lab (p 0.5) closing 0.8 -> 0.2 of the DEM gap is "explained" again; closing only
    0.8 -> 0.6 it stays vetoed; a diagnosis written with the rule (``dem_overrule``) rescores
    to its own answer. (Mutant: the rescoring's veto without the overrule fails the first.)"""
    veto = {"emulated_verdict": "explained", "emulated_best": "viscosity"}
    old = _result("no_gap", None, 0.001, 0.15, 0.5, veto=veto)
    old["dem_confirmation"].update(gap_before=0.8, gap_after=0.2, shrink=0.75)
    out = blind.at_levels(old, 0.1)
    assert (out["verdict"], out["best"]) == ("explained", "viscosity")
    short = _result("no_gap", None, 0.001, 0.15, 0.5, veto=veto)
    short["dem_confirmation"].update(gap_before=0.8, gap_after=0.6, shrink=0.25)
    assert blind.at_levels(short, 0.1)["verdict"] == "no_gap"
    new = _result("explained", "viscosity", 0.001, 0.15, 0.5)
    new["dem_confirmation"].update(gap_before=0.8, gap_after=0.2, shrink=0.75)
    new["dem_overrule"] = {"rules": ["veto"], "rule": "veto", "candidate": "viscosity"}
    assert blind.at_levels(new, 0.1)["best"] == "viscosity"


def test_rescoring_keeps_the_detections_unsupported_candidate():
    """A DEM-detected gap (the emulators fitted the lab) whose top-ranked candidate, none
    supported, the detection tried (pipeline.detection_candidate) and whose runs fitted: the
    rescoring at the diagnosis' own levels and at another emulated closing level keeps it named;
    where its runs missed, "unexplained". (Mutant: the rescoring's emulated answer alone, which
    knows no unsupported candidate, fails the first.)"""
    res = _result("explained", "weak_plane", 0.3, 0.03, 0.14, k=5, gap=0.3,
                  candidates=[("weak_plane", False, 0.77), ("viscosity", False, 0.5)])
    res["dem_confirmation"].update(gap_before=0.75, gap_after=0.47, shrink=0.38)
    res["dem_detection"] = {"detects": True, "candidate": "weak_plane", "unsupported": True,
                            "explains": True, "p_before": 0.03, "p_refined": 0.017}
    for fit_level in (None, 0.05):
        out = blind.at_levels(res, 0.1, None, fit_level)
        assert (out["verdict"], out["best"]) == ("explained", "weak_plane")
    missed = {**res, "verdict": "unexplained", "best": None,
              "dem_detection": {**res["dem_detection"], "explains": False}}
    assert blind.at_levels(missed, 0.1, None, 0.05)["verdict"] == "unexplained"


def test_the_clearance_side_score_leaves_an_overruled_clearance_alone():
    """cleared_by_refined_baseline (the side score) does not clear an answer whose named
    effect's runs overruled the refined clearance (cases.csv ``overruled``)."""
    row = {"verdict": "explained", "p_before_dem": "0.02", "p_before_refined": "0.3",
           "overruled": ""}
    assert blind.cleared_by_refined_baseline(row, marginal_only=False)
    row["overruled"] = "refined clearance"
    assert not blind.cleared_by_refined_baseline(row, marginal_only=False)
    row["overruled"] = "veto and refined clearance"
    assert not blind.cleared_by_refined_baseline(row, marginal_only=False)


def test_the_rescorings_overrule_keeps_the_rules_the_record_names():
    """_note_overrule adds a rule the rescoring overruled to those the diagnosis recorded."""
    res = {"dem_overrule": {"rule": "refined clearance", "candidate": "viscosity"}}
    blind._note_overrule(res, "veto", "viscosity")
    assert res["dem_overrule"]["rule"] == "veto and refined clearance"
    fresh = {}
    blind._note_overrule(fresh, "veto", "weibull")
    assert fresh["dem_overrule"] == {"rule": "veto", "candidate": "weibull"}


@pytest.mark.parametrize("explains", [True, False])
def test_rescoring_keeps_the_directed_tests_decision_of_a_no_gap(explains):
    """A "no gap" the directed test decided (``--directed decide``): rescored at the diagnosis'
    own levels the rules leave "no gap" again, so the decision stands ("explained (residual)"
    where residual's runs accounted for the gap, else "unexplained"); at a level where the
    rules give a gap of their own (no veto: the emulated "weibull"), the decision has nothing
    to decide."""
    r = _result("explained" if explains else "unexplained", "residual" if explains else None,
                0.001, 0.15, 0.5, veto={"emulated_verdict": "explained",
                                        "emulated_best": "weibull"})
    r["dem_directed"] = {"pointed": "residual", "z": {"residual": 4.2},
                         "decision": {"candidate": "residual", "explains": explains}}
    out = blind.at_levels(r, 0.1)
    assert (out["verdict"], out["best"]) == (("explained", "residual") if explains
                                             else ("unexplained", None))
    assert (blind.at_levels(r, None)["verdict"], blind.at_levels(r, None)["best"]) == (
        "explained", "weibull")


def test_the_directed_side_scores_take_its_decisions_back_and_read_the_checks_block():
    """``directed``: with every decision taken back to "no gap" (``off``) the effect-free
    false alarm and the right answer it gave are gone; as the check's block alone would have
    decided, an answer stands where the block pointed alike, falls where it saw nothing, and a
    block pointing elsewhere is counted unknown."""
    def row(case, variant, effect, verdict, best, pointed, block, explains):
        return {**_row(case, variant, effect, verdict, best, best),
                "directed_z_max": None if pointed is None and block is None else 4.0,
                "directed_pointed": pointed, "directed_block_pointed": block,
                "directed_explains": explains}

    rows = [
        row("a", "full", "none", "explained", "viscosity", "viscosity", None, True),
        row("b", "full", "none", "no_gap", None, None, None, None),
        row("c", "full", "residual", "explained", "residual", "residual", "residual", True),
        row("d", "full", "viscosity", "unexplained", None, "residual", "viscosity", False),
        row("e", "full", "viscosity", "explained", "viscosity", None, None, None),
        row("c", "removed", "residual", "unexplained", None, "viscosity", None, False),
        row("d", "removed", "viscosity", "no_gap", None, None, "residual", None),
        row("e", "removed", "viscosity", "unexplained", None, None, None, None),
    ]
    s = blind.score(rows)
    assert s["top1_accuracy"] == pytest.approx(2 / 3) and s["no_false_alarm"] == 0.5
    assert s["unexplained_when_removed"] == pytest.approx(2 / 3)
    d = s["directed"]
    assert d["decided"] == ["a:full:none:no_gap->explained:viscosity",
                            "c:full:residual:no_gap->explained:residual",
                            "d:full:viscosity:no_gap->unexplained",
                            "c:removed:residual:no_gap->unexplained"]
    assert d["off"] == {"top1_accuracy": pytest.approx(1 / 3), "no_false_alarm": 1.0,
                        "unexplained_when_removed": pytest.approx(1 / 3)}
    block = d["check_block"]
    assert block["no_false_alarm"] == 1.0 and block["top1_accuracy"] == pytest.approx(2 / 3)
    assert block["unexplained_when_removed"] == pytest.approx(1 / 3)
    assert block["unknown"] == ["d:full:viscosity:residual|viscosity",
                                "d:removed:viscosity:None|residual"]


@pytest.mark.parametrize("kept", [True, False])
def test_rescoring_reads_the_rules_on_the_confirmation_before_the_directed_decision(kept):
    """The decision's runs (residual's: they fit the lab and close 60 % of the DEM gap)
    replace the record's confirmation; the rules must not read them as the vetoed weibull's
    (whose own runs closed 10 %, p 0.01: no overrule) nor put the shrink bar on them where the
    emulators saw no gap. Rescored at the diagnosis' own levels, both records give the
    decision back, with its runs as the confirmation -- from the confirmation kept with the
    decision (``kept``) or, for records without it, with the after-figures unknown."""
    seeds = list(range(20))
    runs_y = {"p_before": 0.15, "gap_before": 0.5, "gap_after": 0.2, "p_after": 0.5,
              "shrink": 0.6, "seeds": seeds}
    before_x = {**runs_y, "gap_after": 0.45, "p_after": 0.01, "shrink": 0.1}
    vetoed = _result("explained", "residual", 0.001, 0.15, 0.5,
                     veto={"emulated_verdict": "explained", "emulated_best": "weibull"},
                     candidates=[("weibull", True, 0.3)])
    vetoed["dem_confirmation"] = dict(runs_y)
    vetoed["dem_directed"] = {"pointed": "residual", "decision": {
        "candidate": "residual", "explains": True,
        **({"confirmation_before": before_x} if kept else {})}}
    out = blind.at_levels(vetoed, 0.1)
    assert (out["verdict"], out["best"]) == ("explained", "residual")
    assert out["dem_confirmation"] == runs_y and "dem_overrule" not in out
    # an emulated "no gap" (the baseline fits, p 0.5), the DEM check's p 0.07: the shrink bar
    # (5 % of the omnibus gap) is no judge of the directed test's lab
    runs_y = {**runs_y, "p_before": 0.07, "gap_after": 0.475, "shrink": 0.05}
    plain = _result("explained", "residual", 0.5, 0.07, 0.3)
    plain["dem_confirmation"] = dict(runs_y)
    plain["dem_directed"] = {"pointed": "residual", "decision": {
        "candidate": "residual", "explains": True,
        **({"confirmation_before": {**runs_y, "gap_after": None, "p_after": float("nan"),
                                    "shrink": None}} if kept else {})}}
    out = blind.at_levels(plain, 0.1)
    assert (out["verdict"], out["best"]) == ("explained", "residual")
    assert "dem_shrink_bar" not in out and out["dem_confirmation"] == runs_y


def test_the_block_column_is_the_test_itself_where_it_ran_on_the_checks_packings():
    """``directed_block_pointed``: the check_block's candidate where the test ran on more
    packings than the check (none: it saw nothing there), the test's own where no block is
    recorded (K >= 10: the check already has twenty packings), None where it did not run."""
    assert blind._directed_block_pointed({"dem_directed": {
        "pointed": "viscosity", "check_block": {"pointed": None}}}) is None
    assert blind._directed_block_pointed({"dem_directed": {
        "pointed": "viscosity", "check_block": {"pointed": "residual"}}}) == "residual"
    assert blind._directed_block_pointed({"dem_directed": {"pointed": "viscosity"}}) == (
        "viscosity")
    assert blind._directed_block_pointed({}) is None


def test_the_equal_shares_side_score_reads_session_31s_rule_from_the_zs():
    """``directed.equal_shares``: the level shared equally (the largest z past t(19)'s
    Bonferroni point over the candidates, 3.27 for five at 1 %) read from each record's z's: a
    decision stands where that rule points alike, falls back to "no gap" where it sees
    nothing, and counts unknown where it points elsewhere; the threshold column is the largest
    z's own point."""
    from cohesion_sa.gap.directed import z_threshold

    def aimed(z, pointed, thresholds):
        return {"dem_directed": {"z": z, "level": 0.01, "seeds": list(range(20)),
                                 "pointed": pointed, "thresholds": thresholds}}

    five = {"weibull": 0.1, "weak_plane": 0.2, "compliance": -0.3, "viscosity": 1.0}
    thr = z_threshold(5, 0.01, 19)
    assert thr == pytest.approx(3.27, abs=0.01)
    # residual at 3.1: past its own shared-out point (3.05), short of the equal 3.27
    low = aimed({**five, "residual": 3.1}, "residual", {**dict.fromkeys(five, 3.9),
                                                         "residual": 3.05})
    assert blind._directed_equal_pointed(low) is None
    assert blind._directed_threshold(low) == 3.05
    high = aimed({**five, "residual": 3.5}, "residual", dict.fromkeys([*five, "residual"], 3.0))
    assert blind._directed_equal_pointed(high) == "residual"
    # the pointed candidate's point, not the largest z's, where the two differ
    split = aimed({"a": 3.0, "b": 3.5}, "a", {"a": 2.9, "b": 3.9})
    assert blind._directed_threshold(split) == 2.9
    assert blind._directed_threshold(aimed({"a": 3.0, "b": 3.5}, None,
                                           {"a": 3.2, "b": 3.9})) == 3.9
    # an older record: one threshold for all
    assert blind._directed_threshold({"dem_directed": {"z": {"a": 1.0}, "threshold": 3.3}}) == 3.3
    assert blind._directed_equal_pointed({}) is None

    def row(case, variant, effect, verdict, best, pointed, equal, explains):
        return {**_row(case, variant, effect, verdict, best, best), "directed_z_max": 3.5,
                "directed_pointed": pointed, "directed_equal_pointed": equal,
                "directed_explains": explains}

    rows = [
        row("a", "full", "residual", "explained", "residual", "residual", None, True),
        row("b", "full", "viscosity", "explained", "viscosity", "viscosity", "viscosity", True),
        row("c", "full", "viscosity", "explained", "residual", "residual", "viscosity", True),
        row("d", "full", "none", "no_gap", None, None, None, None),
        row("a", "removed", "residual", "unexplained", None, "viscosity", None, False),
    ]
    s = blind.score(rows)
    assert s["top1_accuracy"] == pytest.approx(2 / 3)
    eq = s["directed"]["equal_shares"]
    assert eq["top1_accuracy"] == pytest.approx(1 / 3) and eq["no_false_alarm"] == 1.0
    assert eq["unexplained_when_removed"] == 0.0
    assert eq["unknown"] == ["c:full:viscosity:residual|viscosity"]


def test_the_specimen_base_moves_the_cases_and_the_pools_seeds():
    """``--specimen-base``: case c's seed is base + 10 c (1000 + 10 c by default, every set to
    session 32), the pool's seeds base .. base + P - 1; a base among the model's own packings
    (below 1000) is refused, naming the value."""
    plain = blind.draw_cases(6, 7, EFFECTS)
    assert [s["seed"] for s in plain] == [1000 + 10 * c for c in range(6)]
    moved = blind.draw_cases(6, 7, EFFECTS, specimen_base=50_000)
    assert [s["seed"] for s in moved] == [50_000 + 10 * c for c in range(6)]
    # the draw itself (kinds, magnitudes, points) does not depend on the base
    strip = [{k: v for k, v in s.items() if k != "seed"} for s in plain]
    assert strip == [{k: v for k, v in s.items() if k != "seed"} for s in moved]
    pool = blind.pool_packing_seeds(3, 5, 40, "random", 2066, base=50_000)
    assert all(50_000 <= k < 50_040 for k in pool)
    assert [k - 50_000 for k in pool] == [k - 1000 for k in
                                          blind.pool_packing_seeds(3, 5, 40, "random", 2066)]
    with pytest.raises(ValueError, match="specimen base = 67"):
        blind.draw_cases(6, 7, EFFECTS, specimen_base=67)
    with pytest.raises(ValueError, match="specimen base = 12"):
        blind.pool_packing_seeds(0, 5, 40, base=12)


def test_each_set_takes_specimens_of_its_own_by_default():
    """The default specimen base is the set's (100000 + 1000 (seed - 2000)), so two sets' labs
    share no specimen (every set to 2084 took 1000: the same packings for case c of every set,
    and with a pool the same 40); sets 2085 - 2087 were so made by hand."""
    assert blind.set_specimen_base(2085) == 185_000 and blind.set_specimen_base(2087) == 187_000
    seeds = {s: [x["seed"] for x in blind.draw_cases(24, s, EFFECTS,
                                                     specimen_base=blind.set_specimen_base(s))]
             for s in (2086, 2087)}
    spans = {s: set(range(min(v), max(v) + 10)) for s, v in seeds.items()}  # 10 seeds a case
    assert not spans[2086] & spans[2087]
    assert blind.set_specimen_base(7) >= blind.SPECIMEN_FLOOR  # any seed: past the model's
    with pytest.raises(ValueError, match="1001 specimen seeds"):
        blind.set_specimen_base(2086, 1001)
