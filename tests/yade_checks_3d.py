"""YADE-side measurements of a 3D (sphere) RVE for tests/test_rve.py, run in a subprocess of Debian's Python.

Prints one JSON object of measured quantities; the test module asserts on them.
Usage: yade_checks_3d.py WORKDIR
"""
import json
import os
import sys

import numpy as np

from yade_rve import packing, homogenise
from yade_rve.exchange import VOIGT_PAIRS
from yade_rve.rve import RVE
from yade_rve.yade_env import O, utils


def tensor(v):
    """3x3 symmetric tensor of a 3D Voigt stress [xx, yy, zz, yz, xz, xy]."""
    t = np.empty((3, 3))
    for k, (i, j) in enumerate(VOIGT_PAIRS[3]):
        t[i, j] = t[j, i] = v[k]
    return t


def increment(de):
    """Symmetric 3x3 increment of a Voigt strain with engineering shears."""
    return tensor([*de[:3], *(np.asarray(de[3:]) / 2)])


def central_tangent(rve, eps):
    """Central-difference tangent (6x6) from the converged state, one column per Voigt strain component
    (engineering shears; increments +-eps; trials discarded): independent of Eq. 5 and of trial_tangent."""
    cols = []
    for k in range(6):
        de = np.zeros(6)
        de[k] = eps
        cols.append((rve.apply(increment(de))[0] - rve.apply(-increment(de))[0]) / (2 * eps))
    rve.revert()
    return np.column_stack(cols)


def main(work):
    r = {}
    a = os.path.join(work, "s.xml.bz2")
    s = packing.prepare(a, particles=150, pressure=1e5, seed=2, dim=3)
    r["prepared"] = s
    rve = RVE(a)
    r["dim"] = rve.dim
    O.stringToScene(rve.converged_state)
    r["eq4"] = homogenise.stress_eq4().tolist()
    r["getStress"] = np.array(utils.getStress()).tolist()
    r["stress_and_tangent"] = homogenise.stress_and_tangent()[0].tolist()

    dH = np.array([[4e-4, 2e-4, -1e-4], [-1e-4, 3e-4, 2e-4], [1e-4, -2e-4, -1e-3]])
    s1, t1, i1 = rve.apply(dH)
    s2, t2, i2 = rve.apply(dH)
    r["increment_error"] = i1["increment_error"]
    r["bit_identical"] = bool(np.array_equal(s1, s2) and np.array_equal(t1, t2))
    r["tangent_shape"] = list(np.shape(t1))
    r["tangent_symmetric"] = bool(np.array_equal(t1, t1.T))
    try:
        rve.apply(np.zeros((2, 2)))
        r["wrong_shape"] = ""
    except ValueError as e:
        r["wrong_shape"] = str(e)

    # a loaded, anisotropic state (szz about 3 x sxx): the rotation and tangent checks are made there
    loaded = RVE(a)
    loaded.apply(np.diag([4e-4, 4e-4, -1e-3]))
    loaded.commit()
    # a rigid rotation by 0.01 rad about an oblique axis, against as many DEM steps without deformation
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    th = 1e-2
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K
    sr, _, ir = loaded.apply(R - np.eye(3))
    s0, _, _ = loaded.apply(np.zeros((3, 3)), steps=int(ir["dem_steps"]) - 1)
    scale = np.abs(tensor(s0)).max()
    r["rotation_error"] = float(np.abs(R.T @ tensor(sr) @ R - tensor(s0)).max() / scale)
    r["rotation_change"] = float(np.abs(tensor(sr) - tensor(s0)).max() / scale)  # what a non-rotated stress misses
    r["rotation_increment_error"] = ir["increment_error"]

    # tangents at the loaded state: Eq. 5 against central differences (which cancel the state's own drift)
    s_conv, d_conv = loaded.converged_response()
    central = central_tangent(loaded, 1e-6)
    r["loaded_eq5"], r["loaded_central"] = d_conv.tolist(), central.tolist()
    trial = RVE(a, tangent="perturbation", perturbation=1e-6)
    de = np.array([2e-6, -3e-6, 1e-6, 1.5e-6, -1e-6, 2e-6])
    _, tt, _ = trial.apply(increment(de))
    r["trial_tangent"] = tt.tolist()
    r["prepared_central"] = central_tangent(RVE(a), 1e-6).tolist()

    rve = RVE(a)
    before = rve.converged_response()[0]
    rve.apply(dH)
    rve.revert()
    r["revert_keeps"] = bool(np.array_equal(rve.converged_response()[0], before))
    s1, _, _ = rve.apply(dH)
    r["micro"] = rve.commit()
    r["commit_moves"] = bool(np.allclose(rve.converged_response()[0], s1, rtol=1e-12, atol=0))
    rve.save(os.path.join(work, "committed.xml.bz2"))
    r["in_memory_next"] = rve.apply(dH)[0].tolist()
    print("RESULT " + json.dumps(r))


if __name__ == "__main__":
    main(sys.argv[1])
