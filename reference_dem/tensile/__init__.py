"""The soil tensile test on the reference DEM.

Modules (one concept each):

* :mod:`.responses` -- F_max, energy and stiffness from any force--displacement curve;
* :mod:`.curves` -- curve CSV files (displacement mm, force N[, replicate]);
* :mod:`.config` -- the test configuration (geometry, size distribution, preparation, pull);
* :mod:`.packing` -- polydisperse sphere generation in the mould, carving, the packing cache;
* :mod:`.pictures`, :mod:`.vtk` -- PNG pictures and ParaView files.

The engine-dependent parts (:mod:`.preparation`, :mod:`.test`) are imported lazily so that the
curve tools work without compiling the DEM.
"""

from .curves import read_curves, write_curves
from .responses import FAILURE_FRACTION, STIFFNESS_WINDOW, CurveResponses, curve_responses

__all__ = [
    "FAILURE_FRACTION",
    "STIFFNESS_WINDOW",
    "CurveResponses",
    "curve_responses",
    "read_curves",
    "write_curves",
]
