"""YADE-side measurements for tests/test_rve.py, run in a subprocess of Debian's Python.

Prints one JSON object of measured quantities; the test module asserts on them.
Usage: yade_checks.py WORKDIR
"""
import json
import os
import sys

import numpy as np

from yade_rve import packing, homogenise
from yade_rve.rve import RVE
from yade_rve.yade_env import O, utils


def current_stress(rve):
    """Stress [sxx, syy, sxy] (Pa) of an RVE's converged state."""
    return rve.converged_response()[0]


def perturbation_tangent(rve, eps):
    """Central-difference tangent (3x3) from the converged state, columns for [exx, eyy, gamma = 2 exy]
    (increments +-eps of each; the trials are discarded): an independent check of the RVE's tangents."""
    cols = []
    for dh in (np.array([[eps, 0], [0, 0]]), np.array([[0, 0], [0, eps]]), np.array([[0, eps / 2], [eps / 2, 0]])):
        cols.append((rve.apply(dh)[0] - rve.apply(-dh)[0]) / (2 * eps))
    rve.revert()
    return np.column_stack(cols)


def main(work):
    r = {}
    a, b = os.path.join(work, "a.xml.bz2"), os.path.join(work, "b.xml.bz2")
    s = packing.prepare(a, particles=60, pressure=1e5, seed=3)
    r["prepared_stress"] = [s["stress_xx"], s["stress_yy"], s["stress_xy"]]
    r["prepared_json"] = json.load(open(a[:-8] + ".json"))
    packing.prepare(b, particles=60, pressure=1e5, seed=3)
    import bz2
    # the run speed (steps/s) is the only difference
    strip = lambda p: [l for l in bz2.open(p).read().splitlines() if b"<speed>" not in l]  # noqa: E731
    r["same_seed_same_file"] = strip(a) == strip(b)
    # the fast copy written by prepare gives the very bytes of the .xml.bz2; a stale one is not used
    from yade_rve import file_io, scene_strings as rve_module
    fast_a, fast_b = file_io.fast_copy_path(a), file_io.fast_copy_path(b)
    from_copy = rve_module.scene_string(a)
    os.rename(fast_a, fast_a + ".off")
    from_xml = rve_module.scene_string(a)
    r["fast_copy_same_bytes"] = from_copy == from_xml and len(from_xml) > 1000
    with open(fast_b, "rb") as f:
        b_header = f.readline()
    with open(fast_a, "wb") as f:  # b's header (another file's digest) over garbage
        f.write(b_header + b"garbage")
    r["stale_fast_copy_ignored"] = rve_module.scene_string(a) == from_xml and b_header.startswith(b"femxdem")
    os.replace(fast_a + ".off", fast_a)

    rve = RVE(a)
    O.stringToScene(rve.converged_state)
    r["eq4"] = homogenise.stress_eq4().tolist()
    r["getStress"] = np.array(utils.getStress()).tolist()
    r["stress_and_tangent"] = homogenise.stress_and_tangent()[0].tolist()

    dH = np.array([[4e-4, 2e-4], [-1e-4, -1e-3]])
    s1, t1, i1 = rve.apply(dH)
    s2, t2, i2 = rve.apply(dH)
    r["increment_error"] = i1["increment_error"]
    r["bit_identical"] = bool(np.array_equal(s1, s2) and np.array_equal(t1, t2))
    r["tangent"] = t1.tolist()

    th = 1e-2  # rigid rotation; compared with the same number of DEM steps without deformation
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    sr, _, ir = rve.apply(R - np.eye(2))
    s0, _, _ = rve.apply(np.zeros((2, 2)), steps=int(ir["dem_steps"]) - 1)
    m = lambda v: np.array([[v[0], v[2]], [v[2], v[1]]])  # noqa: E731
    r["rotation_error"] = float(np.abs(R.T @ m(sr) @ R - m(s0)).max() / np.abs(m(s0)).max())
    r["rotation_increment_error"] = ir["increment_error"]

    # small elastic increment: Eq. 5 tangent and perturbation tangent predict the stress change.
    # Eq. 5 is the affine stiffness of the packing (kt only where shear forces exist).
    big = os.path.join(work, "big.xml.bz2")
    packing.prepare(big, particles=400, pressure=1e5, seed=1)
    rve = RVE(big)
    de = np.array([2e-6, -3e-6, 1e-6])
    dh = np.array([[de[0], de[2] / 2], [de[2] / 2, de[1]]])
    O.stringToScene(rve.converged_state)
    s_conv, d_conv = homogenise.stress_and_tangent()
    sd, _, _ = rve.apply(dh)  # at the coupling's DEM rate (2 DEM steps for this increment)
    r["elastic_ds"] = (sd - s_conv).tolist()
    # over 200 DEM steps the discs relax non-affinely: softer than the affine Eq. 5 stiffness
    zero, _, _ = rve.apply(np.zeros((2, 2)), steps=200)
    r["relaxed_ds"] = (rve.apply(dh, steps=200)[0] - zero).tolist()
    r["elastic_pred"] = (d_conv @ de).tolist()
    r["perturbation_pred"] = (perturbation_tangent(rve, 1e-6) @ de).tolist()
    r["elastic_tangent"] = d_conv.tolist()
    # the shear convention [exx, eyy, gamma = 2 exy]: a nearly pure shear increment (gamma = 4e-6) against
    # the shear column of the Eq. 5 and perturbation tangents
    g = 4e-6
    shear = np.array([[1e-8, g / 2], [g / 2, -1e-8]])
    de_shear = np.array([1e-8, -1e-8, g])
    r["shear_ds"] = (rve.apply(shear)[0] - s_conv).tolist()
    r["shear_pred"] = (d_conv @ de_shear).tolist()
    r["shear_pert_pred"] = (perturbation_tangent(rve, 1e-6) @ de_shear).tolist()
    # a YADE build that integrated the cell's velocity gradient differently (here: a root off by 1e-6)
    from yade_rve import deformation
    true_root = deformation.matrix_root
    deformation.matrix_root = lambda m, n: true_root(m, n) + 1e-6 * (true_root(m, n) - np.eye(3))
    try:
        rve.apply(dh * 100)
        r["increment_error_raised"] = ""
    except deformation.IncrementError as e:
        r["increment_error_raised"] = str(e)
    finally:
        deformation.matrix_root = true_root
    # the coupling's perturbation-tangent option: finite differences at the trial, which it keeps
    trial = RVE(big, tangent="perturbation", perturbation=1e-6)
    st, tt, _ = trial.apply(dh)
    r["trial_tangent_pred"] = (tt @ de).tolist()
    trial.commit()
    r["trial_tangent_keeps_trial"] = bool(np.array_equal(st, sd) and np.array_equal(current_stress(trial), sd))

    # continued evaluations (RVE.apply continued): the tail of a trial along 0.97 dH re-run towards dH gives
    # the stress of the restart along dH; a trial that pauses instead (3 DEM steps at zero rate, as a
    # correction applied after the trial would) relaxes.  Five loading steps first, into the plastic range.
    bi = np.array([[3e-4, 0], [0, -1e-3]])
    loaded = RVE(big)
    for _ in range(5):
        loaded.apply(bi)
        loaded.commit()
    qp = lambda v: 2 * np.hypot((v[0] - v[1]) / 2, v[2]) / -(v[0] + v[1]) * 2  # noqa: E731
    restart = loaded.apply(bi)[0]
    deformation._deform(np.zeros((2, 2)), 2, loaded._body_states())
    paused = homogenise.stress_and_tangent()[0]
    loaded.revert()
    loaded.apply(0.97 * bi)
    cont, _, ci = loaded.apply(bi, continued=True)
    r["continued_qp_change"] = float(qp(cont) / qp(restart) - 1)
    r["paused_qp_change"] = float(qp(paused) / qp(restart) - 1)
    r["continued_increment_error"] = ci["increment_error"]
    loaded.revert()
    loaded.apply(bi)
    r["continued_same_increment_is_the_restart"] = bool(np.array_equal(loaded.apply(bi, continued=True)[0], restart))

    # a scene saved with a cell rate still pending (as the original authors' prepareRVE.py leaves it): the RVE
    # consumes it on loading, so that an increment is then applied exactly
    from yade_rve.yade_env import Matrix3
    O.load(a)
    O.cell.velGrad = Matrix3(1e-2, 0, 0, 0, -1e-2, 0, 0, 0, 0)
    O.step()
    O.cell.velGrad = Matrix3.Zero  # only the next rate: the current one stays pending
    pending = os.path.join(work, "pending.xml.bz2")
    O.save(pending)
    r["pending_rate_increment_error"] = RVE(pending).apply(dH)[2]["increment_error"]

    rve = RVE(a)
    s1, _, _ = rve.apply(dH)
    # commit/revert: a committed trial is the next start; revert leaves the converged state
    before = current_stress(rve)
    rve.apply(dH)
    rve.revert()
    r["revert_keeps"] = bool(np.array_equal(current_stress(rve), before))
    rve.apply(dH)
    micro = rve.commit()
    r["micro"] = micro
    # sliding share counted here from the contacts' forces and friction angle (numpy, not minieigen)
    real = [i for i in O.interactions if i.isReal]
    at_limit = [np.linalg.norm(np.array(i.phys.shearForce)) >= (1 - 1e-6) * np.tan(O.materials[0].frictionAngle)
                * np.linalg.norm(np.array(i.phys.normalForce)) for i in real]
    r["sliding_counted"] = float(np.mean(at_limit)) if real else 0.0
    r["commit_moves"] = bool(np.allclose(current_stress(rve), s1, rtol=1e-12, atol=0))
    # save to xml.bz2 and step in memory; the test steps the file in another process
    rve.save(os.path.join(work, "committed.xml.bz2"))
    r["in_memory_next"] = rve.apply(dH)[0].tolist()
    print("RESULT " + json.dumps(r))


if __name__ == "__main__":
    main(sys.argv[1])
