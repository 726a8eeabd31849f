"""Synthetic experiments: seeds, noise model, files, the lab-file reader and the command."""

import json

import numpy as np
import pytest

from cohesion_sa.cli import main
from cohesion_sa.gap import synth as S
from reference_dem.effects.compliance import series_curve


class FakeRunner:
    """A closed-form 'sample': F = k u to the peak, linear softening to 0, peak set by the
    packing seed (specimen scatter); applies the effects' curve transforms like the DEM runner."""

    def __init__(self, n=400):
        self.calls = []
        self.n = n

    def model(self, seed):
        f_p = 10.0 * (1.0 + 0.02 * ((seed * 7) % 5 - 2))
        u = np.linspace(0.0, 6.0, self.n)
        f = np.where(u <= 2.0, f_p * u / 2.0, np.maximum(f_p - 8.0 * (u - 2.0), 0.0))
        return np.column_stack([u, f])

    def __call__(self, params, config, seed, effects):
        self.calls.append((dict(params), config, seed, tuple(e.name for e in effects)))
        c = self.model(seed)
        for e in effects:
            c = e.transform_curve(c)
        return c


QUIET = S.Noise(0.0, 0.0, 0.0, 0.0)


def test_given_packing_seeds_replace_seed_plus_r_and_bad_ones_are_named():
    a = S.synth_case("none", replicates=3, seed=10, runner=(ra := FakeRunner()),
                     packing_seeds=[1007, 1003, 1005])
    b = S.synth_case("none", replicates=3, seed=10, runner=FakeRunner())
    assert [call[2] for call in ra.calls] == [1007, 1003, 1005]
    assert a.label["packing_seeds"] == [1007, 1003, 1005] and a.label["seed"] == 10
    assert not np.array_equal(a.curves["R1"], b.curves["R1"])  # other specimens
    for bad in ([1, 1, 2], [1, 2], [1, 2, -3]):
        with pytest.raises(ValueError, match=r"packing_seeds = .*need 3 distinct integers"):
            S.synth_case("none", replicates=3, seed=10, runner=FakeRunner(), packing_seeds=bad)


def test_same_seed_same_case_and_packing_seeds_per_replicate():
    a = S.synth_case("weibull", 0.3, replicates=4, seed=10, runner=(ra := FakeRunner()))
    b = S.synth_case("weibull", 0.3, replicates=4, seed=10, runner=FakeRunner())
    c = S.synth_case("weibull", 0.3, replicates=4, seed=11, runner=FakeRunner())
    assert [k for k in a.curves] == ["R1", "R2", "R3", "R4"]
    assert all(np.array_equal(a.curves[k], b.curves[k]) for k in a.curves)
    assert a.label == b.label
    assert not np.array_equal(a.curves["R1"], c.curves["R1"])
    assert [call[2] for call in ra.calls] == [10, 11, 12, 13]
    assert a.label["packing_seeds"] == [10, 11, 12, 13]
    assert all(call[3] == ("weibull",) for call in ra.calls)
    assert a.label["effect"] == "weibull" and a.label["parameter"] == "weibull_cov"


def test_without_noise_the_replicates_are_the_model_curves():
    fake = FakeRunner()
    case = S.synth_case("compliance", 0.05, replicates=3, seed=2, noise=QUIET, runner=fake)
    for r, seed in zip(case.curves, (2, 3, 4), strict=True):
        assert np.array_equal(case.curves[r], series_curve(fake.model(seed), 0.05))


def test_white_force_noise_has_the_stated_size():
    fake = FakeRunner(n=4000)
    noise = S.Noise(force_noise=0.01, force_gain=0.0, disp_noise=0.0, disp_gain=0.0)
    case = S.synth_case("none", replicates=2, seed=0, noise=noise, runner=fake)
    for r, seed in zip(case.curves, (0, 1), strict=True):
        model = fake.model(seed)
        resid = case.curves[r][:, 1] - model[:, 1]
        assert np.array_equal(case.curves[r][:, 0], model[:, 0])
        # 4,000 draws: the sample SD is within 5 % of sigma with probability > 1 - 1e-6
        assert np.std(resid) == pytest.approx(0.01 * model[:, 1].max(), rel=0.05)
        assert abs(resid.mean()) < 5 * 0.01 * model[:, 1].max() / np.sqrt(4000)


def test_gains_scatter_between_replicates():
    fake = FakeRunner(n=50)
    noise = S.Noise(force_noise=0.0, force_gain=0.02, disp_noise=0.0, disp_gain=0.03)
    case = S.synth_case("none", replicates=50, seed=5, noise=noise, runner=fake)
    g_f, g_u = [], []
    for r, seed in zip(case.curves, range(5, 55), strict=True):
        model, rec = fake.model(seed), case.curves[r]
        ratio_f = rec[1:, 1][model[1:, 1] > 0] / model[1:, 1][model[1:, 1] > 0]
        ratio_u = rec[1:, 0] / model[1:, 0]
        assert np.ptp(ratio_f) < 1e-12 and np.ptp(ratio_u) < 1e-12  # one gain per replicate
        g_f.append(ratio_f[0])
        g_u.append(ratio_u[0])
    # 50 replicates: the sample SD lies within [0.68, 1.38] sigma at 99.9 % (chi-square, 49 df)
    assert 0.68 * 0.02 < np.std(g_f, ddof=1) < 1.38 * 0.02
    assert 0.68 * 0.03 < np.std(g_u, ddof=1) < 1.38 * 0.03


def test_recorded_displacement_never_steps_back():
    noise = S.Noise(disp_noise=0.05)  # larger than the record spacing (0.015 mm)
    case = S.synth_case("none", replicates=3, seed=1, noise=noise, runner=FakeRunner())
    for c in case.curves.values():
        assert np.all(np.diff(c[:, 0]) >= 0) and c[0, 0] == 0.0


def test_bad_input_is_refused():
    fake = FakeRunner()
    with pytest.raises(ValueError, match="effect 'none' takes no magnitude"):
        S.synth_case("none", 0.2, runner=fake)
    with pytest.raises(ValueError, match="unknown"):
        S.synth_case("capillary", 0.2, runner=fake)
    with pytest.raises(ValueError, match="replicates"):
        S.synth_case("none", replicates=1, runner=fake)
    with pytest.raises(ValueError, match="compliance"):
        S.synth_case("compliance", 5.0, runner=fake)
    with pytest.raises(ValueError, match="Noise.force_noise"):
        S.Noise(force_noise=-0.1)


def test_files_round_trip(tmp_path):
    case = S.synth_case("weak_plane", 0.4, replicates=3, seed=7, runner=FakeRunner(),
                        settings={"position": 0.3})
    csv, lab = S.write_case(tmp_path / "case.csv", case)
    assert lab == tmp_path / "case.json"
    assert csv.read_text().splitlines()[0] == "displacement_mm,force_N,replicate"
    curves, label = S.read_case(csv)
    assert list(curves) == list(case.curves)
    assert all(np.array_equal(curves[k], case.curves[k]) for k in curves)  # repr: exact
    assert label == json.loads(json.dumps(case.label))
    assert label["effect_settings"]["position"] == 0.3
    lab.unlink()
    assert S.read_case(csv)[1] is None


def test_malformed_lab_files_name_the_line(tmp_path):
    p = tmp_path / "lab.csv"
    p.write_text("# rig 3\ndisplacement_mm,force_N,replicate\n0,0,A\n0.1,1.2,A\n0.2,x,A\n")
    with pytest.raises(ValueError, match="line 5: not a number"):
        S.read_lab_curves(p)
    p.write_text("displacement_mm,force_N,replicate\n0,0,A\n0.1,1.2\n")
    with pytest.raises(ValueError, match="line 3: 2 fields; expected 3"):
        S.read_lab_curves(p)
    p.write_text("displacement_mm,force_N\n0,0\n0.1,1.2\n0.2,1.0\n")
    with pytest.raises(ValueError, match="needs at least 2"):
        S.read_lab_curves(p)
    p.write_text("displacement_mm,force_N,replicate\n0,0,A\n0.2,1,A\n0.1,2,A\n0,0,B\n1,1,B\n")
    with pytest.raises(ValueError, match="replicate 'A': displacement decreases at its point 3"):
        S.read_lab_curves(p)
    with pytest.raises(FileNotFoundError):
        S.read_lab_curves(tmp_path / "missing.csv")


def test_command_writes_a_case(tmp_path, monkeypatch, capsys):
    fake = FakeRunner()
    monkeypatch.setattr(S, "default_runner", lambda: fake)
    out = tmp_path / "c.csv"
    rc = main(["synth", "--effect", "compliance", "--magnitude", "0.1", "--replicates", "3",
               "--seed", "4", "--NSL", "300", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    curves, label = S.read_case(out)
    assert len(curves) == 3 and label["effect"] == "compliance" and label["magnitude"] == 0.1
    assert fake.calls[0][0]["NSL"] == 300.0 and fake.calls[0][1] == "quick"
    assert main(["synth", "--effect", "capillary", "--out", str(out)]) == 2
    assert "error: --effect 'capillary' is unknown" in capsys.readouterr().err
    assert main(["synth", "--effect", "none", "--magnitude", "1", "--out", str(out)]) == 2
    assert "error: effect 'none' takes no magnitude" in capsys.readouterr().err


def test_command_passes_effect_settings(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(S, "default_runner", lambda: FakeRunner())
    out = tmp_path / "w.csv"
    assert main(["synth", "--effect", "weak_plane", "--magnitude", "0.3", "--replicates", "2",
                 "--setting", "position=0.3", "--out", str(out)]) == 0
    assert S.read_case(out)[1]["effect_settings"]["position"] == 0.3
    assert main(["synth", "--effect", "weak_plane", "--magnitude", "0.3", "--setting",
                 "depth=2", "--out", str(out)]) == 2
    assert "unknown setting(s) depth; allowed: position, angle_deg" in capsys.readouterr().err
    assert main(["synth", "--effect", "weak_plane", "--setting", "position", "--out",
                 str(out)]) == 2
    assert "need KEY=VALUE" in capsys.readouterr().err
