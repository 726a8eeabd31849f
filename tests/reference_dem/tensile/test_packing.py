"""Loose packings (RSA), carving and the packing cache, checked against brute-force oracles."""

import dataclasses

import numpy as np
import pytest

from reference_dem.tensile.config import CONFIGS, Geometry
from reference_dem.tensile.packing import (
    PackingCache,
    carve,
    loose_packing,
    packing_key,
    read_packing_file,
)

QUICK = CONFIGS["quick"]


def test_loose_packing_is_valid_and_deterministic():
    pos, rad, box = loose_packing(QUICK, seed=3)
    assert len(rad) == QUICK.expected_particles()
    s = QUICK.sizes
    assert rad.min() >= s.r_min * 1e-3 and rad.max() <= s.r_max * 1e-3
    # inside the mould: every sphere clear of all six walls
    assert np.all(pos - rad[:, None] >= box[:, 0] - 1e-15)
    assert np.all(pos + rad[:, None] <= box[:, 1] + 1e-15)
    # brute-force O(N^2) oracle: no two spheres overlap
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    np.fill_diagonal(d, np.inf)
    assert np.all(d >= rad[:, None] + rad[None, :] - 1e-15)
    assert np.all(np.diff(pos[:, 0]) >= 0)  # sorted along the bar
    pos2, rad2, _ = loose_packing(QUICK, seed=3)
    np.testing.assert_array_equal(pos, pos2)
    np.testing.assert_array_equal(rad, rad2)
    pos3, _, _ = loose_packing(QUICK, seed=4)
    assert not np.array_equal(pos, pos3)


def test_carve_waist_and_notch_against_the_profile():
    g = Geometry(length=50, width=20, height=20, shape="waisted", waist=0.5, waist_length=0.6)
    L = 0.05
    pts = np.array([
        [0.025, 0.0049, 0], [0.025, 0.0051, 0],   # centre: half-width 5 mm
        [0.002, 0.0099, 0],                       # near the grip: full 10 mm half-width
        [0.0099, 0.0099, 0],                      # just outside the 30 mm varying span
    ])
    assert carve(pts, g, L).tolist() == [True, False, True, True]
    n = dataclasses.replace(g, shape="notched", notch_depth=0.2)  # 4 mm deep V at 25 mm
    pts = np.array([[0.025, 0.0059, 0], [0.025, -0.0061, 0],
                    [0.027, 0.0079, 0], [0.027, 0.0081, 0]])
    assert carve(pts, n, L).tolist() == [True, False, True, False]
    # a prism keeps everything
    assert carve(pts, dataclasses.replace(g, shape="prism"), L).all()


def test_cache_writes_once_and_reads_back(tmp_path):
    cache = PackingCache(tmp_path)
    calls = []

    def make(config, seed):
        calls.append(seed)
        pos, rad, box = loose_packing(config, seed)
        return pos, rad, box, {"note": "loose"}

    pk, cached = cache.get(QUICK, 1, make)
    assert not cached and calls == [1]
    pk2, cached2 = cache.get(QUICK, 1, make)
    assert cached2 and calls == [1]
    np.testing.assert_array_equal(pk.positions, pk2.positions)
    assert pk2.meta["key"] == packing_key(QUICK, 1) and pk2.meta["note"] == "loose"
    # file is small: ~45 bytes a sphere
    assert cache.path(QUICK, 1).stat().st_size < 60 * len(pk.radii) + 1000
    # 7 significant digits: positions within 5e-8 relative of the generated ones
    pos, _, _ = loose_packing(QUICK, 1)
    np.testing.assert_allclose(pk.positions, pos, rtol=6e-7, atol=1e-12)
    # the key separates prestress and seed
    other = QUICK.replace(preparation__prestress=40.0)
    assert cache.path(other, 1) != cache.path(QUICK, 1) != cache.path(QUICK, 2)
    assert read_packing_file(cache.path(QUICK, 1)).box.shape == (3, 2)


def test_bad_seed_and_bad_file(tmp_path):
    with pytest.raises(ValueError, match="seed = -1"):
        loose_packing(QUICK, -1)
    p = tmp_path / "bad.txt"
    p.write_text('# {"box_m": [[0,1],[0,1],[0,1]]}\n1 2 3\n')
    with pytest.raises(ValueError, match="line 2: 3 columns"):
        read_packing_file(p)
