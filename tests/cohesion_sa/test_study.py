"""Study files: the shipped examples load; malformed files and out-of-bounds values are refused."""

import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cohesion_sa.study import StudyError, load_study

STUDIES = Path(__file__).parents[2] / "studies"

SMALL = """
name = "small"
[model]
name = "ishigami"
[space]
preset = "model"
[design]
scheme = "lhs"
size = 6
seed = 3
[run]
backend = "serial"
[store]
path = "store"
"""


def _write(tmp_path, text, name="study.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_shipped_ishigami_study_loads():
    s = load_study(STUDIES / "ishigami.toml")
    assert s.name == "ishigami" and s.model.name == "ishigami"
    assert s.space.names == ("x1", "x2", "x3")
    assert s.design.scheme == "saltelli" and len(s.design) == 256 * 5
    s.design.require("saltelli", calc_second_order=False)
    assert s.store_path == (STUDIES / "../runs/ishigami").resolve()
    assert s.analyses["sobol"]["responses"] == ["y"]


def test_paper_factorial_with_an_extra_parameter_and_fixed_values(tmp_path):
    p = _write(tmp_path, """
        [model]                         # stands in for the DEM: needs x1..x3, ignores the rest
        name = "delayed"
        config = { seconds = 0.0 }
        [space]
        preset = "paper"
        only = ["YM", "NS", "NSL"]
        fixed = { TS = 1e9, TSL = 500.0, x1 = 0.1, x2 = 0.2, x3 = 0.3 }
        [space.parameters.NSL]          # replaces the preset's NSL (narrower, two levels)
        low = 100.0
        high = 500.0
        unit = "kPa"
        levels = [100.0, 500.0]
        [space.parameters.f_ac]
        low = 0.01
        high = 0.1
        levels = [0.05]
        [design]
        scheme = "factorial"
        [store]
        path = "sub/runs"
        """)
    s = load_study(p)
    assert s.space.names == ("YM", "NS", "NSL", "f_ac")
    assert s.space.fixed == {"TS": 1e9, "TSL": 500.0, "x1": 0.1, "x2": 0.2, "x3": 0.3}
    assert len(s.design) == 3 * 3 * 2 * 1
    assert s.store_path == tmp_path / "sub" / "runs"
    assert s.design.points()[0] == {"YM": 20.0, "NS": 1e8, "NSL": 100.0, "f_ac": 0.05,
                                    "TS": 1e9, "TSL": 500.0, "x1": 0.1, "x2": 0.2, "x3": 0.3}


def test_execute_and_status(tmp_path):
    s = load_study(_write(tmp_path, SMALL))
    assert s.status() == {"study": "small", "store": str(tmp_path / "store"), "total": 6,
                          "done": 0, "failed": 0, "missing": 6}
    assert not s.store_path.exists()  # asking for the status creates nothing
    partial = s.results()
    assert list(partial.status) == ["missing"] * 6 and partial.y.isna().all()
    frame = s.execute(progress=False)
    pd.testing.assert_frame_equal(s.results().drop(columns="cached"),
                                  frame.drop(columns="cached"))
    assert (frame.status == "ok").all() and len(frame) == 6
    np.testing.assert_array_equal(frame.y, s.model(frame[["x1", "x2", "x3"]].to_numpy()))
    back = pd.read_parquet(s.results_path)
    pd.testing.assert_frame_equal(back, frame, check_dtype=False)
    assert s.status()["done"] == 6
    # a second study over the same store and points (here: with 2 replicates) reuses runs
    two = _write(tmp_path, SMALL.replace('backend = "serial"',
                                         'backend = "serial"\nreplicates = 2'), "two.toml")
    s2 = load_study(two)
    assert s2.status() == {"study": "small", "store": str(tmp_path / "store"), "total": 12,
                           "done": 6, "failed": 0, "missing": 6}


# Each case: a replacement applied to SMALL (or a whole file) and the words the error must contain.
BAD = [
    ("[design", "[[design", "invalid TOML"),
    ('name = "small"', 'name = "small"\ncolour = "red"', "unknown key(s) 'colour'"),
    ('name = "ishigami"', 'name = "nonesuch"', "[model] model name 'nonesuch' is not registered"),
    ('name = "ishigami"', 'name = "ishigami"\nconfig = { c = 1 }',
     "[model] model 'ishigami': unknown configuration key(s) c; accepted: a, b"),
    ('preset = "model"', 'preset = "papr"', "[space] preset = 'papr': allowed: paper, model"),
    ('scheme = "lhs"', 'scheme = "latin"', "[design] scheme = 'latin': allowed: factorial"),
    ("size = 6", "size = -6", "[design] size = -6: must be >= 1"),
    ("size = 6", 'size = "6"', "[design] size = '6': must be an integer"),
    ("size = 6", "", "[design] missing key 'size'"),
    ('scheme = "lhs"\nsize = 6\nseed = 3', 'scheme = "factorial"\nsize = 6',
     "a 'factorial' design takes no size"),
    ("seed = 3", "seed = 3\noptions = { calc_second_order = true }",
     "[design.options] unknown key(s) 'calc_second_order'"),
    ('backend = "serial"', 'backend = "gpu"', "[run] backend = 'gpu': allowed: serial"),
    ('backend = "serial"', "workers = 0", "[run] workers = 0: must be >= 1"),
    ('backend = "serial"', 'address = "tcp://h:1"', "[run] address = 'tcp://h:1': needs backend"),
    ('path = "store"', "", "[store] missing key 'path'"),
    ('[store]\npath = "store"', "", "missing table [store]"),
    ('preset = "model"', 'preset = "model"\nfixed = { x1 = 0.5 }',
     "[space] parameters both varied and fixed: x1"),
    ('preset = "model"', 'preset = "paper"', "model 'ishigami' needs parameter(s) x1, x2, x3"),
]


@pytest.mark.parametrize("old, new, words", BAD)
def test_malformed_study_files_name_file_key_and_value(tmp_path, old, new, words):
    assert old in SMALL
    p = _write(tmp_path, SMALL.replace(old, new))
    with pytest.raises(StudyError) as err:
        load_study(p)
    msg = str(err.value)
    assert msg.startswith(f"{p}: "), msg
    assert words in msg, msg


OUT_OF_BOUNDS = [
    ('scheme = "lhs"\nsize = 6\nseed = 3', 'scheme = "given"\npoints = [[0.0, 0.0, 4.0]]',
     ("[design] row 0: parameter x3 = 4.0", "is outside its bounds [-3.14159, 3.14159]")),
    ('scheme = "lhs"\nsize = 6\nseed = 3', 'scheme = "given"\npoints = [[0.0, 0.0]]',
     "points[0] = [0.0, 0.0]: need 3 numbers (x1, x2, x3)"),
    ('preset = "model"', 'preset = "model"\n[space.parameters.x1]\nlow = 1.0\nhigh = -1.0',
     "[space.parameters.x1] parameter x1: bounds low=1.0, high=-1.0; need finite low < high"),
    ('preset = "model"',
     'preset = "model"\n[space.parameters.x1]\nlow = 0.0\nhigh = 1.0\nlevels = [0.5, 2.0]',
     "[space.parameters.x1] parameter x1: level 2.0 outside bounds [0.0, 1.0]"),
    ('preset = "model"',
     'preset = "model"\n[space.parameters.x1]\nlow = -1.0\nhigh = 1.0\nscale = "log10"',
     "[space.parameters.x1] parameter x1: low=-1.0 with scale='log10'; need low > 0"),
    ('preset = "model"', 'preset = "model"\n[space.parameters.x1]\nlow = 0.0\nhigh = inf',
     "[space.parameters.x1] high = inf: must be a finite number"),
    ("seed = 3", "seed = -3", "[design] seed = -3: must be >= 0"),
]


@pytest.mark.parametrize("old, new, words", OUT_OF_BOUNDS)
def test_out_of_bounds_values_are_refused_clearly(tmp_path, old, new, words):
    assert old in SMALL
    p = _write(tmp_path, SMALL.replace(old, new))
    with pytest.raises(StudyError) as err:
        load_study(p)
    msg = str(err.value)
    assert msg.startswith(f"{p}: "), msg
    for w in (words,) if isinstance(words, str) else words:
        assert w in msg, msg


def test_shipped_dem_studies_load():
    from cohesion_sa.models import model_factory

    try:
        model_factory("dem_tensile")
    except ValueError as err:
        pytest.skip(f"DEM model not importable: {err}")
    quick = load_study(STUDIES / "quick.toml")
    assert quick.space.names == ("YM", "NS", "NSL", "TS", "TSL") and len(quick.design) == 8
    paper = load_study(STUDIES / "paper_factorial.toml")
    assert paper.design.scheme == "factorial" and len(paper.design) == 243
    assert paper.run.seeds == (0,)


def test_missing_file():
    with pytest.raises(FileNotFoundError, match="nowhere.toml"):
        load_study("nowhere.toml")
