"""Gap location on hand-made curves whose differences are known by construction."""

import numpy as np
import pytest

from cohesion_sa.gap import Band, locate_gap, region_masks, resample


def tensile_curve(k=10.0, f_peak=15.0, soft=0.3, tail=0.0, u_end=3.0, n=300):
    """Linear rise with slope k (N/mm) to f_peak, linear drop over `soft` mm to `tail` N."""
    u = np.linspace(0, u_end, n)
    u_p = f_peak / k
    f = np.where(u <= u_p, k * u, np.maximum(f_peak - (f_peak - tail) * (u - u_p) / soft, tail))
    return np.column_stack([u, f])


def replicate_band(rng, k_rep=6, **kw):
    curves = {}
    for i in range(k_rep):
        # 5 % scatter in peak force and stiffness between replicates
        curves[f"r{i}"] = tensile_curve(k=10 * (1 + 0.05 * rng.standard_normal()),
                                        f_peak=15 * (1 + 0.05 * rng.standard_normal()), **kw)
    return Band.from_curves(curves)


def test_resample_zero_after_rupture_and_nan_when_unbroken():
    grid = np.linspace(0, 4, 41)
    broken = tensile_curve(u_end=3.0)
    f = resample(broken, grid)
    assert np.all(f[grid > 3.0] == 0.0)
    unbroken = tensile_curve(u_end=1.0)  # ends on the rising branch
    f = resample(unbroken, grid)
    assert np.all(np.isnan(f[grid > 1.0]))
    np.testing.assert_allclose(f[grid <= 1.0], 10 * grid[grid <= 1.0])


def test_regions_partition_the_grid_in_order():
    band = replicate_band(np.random.default_rng(0))
    masks = region_masks(band)
    total = sum(m.astype(int) for m in masks.values())
    assert np.all(total == 1)
    first = [np.argmax(m) for m in masks.values()]
    assert first == sorted(first)
    # The peak region holds the mean curve's maximum.
    assert masks["peak"][np.argmax(band.mean)]


def test_a_model_like_one_more_replicate_has_no_gap():
    rng = np.random.default_rng(1)
    band = replicate_band(rng)
    gap = locate_gap(tensile_curve(), band)
    assert not gap.significant, gap.to_dict()


@pytest.mark.parametrize(
    "model_kw, expected, clean",
    [
        # 27 % too weak: it breaks at 1.1 mm, inside the lab's peak plateau (1.2-1.5 mm).
        (dict(f_peak=11.0), "peak", ("pre_peak",)),
        # residual cohesion after rupture: 20 % of the peak carried on in the tail.
        (dict(tail=3.0), "tail", ("pre_peak", "peak")),
        # 40 % too soft on loading.
        (dict(k=6.0, f_peak=15.0), "pre_peak", ()),
        # 47 % too strong at the same stiffness: it still holds where the lab has broken.
        (dict(f_peak=22.0), "tail", ("pre_peak", "peak")),
    ],
)
def test_gap_is_found_in_the_region_where_it_was_put(model_kw, expected, clean):
    """Regions are cut on the lab curve: a gap shows where the lab curve and the model part."""
    band = replicate_band(np.random.default_rng(2))
    gap = locate_gap(tensile_curve(**model_kw), band)
    assert expected in gap.significant_regions, gap.to_dict()
    for region in clean:
        assert not gap.regions[region].significant, (region, gap.to_dict())


def test_relative_rms_shrinks_when_the_model_moves_toward_the_band():
    band = replicate_band(np.random.default_rng(3))
    far = locate_gap(tensile_curve(f_peak=22.0), band).relative_rms
    near = locate_gap(tensile_curve(f_peak=16.0), band).relative_rms
    same = locate_gap(tensile_curve(), band).relative_rms
    assert far > near > same


def test_bad_curves_are_refused_with_their_name():
    with pytest.raises(ValueError, match="at least 2 replicate"):
        Band.from_curves({"a": tensile_curve()})
    bad = tensile_curve()
    bad[5, 1] = np.nan
    with pytest.raises(ValueError, match="curve 'b' point 5 is not finite"):
        Band.from_curves({"a": tensile_curve(), "b": bad})
