"""Configuration validation: every bad value is refused with its name, value and the rule."""

import pytest

from reference_dem.tensile.config import CONFIGS, Geometry, Preparation, Pull, Sizes, get_config


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Geometry(length=-5), r"Geometry.length = -5; allowed: a finite number > 0"),
        (lambda: Geometry(shape="dogbone"), r"Geometry.shape = 'dogbone'; allowed: prism"),
        (lambda: Geometry(waist=1.2), r"Geometry.waist = 1.2"),
        (lambda: Geometry(notch_depth=0.6), r"Geometry.notch_depth = 0.6"),
        (lambda: Geometry(length=20, width=20), r"too short for a waisted bar"),
        (lambda: Sizes(spread=1.0), r"Sizes.spread = 1.0"),
        (lambda: Sizes(mean_radius=0), r"Sizes.mean_radius = 0"),
        (lambda: Preparation(f_ac=0), r"Preparation.f_ac = 0"),
        (lambda: Preparation(prestress=float("nan")), r"Preparation.prestress = nan"),
        (lambda: Preparation(generation_fraction=0.5), r"generation_fraction = 0.5"),
        (lambda: Pull(points=5), r"Pull.points = 5"),
        (lambda: Pull(max_strain=0.5), r"Pull.max_strain = 0.5"),
        (lambda: CONFIGS["quick"].replace(sizes__mean_radius=4.0), r"too thin for particles"),
        (lambda: get_config("huge"), r"config = 'huge'; allowed: quick, standard, fine"),
        (lambda: CONFIGS["quick"].replace(nosuch__x=1), r"no section 'nosuch'"),
    ],
)
def test_bad_configuration(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_presets_form_a_resolution_series():
    q, s, f = (CONFIGS[k] for k in ("quick", "standard", "fine"))
    assert q.geometry == s.geometry == f.geometry
    assert q.sizes.mean_radius > s.sizes.mean_radius > f.sizes.mean_radius
    assert 350 <= q.expected_particles() <= 650  # "about 500"
    assert s.expected_particles() >= 2000
    assert get_config(s) is s
    assert s.replace(pull__transits=20.0).pull.transits == 20.0
