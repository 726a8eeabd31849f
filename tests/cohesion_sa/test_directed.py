"""The directed test (cohesion_sa.gap.directed) on Gaussian features with known answers: its
level under "no gap", the candidate it points to, its blindness to a recalibration, its
refusals; and run_directed's wiring with a stand-in for the DEM."""

from __future__ import annotations

import numpy as np
import pytest

from cohesion_sa.gap import directed as dt

P = 5
FLOOR = np.full(P, 1e-6)  # far below the unit scatter: the floor plays no part
# three candidates' directions (unit-variance features) and one parameter's (feature 0)
DIRS = {"a": np.array([0.0, 1.0, 0.0, 0.0, 0.0]),
        "b": np.array([0.0, 0.0, 1.0, 0.5, 0.0]),
        "c": np.array([0.0, 0.0, 0.0, 0.0, 1.0])}
J = np.array([[1.0], [0.0], [0.0], [0.0], [0.0]])


def runs(rng, m=20, scale=1.0):
    """Baseline runs and each candidate's on the same packings (the packing's draw shared, a
    little scatter of the effect's own)."""
    B = rng.standard_normal((m, P))
    return B, {c: B + scale * d + 0.05 * rng.standard_normal((m, P)) for c, d in DIRS.items()}


def test_no_gap_is_seen_at_most_at_its_level():
    # Under "no gap" each z is ~t(19) (20 runs) and the largest of three passes the Bonferroni
    # point of 5 % at most 5 % of the time (a little less, the three being nearly independent:
    # 1 - (1 - 0.05/3)^3 = 4.9 %). 400 labs: 20 expected, binomial sd 4.4; the bound is
    # 20 + 3 sd. (Against the normal's point the same labs pass 7.4 % of the time.)
    rng = np.random.default_rng(31)
    thr = dt.z_threshold(3, 0.05, dof=19)
    seen = 0
    for _ in range(400):
        B, E = runs(rng)
        lab = rng.standard_normal((5, P))
        z = dt.directed_z(lab, B, E, J, FLOOR)
        seen += max(z.values()) > thr
    assert seen <= 33


@pytest.mark.parametrize("effect", sorted(DIRS))
def test_a_lab_with_an_effect_points_to_it(effect):
    # the lab's five replicates moved 3.5 sd along the effect's direction: its z ~ 3.5 sqrt(5)
    # / sqrt(1 + 5/20) = 7.0 (sd ~1) against ~0 for the others (b's direction shares no feature
    # with a's or c's), and the threshold 2.9 (t(19), 1 % over three): 20 labs, each must point
    # to the effect (a miss needs a 4-sd draw)
    rng = np.random.default_rng(32)
    for _ in range(20):
        B, E = runs(rng)
        lab = rng.standard_normal((5, P)) + 3.5 * DIRS[effect] / np.linalg.norm(DIRS[effect])
        det = dt.directed_detection(lab, B, E, J, {c: 1.0 for c in DIRS}, range(20))
        assert det.pointed == effect and det.seen


def test_a_recalibration_does_not_move_it():
    # a lab moved along J (what refitting the parameter does) keeps every z, to rounding
    rng = np.random.default_rng(33)
    B, E = runs(rng)
    lab = rng.standard_normal((5, P)) + DIRS["a"]
    z0 = dt.directed_z(lab, B, E, J, FLOOR)
    z1 = dt.directed_z(lab + 3.0 * J[:, 0], B, E, J, FLOOR)
    for c in DIRS:
        assert z1[c] == pytest.approx(z0[c], abs=1e-9)


def test_a_direction_inside_the_recalibration_span_is_not_a_test():
    # a candidate that moves only what the parameter moves is absorbed: no z (NaN), and it is
    # never pointed to
    rng = np.random.default_rng(34)
    B = rng.standard_normal((20, P))
    E = {"absorbed": B + J[:, 0], "real": B + DIRS["c"]}
    lab = rng.standard_normal((5, P)) + 2.0 * J[:, 0]
    z = dt.directed_z(lab, B, E, J, FLOOR)
    assert np.isnan(z["absorbed"]) and np.isfinite(z["real"])


def test_the_metric_is_blind_to_its_span_and_keeps_the_rest():
    rng = np.random.default_rng(35)
    M = rng.standard_normal((P, P))
    S = M @ M.T + P * np.eye(P)
    Jr = rng.standard_normal((P, 2))
    A = dt.recalibration_metric(S, Jr)
    assert np.allclose(A @ Jr, 0.0, atol=1e-10)
    assert np.allclose(A @ S @ A, A, atol=1e-10)  # a projector in the S metric
    assert np.allclose(dt.recalibration_metric(S, np.zeros((P, 1))), np.linalg.inv(S))


def test_bad_input_is_refused():
    rng = np.random.default_rng(36)
    B, E = runs(rng)
    with pytest.raises(ValueError, match="row for row"):
        dt.directed_z(np.zeros((5, P)), B, {"a": B[:10]}, J)
    with pytest.raises(ValueError, match="need"):
        dt.directed_z(np.zeros((5, P - 1)), B, E, J)
    with pytest.raises(ValueError, match="n_candidates"):
        dt.z_threshold(0)
    with pytest.raises(ValueError, match="level"):
        dt.z_threshold(3, 1.5)
    with pytest.raises(ValueError, match="dof"):
        dt.z_threshold(3, 0.01, dof=0)


def test_run_directed_runs_each_candidate_on_the_baselines_packings_at_its_reference():
    # a stand-in for the DEM: features linear in the parameters plus a packing's draw (the same
    # for every model on one packing); viscosity moves feature 1 by its damping. The lab has the
    # effect at damping 1.5; the candidates are run at their reference magnitudes (half their
    # range: viscosity 1.0, residual 0.25) on the seeds given, and the test points to viscosity.
    calls = []
    draws = {s: np.random.default_rng(s).standard_normal(7) * 0.1 for s in range(100)}

    def features_of(effect, params, seeds):
        calls.append((effect, dict(params), tuple(seeds)))
        shift = np.zeros(7)
        if effect == "viscosity":
            shift[1] = 0.3 * params["bond_damping"]
        if effect == "residual":
            shift[4] = 0.3 * params["residual_fraction"]
        return np.array([draws[s] + shift for s in seeds])

    class Emulator:  # the baseline's features move with NSL along feature 0 only
        from cohesion_sa.gap.pipeline import _space
        space = _space(None)

        def predict_features(self, X):
            X = np.atleast_2d(X)
            F = np.zeros((len(X), 7))
            F[:, 0] = X[:, 2] / 1000.0
            return F, np.ones_like(F)

    lab = np.array([draws[50 + r] + np.array([0, 0.45, 0, 0, 0, 0, 0]) for r in range(5)])
    base = {"YM": 40.0, "NS": 1e9, "NSL": 500.0, "TS": 1e9, "TSL": 500.0}
    from cohesion_sa.gap.pipeline import _space
    spaces = {c: _space(c) for c in ("viscosity", "residual")}
    det = dt.run_directed(lab, base, range(8, 18), spaces, Emulator(), features_of)
    assert [c[0] for c in calls] == [None, "viscosity", "residual"]
    assert all(c[2] == tuple(range(8, 18)) for c in calls)
    assert calls[1][1]["bond_damping"] == pytest.approx(1.0)
    assert calls[2][1]["residual_fraction"] == pytest.approx(0.25)
    assert det.magnitudes == {"viscosity": 1.0, "residual": 0.25}
    assert det.pointed == "viscosity"
    assert det.to_dict()["seen"] is True
    with pytest.raises(ValueError, match="candidates"):
        dt.run_directed(lab, base, range(8, 18), {}, Emulator(), features_of)


def test_directed_after_reads_the_lab_against_the_candidates_own_runs():
    # The lab lies 3.5 sd along a's direction from the baseline: seen, pointing to a. Read
    # against runs that sit where the lab is (the candidate at the lab's magnitude, the same
    # packings' scatter) z_after is ~N(0, 1) -- this seed's within the 5 % point of t(19),
    # 2.09; against the baseline's own runs it is the detection's z again, far outside
    rng = np.random.default_rng(37)
    B, E = runs(rng)
    shift = 3.5 * DIRS["a"]
    lab = rng.standard_normal((5, P)) + shift
    det = dt.directed_detection(lab, B, E, J, {c: 1.0 for c in DIRS}, range(20))
    assert det.pointed == "a"
    there = B + shift + 0.01 * rng.standard_normal(B.shape)
    after = dt.directed_after(det, lab, "a", there)
    assert after["accounts"] and abs(after["z_after"]) < after["bound"]
    assert after["z_before"] == det.z["a"] > det.thresholds["a"]
    assert after["bound"] == pytest.approx(2.093, abs=1e-3)
    back = dt.directed_after(det, lab, "a", B)
    assert not back["accounts"] and back["z_after"] == pytest.approx(det.z["a"], rel=1e-12)
    with pytest.raises(ValueError, match="no runs"):
        dt.directed_after(det, lab, "absent", there)


def test_a_feature_the_jacobian_lacks_is_left_out_not_unprojected():
    # a NaN row of J (an emulator without that feature) drops the feature; the rest stays
    # blind to the recalibration: moving the lab along J's finite part leaves z as it was
    rng = np.random.default_rng(38)
    B, E = runs(rng)
    lab = rng.standard_normal((5, P)) + DIRS["b"]
    Jn = J.copy()
    Jn[4, 0] = np.nan
    z0 = dt.directed_z(lab, B, E, Jn, FLOOR)
    z1 = dt.directed_z(lab + 3.0 * np.nan_to_num(Jn[:, 0]), B, E, Jn, FLOOR)
    for c in ("a", "b"):
        assert z1[c] == pytest.approx(z0[c], abs=1e-9)
    with pytest.raises(ValueError, match="jacobian"):
        dt.recalibration_metric(np.eye(P), Jn)


def test_runs_without_a_feature_the_detection_read_do_not_account():
    rng = np.random.default_rng(39)
    B, E = runs(rng)
    lab = rng.standard_normal((5, P)) + 3.5 * DIRS["a"]
    det = dt.directed_detection(lab, B, E, J, {c: 1.0 for c in DIRS}, range(20))
    there = B + 3.5 * DIRS["a"]
    there[:, 3] = np.nan
    after = dt.directed_after(det, lab, "a", there)
    assert after["accounts"] is False and np.isnan(after["z_after"])


def test_the_first_block_reads_the_same_lab_on_fewer_packings():
    # the first 10 of 20 packings: the z's of directed_z on those rows, t(9)'s point (above
    # t(19)'s), the candidate pointed to as the full test's where both see the lab
    rng = np.random.default_rng(37)
    B, E = runs(rng)
    lab = rng.standard_normal((5, P)) + 3.5 * DIRS["c"]
    det = dt.directed_detection(lab, B, E, J, {c: 1.0 for c in DIRS}, range(20))
    block = dt.first_block(det, lab, 10)
    want = dt.directed_z(lab, B[:10], {c: v[:10] for c, v in E.items()}, J)
    assert block["z"] == pytest.approx(want) and block["packings"] == 10
    for c in DIRS:
        assert block["thresholds"][c] == pytest.approx(dt.z_threshold(3, dt.DIRECTED_LEVEL, 9))
        assert block["thresholds"][c] > det.thresholds[c]
    assert block["pointed"] == det.pointed == "c"
    with pytest.raises(ValueError, match="m = 1"):
        dt.first_block(det, lab, 1)
    with pytest.raises(ValueError, match="m = 21"):
        dt.first_block(det, lab, 21)


def test_miss_shares_give_the_range_each_candidates_limit_leaves_unseen():
    # limits at 0.2 of [0, 0.8] (a quarter missed), none in [0, 2] (all missed), 0.1 of [0, 1]
    # (a tenth): raw 0.25, 1, 0.1, normalised by their sum 1.35
    shares = dt.miss_shares({"w": 0.2, "v": None, "k": 0.1},
                            {"w": (0.0, 0.8), "v": (0.0, 2.0), "k": (0.0, 1.0)})
    assert shares == pytest.approx({"w": 0.25 / 1.35, "v": 1 / 1.35, "k": 0.1 / 1.35})
    assert dt.miss_shares({"a": None, "b": None}, {"a": (0, 1), "b": (0, 1)}) == {"a": 0.5,
                                                                                 "b": 0.5}
    with pytest.raises(ValueError, match=r"limits\['w'\] = 0.9"):
        dt.miss_shares({"w": 0.9}, {"w": (0.0, 0.8)})
    with pytest.raises(ValueError, match=r"limits\['w'\] = 0.0"):
        dt.miss_shares({"w": 0.0}, {"w": (0.0, 0.8)})
    with pytest.raises(ValueError, match="no bounds"):
        dt.miss_shares({"w": 0.2}, {})
    with pytest.raises(ValueError, match=r"bounds\['w'\]"):
        dt.miss_shares({"w": 0.2}, {"w": (1.0, 1.0)})
    with pytest.raises(ValueError, match="none given"):
        dt.miss_shares({}, {})


def test_thresholds_follow_the_shares_and_keep_the_family_wise_level():
    # equal shares give the Bonferroni point; a share of 0.8 of 1 % is t(19)'s 0.8 % point;
    # shares that do not sum to 1, or miss a candidate, are refused
    eq = dt.z_thresholds({c: 1 / 3 for c in "abc"}, 0.01, 19)
    assert all(v == pytest.approx(dt.z_threshold(3, 0.01, 19)) for v in eq.values())
    w = dt.z_thresholds({"a": 0.8, "b": 0.1, "c": 0.1}, 0.01, 19)
    from scipy.stats import t
    assert w["a"] == pytest.approx(t.isf(0.008, 19)) and w["b"] == pytest.approx(t.isf(0.001, 19))
    assert w["a"] < eq["a"] < w["b"]
    with pytest.raises(ValueError, match="summing to 1"):
        dt.z_thresholds({"a": 0.5, "b": 0.6}, 0.01, 19)
    with pytest.raises(ValueError, match="need one for each"):
        dt.directed_detection(np.zeros((5, P)), np.zeros((20, P)), {"a": np.zeros((20, P))},
                              J, {"a": 1.0}, range(20), shares={"b": 1.0})


def test_weighted_shares_hold_the_level_and_buy_power_where_the_share_is():
    # Under "no gap" the weighted test (shares 0.8, 0.1, 0.1 at 5 %) passes at most its level:
    # 400 labs, 20 expected, bound 20 + 3 sd as above. A lab 1.3 sd along a's direction (its z
    # ~N(2.9, 1.2) here) is seen more often with a's larger share: a's point falls from the
    # equal Bonferroni 2.29 (t(19), 5 % over three) to 1.85 (t(19) at 4 %), so ~11 % of the
    # labs, those between the two, are seen only by the weighted test (paired: the same labs,
    # ~22 of 200, binomial sd ~4.4); the bound, 10 more, lies ~2.7 sd below
    rng = np.random.default_rng(40)
    shares = {"a": 0.8, "b": 0.1, "c": 0.1}
    seen = 0
    for _ in range(400):
        B, E = runs(rng)
        det = dt.directed_detection(rng.standard_normal((5, P)), B, E, J,
                                    {c: 1.0 for c in DIRS}, range(20), 0.05, shares)
        seen += det.seen
    assert seen <= 33
    hits = {"equal": 0, "weighted": 0}
    for _ in range(200):
        B, E = runs(rng)
        lab = rng.standard_normal((5, P)) + 1.3 * DIRS["a"]
        for name, sh in (("equal", None), ("weighted", shares)):
            det = dt.directed_detection(lab, B, E, J, {c: 1.0 for c in DIRS}, range(20),
                                        0.05, sh)
            hits[name] += det.pointed == "a"
    assert hits["weighted"] >= hits["equal"] + 10, hits


def test_the_pointed_candidate_is_the_one_past_its_point_by_the_most():
    # two candidates past their points (t(19) at 1 %): with shares 0.98 / 0.02, a at z 3.6
    # (p ~9.6e-4, ratio 9.8e-4; its point 2.55) is pointed over b at the larger z 4.6 (p
    # ~9.6e-5, ratio 4.8e-3; its point 4.3); with equal shares (points 2.86) b, the smaller p
    from scipy.stats import t

    for shares, want in (({"a": 0.98, "b": 0.02}, "a"), ({"a": 0.5, "b": 0.5}, "b")):
        thr = dt.z_thresholds(shares, 0.01, 19)
        assert thr["a"] < 3.6 and thr["b"] < 4.6
        det = dt.DirectedDetection(z={"a": 3.6, "b": 4.6}, thresholds=thr, magnitudes={},
                                   seeds=(), level=0.01, shares=shares, dof=19)
        assert det.pointed == want and det.to_dict()["dof"] == 19
    assert dt.z_thresholds({"a": 0.02, "b": 0.98}, 0.01, 19)["a"] == pytest.approx(
        t.isf(0.0002, 19))
    # thresholds that are not the shares' points are refused: "passes" and "pointed" would
    # disagree
    with pytest.raises(ValueError, match="are not the points of shares"):
        dt.DirectedDetection(z={"a": 3.6, "b": 4.0}, thresholds={"a": 2.5, "b": 3.9},
                             magnitudes={}, seeds=(), level=0.01,
                             shares={"a": 0.98, "b": 0.02}, dof=19)
    with pytest.raises(ValueError, match="dof = True"):
        dt.z_thresholds({"a": 1.0}, 0.01, True)
    # far tails do not tie: z 40 and 45 under N(0, 1) (sf underflows to 0 for both)
    thr = dt.z_thresholds({"a": 0.5, "b": 0.5}, 0.01, None)
    det = dt.DirectedDetection(z={"a": 40.0, "b": 45.0}, thresholds=thr, magnitudes={},
                               seeds=(), level=0.01, shares={"a": 0.5, "b": 0.5}, dof=None)
    assert det.pointed == "b"
