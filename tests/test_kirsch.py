"""Kirsch's plate with a circular hole (tests/kirsch_check.py): an inhomogeneous elastic closed form, the stress
concentration 3S at the hole's edge, on a gmsh mesh, serial and on 2 MPI ranks."""
import json

import numpy as np

from conftest import ROOT, run_py

TOL = 1e-2  # largest stress error, in units of the peak 3S


def kirsch(mpi=0):
    out = run_py(ROOT / "tests" / "kirsch_check.py", mpi=mpi, timeout=300)
    return json.loads([l for l in out.splitlines() if l.startswith("RESULT ")][-1][7:])


def test_plate_with_a_hole_matches_kirsch_on_1_and_2_ranks():
    """Six-node triangles graded to a/20 at the hole, Kirsch's displacement on the outer edges, S/E = 1e-5:
    Kirsch's stresses at the Gauss points near the hole and along the y axis, everywhere (max and rms), and
    on the hole's edge from the displacement, with 3S at 90 deg; the reaction on x = 0 (the integral of
    sigma_xx(0, y)) and the displacements.  On 2 ranks: the same Gauss points (original cell, point) and the
    serial stresses to 1e-8 of 3S."""
    serial, ranks2 = kirsch(), kirsch(mpi=2)
    for r in (serial, ranks2):
        assert r["residual"] < 1e-10 and r["closed_form_consistency"] < 1e-6
        assert r["edge_points"] == 91 and r["ring_points"] > 40 and r["axis_points"] > 20
        e = r["errors"]
        for k in ("hoop", "edge", "axis", "field"):
            assert e[k] < TOL, (k, e)
        assert e["field_rms"] < 0.2 * TOL, e
        assert abs(r["edge_peak"]["measured"] / r["edge_peak"]["exact"] - 1) < TOL, r["edge_peak"]
        assert abs(r["left_force"]["measured"] / r["left_force"]["exact"] - 1) < 1e-4, r["left_force"]
        assert r["disp_err"] < 1e-3
        # the measures tell a 10 % stress error apart: each lands near 0.1 (checked as well: the load x 1.1,
        # and a mesh of a/7 at the hole, fail here)
        for k in ("hoop", "edge", "axis", "field"):
            assert r["ten_percent"][k] > 5 * TOL, (k, r["ten_percent"])

    assert serial["ranks"] == 1 and ranks2["ranks"] == 2
    a, b = np.array(serial["stresses"]), np.array(ranks2["stresses"])
    assert a.shape == b.shape and np.array_equal(a[:, :2], b[:, :2])
    scale = 3 * serial["S"]
    assert np.abs(a[:, 2:] - b[:, 2:]).max() < 1e-8 * scale
    assert np.abs(np.array(serial["edge"]) - np.array(ranks2["edge"])).max() < 1e-8 * scale
