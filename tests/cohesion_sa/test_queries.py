"""Forward and inverse queries, the check against the real model, and the CLI commands."""

import json
import warnings

import numpy as np
import pytest
from _curve_model import SPACE, curves, responses  # noqa: E402

from cohesion_sa import designs
from cohesion_sa.cli import main
from cohesion_sa.model import ModelResult
from cohesion_sa.queries import check_point, forward, inverse, inverse_curve
from cohesion_sa.surrogates import SurrogateSet

TRUE = {"E": 30.0, "K": 1e9, "S": 500.0}


@pytest.fixture(scope="module")
def surrogates():
    train = designs.lhs(SPACE, 80, seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = SurrogateSet.fit(SPACE, train.X, responses(train.X), n_restarts_optimizer=0)
        s.fit_curves(train.X, curves(train.X), n_grid=48, n_restarts_optimizer=0)
    return s


def _truth():
    return {k: float(v[0]) for k, v in responses(np.array([[30.0, 1e9, 500.0]])).items()}


def test_forward_matches_the_model(surrogates):
    out = forward(surrogates, TRUE)
    for r, y in _truth().items():
        # 80 runs of smooth functions: relative error ~1e-4; 1 % bound.
        assert out[r]["mean"] == pytest.approx(y, rel=0.01)
        assert out[r]["low"] <= out[r]["mean"] <= out[r]["high"]
    with pytest.raises(ValueError, match="S = 5000.0 kPa is outside"):
        forward(surrogates, dict(TRUE, S=5000.0))


def test_inverse_from_targets_reaches_them_and_contains_the_truth(surrogates):
    t = _truth()
    res = inverse(surrogates, {"F_max": t["F_max"], "stiffness": t["stiffness"]},
                  rel_sigma=0.02, seed=0)
    best = np.array([[res.best[n] for n in SPACE.names]])
    true_at_best = responses(best)
    for r in ("F_max", "stiffness"):  # the model itself reaches the target at the answer
        assert true_at_best[r][0] == pytest.approx(t[r], rel=0.02)
    # E and S are identified (F_max ~ S, stiffness ~ E): truth inside the 5-95 % range.
    for n in ("E", "S"):
        assert res.summary.loc[n, "q05"] <= TRUE[n] <= res.summary.loc[n, "q95"]
    # K moves F_max by only 10 % per decade: a 2 % target leaves it spread over > 0.3 decades.
    assert res.summary.loc["K", "std_log10"] > 0.15
    assert res.ess > 50
    with pytest.raises(ValueError, match="bogus"):
        inverse(surrogates, {"bogus": 1.0})


def test_inverse_from_a_curve_and_replicates(surrogates):
    c = curves(np.array([[30.0, 1e9, 500.0]]))[0]
    res = inverse_curve(surrogates, c, rel_sigma=0.03, seed=0)
    for n in ("E", "S"):
        assert res.summary.loc[n, "q05"] <= TRUE[n] <= res.summary.loc[n, "q95"]
    rng = np.random.default_rng(0)
    reps = [np.column_stack([c[:, 0], c[:, 1] * (1 + rng.normal(0, 0.02))]) for _ in range(4)]
    res2 = inverse_curve(surrogates, reps, seed=1)
    assert res2.targets["curve_replicates"] == 4
    assert abs(res2.best["S"] - 500.0) < 60.0  # 2 % replicate scatter of a force ∝ S


class _Model:
    name, version, response_names = "closed_form", "1", ("F_max", "stiffness", "energy")

    def config(self):
        return {}

    def evaluate(self, params, seed):
        X = np.array([[params[n] for n in SPACE.names]])
        return ModelResult({k: float(v[0]) for k, v in responses(X).items()})


def test_check_point_reports_the_surrogate_error(surrogates):
    table = check_point(_Model(), surrogates, TRUE)
    assert set(table.index) == {"F_max", "stiffness", "energy"}
    np.testing.assert_allclose(table["error"], table["predicted"] - table["model"])
    assert table.loc["F_max", "inside_95"]


def test_cli_predict_and_estimate(surrogates, tmp_path, capsys):
    path = surrogates.save(tmp_path / "s.joblib")
    args = ["-p", "E=30", "-p", "K=1e9", "-p", "S=500"]
    assert main(["predict", str(path), *args, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["predictions"]["F_max"]["mean"] == pytest.approx(_truth()["F_max"], rel=0.01)
    assert main(["estimate", str(path), "-t", "F_max=10", "-t", "stiffness=17.24",
                 "--rel-sigma", "0.02", "--json"]) == 0
    est = json.loads(capsys.readouterr().out)
    assert 400 < est["best"]["S"] < 600
    assert {r["parameter"] for r in est["spread"]} == {"E", "K", "S"}
    c = curves(np.array([[30.0, 1e9, 500.0]]))[0]
    csv = tmp_path / "lab.csv"
    csv.write_text("displacement_mm,force_N\n" + "\n".join(f"{u},{f}" for u, f in c))
    assert main(["estimate", str(path), "--curve", str(csv), "--json"]) == 0
    assert "best" in json.loads(capsys.readouterr().out)
    assert main(["predict", str(path), "-p", "E=30", "-p", "K=1e9", "-p", "S=5000"]) == 2
    assert "S = 5000.0 kPa is outside" in capsys.readouterr().err
    assert main(["estimate", str(path)]) == 2
    assert "either --target" in capsys.readouterr().err
    assert main(["predict", str(tmp_path / "none.joblib"), *args]) == 2
