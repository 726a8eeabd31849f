"""Pictures and VTK files from a hand-made frame (a bonded cubic lattice broken at mid-length)."""

import re

import matplotlib.image as mpimg
import numpy as np

from reference_dem.tensile.frames import Frame
from reference_dem.tensile.pictures import plot_curve, plot_sample
from reference_dem.tensile.vtk import write_frame_vtk


def lattice_frame(broken_at=None):
    r = 1e-3
    g = np.stack(np.meshgrid(np.arange(10), np.arange(4), np.arange(3), indexing="ij"), -1)
    pos = (g.reshape(-1, 3) * 2 * r + r).astype(float)
    n = len(pos)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    i, j = np.nonzero(np.triu(np.isclose(d, 2 * r), 1))
    # grip bonds: the first and last layer to the planes x = 0 and x = 20 mm
    gi = np.concatenate([np.flatnonzero(pos[:, 0] < 2 * r), np.flatnonzero(pos[:, 0] > 18 * r)])
    gw = (pos[gi, 0] > 10 * r).astype(int)
    bi = np.concatenate([i, gi])
    bj = np.concatenate([j, -np.ones_like(gi)])
    bw = np.concatenate([-np.ones_like(i), gw])
    nb = len(bi)
    intact = np.ones(nb, bool)
    mode = np.zeros(nb, int)
    bp = np.full((nb, 3), np.nan)
    if broken_at is not None:
        cross = (bj >= 0) & ((pos[bi, 0] - broken_at) * (pos[np.maximum(bj, 0), 0] - broken_at) < 0)
        intact[cross] = False
        mode[cross] = 1 + (np.arange(nb)[cross] % 2)
        bp[cross] = 0.5 * (pos[bi[cross]] + pos[bj[cross]])
    force = np.where(intact, np.linspace(-0.2, 0.5, nb), 0.0)
    return Frame(pos, np.full(n, r), bi, bj, bw, intact, mode, force, bp,
                 np.array([0.0, 20 * r]), label="hand-made")


def test_bond_segments_end_on_the_grip_planes():
    fr = lattice_frame()
    seg = fr.bond_segments()
    grip = fr.bond_j < 0
    assert set(np.round(seg[grip, 1, 0], 12)) == {0.0, 0.02}
    np.testing.assert_allclose(np.linalg.norm(seg[~grip, 1] - seg[~grip, 0], axis=1), 2e-3)


def test_sample_and_curve_pngs(tmp_path):
    p = plot_sample([lattice_frame(), lattice_frame(broken_at=0.0105)], tmp_path / "s.png",
                    title="lattice")
    img = mpimg.imread(p)
    assert img.shape[0] > 400 and img.shape[1] > 600
    u = np.linspace(0, 2, 201)
    c = np.column_stack([u, np.where(u <= 1, 10 * u, np.maximum(0, 10 - 80 * (u - 1)))])
    img = mpimg.imread(plot_curve(c, tmp_path / "c.png"))
    assert img.std() > 0.05  # something was drawn


def _header(path):
    text = path.read_bytes().split(b"<AppendedData")[0].decode()
    pts = [int(v) for v in re.findall(r'NumberOfPoints="(\d+)"', text)]
    cells = [int(v) for v in re.findall(r'NumberOfCells="(\d+)"', text)]
    names = set(re.findall(r'Name="(\w+)"', text))
    return pts[0], cells[0], names


def test_vtk_files_hold_every_particle_and_bond(tmp_path):
    fr = lattice_frame(broken_at=0.0105)
    files = write_frame_vtk(tmp_path, fr, "after")
    assert [f.name for f in files] == ["after_particles.vtu", "after_bonds.vtu", "after_breaks.vtu"]
    n, _, names = _header(files[0])
    assert n == len(fr.radii) and "radius" in names
    n, cells, names = _header(files[1])
    assert cells == len(fr.bond_i) and n == 2 * len(fr.bond_i)
    assert {"normal_force", "intact", "mode", "grip"} <= names
    n, _, _ = _header(files[2])
    assert n == int((~fr.intact).sum()) == 4 * 3  # one plane of a 4 x 3 section
