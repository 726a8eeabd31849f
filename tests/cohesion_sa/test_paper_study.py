"""The study pipeline end to end on a cheap analytic stand-in for the DEM (same five parameters,
same three responses), so the plumbing is checked in seconds against answers known by
construction."""

import json
import math
from dataclasses import dataclass

import numpy as np

from cohesion_sa import designs
from cohesion_sa.model import ModelResult
from cohesion_sa.paper_study import StudyPlan, run_study
from cohesion_sa.space import Parameter, ParameterSpace, paper_space


@dataclass(frozen=True)
class PaperLike:
    """F_max driven by NSL and log NS (and their product), stiffness by YM then TSL."""

    name: str = "paper_like"
    version: str = "1"
    response_names: tuple = ("F_max", "energy", "stiffness")

    def config(self):
        return {}

    def evaluate(self, p, seed=0):
        lns = math.log10(p["NS"]) - 7.0
        f_max = 0.01 * p["NSL"] * lns + 0.2 * lns
        stiffness = 0.3 * p["YM"] + 0.004 * p["TSL"] + 1.0
        energy = 1e-3 * f_max**2 / stiffness
        return ModelResult({"F_max": f_max, "energy": energy, "stiffness": stiffness})


def test_study_pipeline_on_an_analytic_stand_in(tmp_path):
    # Table 1's ranges with two levels each keep the factorial at 2^5 = 32 runs (seconds).
    space = ParameterSpace(tuple(Parameter(p.name, p.low, p.high, p.unit, p.scale,
                                           levels=(p.low, p.high))
                                 for p in paper_space().parameters))
    plan = StudyPlan(model=PaperLike(), space=space, design=designs.factorial(space),
                     training=designs.lhs(space, 48, seed=2),
                     validation=designs.lhs(space, 16, seed=1), gp_sobol_N=256, gp_draws=16)
    summary = run_study(plan, tmp_path / "store", tmp_path / "out", backend="serial",
                        progress=False)
    assert summary["runs"] == 32 and summary["failed"] == 0
    html = (tmp_path / "out" / "report.html").read_text()
    assert "Sobol" in html and "data:image/png;base64" in html
    on_disk = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert on_disk["runs"] == 32
    # A smooth model: GPs trained on 32 factorial + 48 LHS runs predict held-out points well.
    assert {row["response"] for row in summary["validation"]} == {"F_max", "energy", "stiffness"}
    for row in summary["validation"]:
        assert row["r2"] > 0.95, row
    st = summary["sobol_gp"]
    # By construction TS plays no role and YM/TSL none in F_max; NSL and NS drive it.
    f = st["F_max"]["ST"]
    assert min(f["NSL"], f["NS"]) > 0.1 and max(f["TS"], f["YM"], f["TSL"]) < 0.05
    s = st["stiffness"]["ST"]
    assert s["YM"] > s["TSL"] > max(s["NS"], s["TS"], s["NSL"])
    # The paper's stiffness form (YM, YM², NSL, NSL², TSL, TSL²) holds the exact (linear)
    # model: R² ≈ 1 (two levels leave the squares collinear; OLS's pseudo-inverse copes).
    assert summary["r2_paper_forms"]["stiffness"] > 0.999
    # Rerunning reuses every stored run: nothing is recomputed.
    again = run_study(plan, tmp_path / "store", tmp_path / "out2", backend="serial",
                      progress=False)
    frame = __import__("pandas").read_parquet(tmp_path / "out2" / "runs.parquet")
    assert frame["cached"].all() and again["runs"] == 32
    np.testing.assert_allclose(again["sobol_gp"]["F_max"]["ST"]["NSL"], f["NSL"])


def test_study_command_on_a_study_file_gives_direct_and_gp_indices(tmp_path, capsys):
    """`cohesion-sa study FILE` on Sobol G (exact indices known): direct Saltelli indices from
    the main design and GP indices from 40 training runs, both near the exact ones."""
    from cohesion_sa.analytic import SobolG
    from cohesion_sa.cli import main

    toml = tmp_path / "g.toml"
    toml.write_text(
        'name = "g"\n[model]\nname = "sobol_g"\nconfig = { a = [0.0, 1.0, 9.0] }\n'
        '[space]\npreset = "model"\n[design]\nscheme = "saltelli"\nsize = 512\nseed = 1\n'
        '[run]\nseed = 0\nbackend = "serial"\n[store]\npath = "store"\n'
        '[analyses]\nresponses = ["y"]\ntraining = { size = 40, seed = 2 }\n'
        'validation = { size = 20, seed = 3 }\ngp_sobol_N = 256\ngp_draws = 16\n')
    rc = main(["study", str(toml), "--out", str(tmp_path / "out"), "--backend", "serial",
               "--no-progress", "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    exact = SobolG(a=(0.0, 1.0, 9.0)).exact_indices()
    by_method = {s["method"]: s for s in summary["sobol"]}
    for method, tol in (("direct", 0.06), ("gp", 0.1)):
        # direct: N=512 Saltelli, bootstrap half-widths about 0.03-0.05; GP: the |x - 1/2| kink of
        # G is hard for a smooth GP, so a looser 0.1
        st = np.array([by_method[method]["ST"][n] for n in ("x1", "x2", "x3")])
        np.testing.assert_allclose(st, exact["ST"], atol=tol, err_msg=method)


def test_a_study_can_fit_its_gps_on_cross_validated_box_cox_scales(tmp_path):
    """y_transform = "boxcox": each response's exponent is chosen on the training runs and the
    choice (with its CV table) is in the summary and the report."""
    space = ParameterSpace(tuple(Parameter(p.name, p.low, p.high, p.unit, p.scale,
                                           levels=(p.low, p.high))
                                 for p in paper_space().parameters))
    plan = StudyPlan(model=PaperLike(), space=space, design=designs.factorial(space),
                     training=designs.lhs(space, 24, seed=2),
                     validation=designs.lhs(space, 8, seed=1), gp_sobol_N=128, gp_draws=8,
                     responses=("F_max", "stiffness"), y_transform="boxcox")
    summary = run_study(plan, tmp_path / "store", tmp_path / "out", backend="serial",
                        progress=False)
    sel = summary["boxcox_selection"]
    assert set(sel) == {"F_max", "stiffness"}
    for r, row in sel.items():
        table = {float(k): v for k, v in row["cv_rmse"].items()}
        assert row["lambda"] == min(table, key=table.get)
        expect = "log" if row["lambda"] == 0 else f"boxcox {row['lambda']:g}"
        assert summary["gp_scale"][r] == expect
    html = (tmp_path / "out" / "report.html").read_text()
    assert "GP fitted scale:" in html
    # the default intervals: calibrated on the selection's own cross-validation, summarised
    cal = summary["interval_calibration"]
    assert set(cal) == {"F_max", "stiffness"}
    from cohesion_sa.surrogates import SurrogateSet

    fitted = SurrogateSet.load(tmp_path / "out" / "surrogates.pkl")
    for r, row in cal.items():
        assert row["runs"] == 56 and row["folds"] == 5 and row["repeats"] == 3
        assert row["multiplier_95"] == fitted.models[r].interval_calibration_.multiplier(0.95)
    assert "intervals calibrated by 3×5-fold cross-validation" in html


def test_a_study_too_small_for_calibrated_intervals_is_refused_before_it_runs(tmp_path):
    import pytest

    space = paper_space()
    plan = StudyPlan(model=PaperLike(), space=space, design=designs.lhs(space, 8, seed=1),
                     training=designs.lhs(space, 8, seed=2), validation=None)
    with pytest.raises(ValueError, match=r"learn from 16 runs; intervals = 'cv' needs at "
                                         r"least 20 .*intervals = \"gaussian\""):
        run_study(plan, tmp_path / "store", tmp_path / "out", backend="serial",
                  progress=False)
    assert not (tmp_path / "out" / "runs.parquet").exists()


def test_a_study_file_with_an_unknown_gp_scale_is_refused(tmp_path):
    import pytest

    from cohesion_sa.paper_study import plan_from_study
    from cohesion_sa.study import load_study

    toml = tmp_path / "s.toml"
    toml.write_text(
        'name = "g"\n[model]\nname = "sobol_g"\nconfig = { a = [0.0, 1.0] }\n'
        '[space]\npreset = "model"\n[design]\nscheme = "lhs"\nsize = 8\nseed = 1\n'
        '[store]\npath = "store"\n'
        '[analyses]\ny_transform = "sqrt"\n')
    with pytest.raises(ValueError, match=r"y_transform = 'sqrt'; allowed: log, boxcox"):
        plan_from_study(load_study(toml))
    toml.write_text(toml.read_text().replace('y_transform = "sqrt"', 'intervals = "wide"'))
    with pytest.raises(ValueError, match=r"intervals = 'wide'; allowed: cv, gaussian"):
        plan_from_study(load_study(toml))
    toml.write_text(toml.read_text().replace('intervals = "wide"', 'intervals = "gaussian"'))
    assert plan_from_study(load_study(toml)).intervals == "gaussian"
