"""Checks of studies/packing_bias.py: the seed ranges and the group offsets by hand."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "studies" / "packing_bias.py"
spec = importlib.util.spec_from_file_location("packing_bias", SCRIPT)
pb = importlib.util.module_from_spec(spec)
spec.loader.exec_module(pb)


def test_seed_ranges():
    assert pb.seed_range("0-7") == list(range(8))
    assert pb.seed_range("3,5,9") == [3, 5, 9]
    with pytest.raises(ValueError, match="packings = 'a-b'"):
        pb.seed_range("a-b")


def test_group_offsets_by_hand():
    F = np.array([[1.0, 0.0], [3.0, 0.0], [2.0, 1.0], [2.0, -1.0]])
    res = pb.group_offsets(F, [True, True, False, False])
    sd = np.std(F, axis=0, ddof=1)
    assert res["offset_sd"] == pytest.approx(np.array([0.0, 0.0]) / sd)
    res = pb.group_offsets(F, [False, True, False, False])  # 3 against mean(1, 2, 2)
    assert res["offset_sd"][0] == pytest.approx((3.0 - 5.0 / 3.0) / sd[0])
    assert res["chance_sd"] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="rest of 1"):
        pb.group_offsets(F, [True, True, True, False])
