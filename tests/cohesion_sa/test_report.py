"""build_report writes one self-contained HTML page with every section it was given."""

import base64
import re
import warnings

import numpy as np

from cohesion_sa import designs
from cohesion_sa.analytic import Ishigami
from cohesion_sa.polynomials import fit_full_quadratic, fit_paper_polynomial
from cohesion_sa.report import build_report
from cohesion_sa.sensitivity import sobol_direct
from cohesion_sa.space import paper_space
from cohesion_sa.validation import scores


def test_report_is_self_contained_and_complete(tmp_path):
    model = Ishigami()
    d = designs.saltelli(model.space(), 64, seed=0)
    sob = sobol_direct(d, model(d.X), num_resamples=20)
    fac = designs.factorial(paper_space())
    Z = fac.X_design
    frame = {"F_max": 1 + Z[:, 1] + 0.01 * Z[:, 2],
             "stiffness": 2 + 0.1 * Z[:, 0] + 0.001 * Z[:, 4]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        paper = {r: fit_paper_polynomial(fac, y, r) for r, y in frame.items()}
        quad = {r: fit_full_quadratic(fac, y, r) for r, y in frame.items()}
    y = np.linspace(0, 1, 20)
    val = scores(y, y + 0.01, y - 0.1, y + 0.1, response="F_max")
    import pandas as pd

    path = build_report(tmp_path / "r.html", title="T", sobol=[sob],
                        comparisons={"x": sob.to_frame()}, paper_fits=paper,
                        quadratic_fits=quad, validation=[val],
                        main_effects=(fac, pd.DataFrame(frame), ["F_max", "stiffness"]),
                        notes=["analytic"])
    page = path.read_text()
    for heading in ("Sobol' indices", "paper's polynomial forms", "ANOVA effects",
                    "Agreement with the paper", "held-out runs", "Main effects"):
        assert heading in page, heading
    assert "0.93" in page and "AGREES" in page
    images = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    assert len(images) == 4  # Sobol, ANOVA, parity, main effects
    for b64 in images:
        assert base64.b64decode(b64)[:4] == b"\x89PNG"
    assert "http://" not in page and "https://" not in page  # nothing fetched from outside
    (tmp_path / "r.png").write_bytes(base64.b64decode(images[3]))
