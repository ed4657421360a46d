"""Preparation of a periodic packing (the RVE's initial state): 2D discs or 3D spheres.

The material parameters and contact laws are those of :mod:`yade_rve.materials`.  Recipe, with Guo &
Zhao's default material: discs of radii 3 to 7 mm (mean 5 mm, relative
fuzz 0.4) in a periodic cell 0.1 m thick (2D; in 3D spheres of the same radii in
a periodic cube, the same contact law and parameters), linear contact law with Coulomb
friction (kn = 2 E r1 r2 / (r1 + r2) with E = 6e8 Pa, ks/kn = 0.8), density
2650 kg/m^3, local damping 0.1, isotropic compression to the target pressure
(frictionless for a dense packing, frictional for a loose one), then the
friction angle set to 0.5 rad.  Units SI; stress tension positive.
"""
import json
import math
import time

import numpy as np

from .yade_env import (O, utils, Matrix3, Vector3, Bo1_Sphere_Aabb, FrictMat,
                       ForceResetter, InsertionSortCollider, InteractionLoop,
                       Ig2_Sphere_Sphere_ScGeom, Ip2_FrictMat_FrictMat_FrictPhys,
                       Law2_ScGeom_FrictPhys_CundallStrack, NewtonIntegrator,
                       PeriTriaxController)
from yade.wrapper import (CohFrictMat, Ig2_Sphere_Sphere_ScGeom6D, Ip2_CohFrictMat_CohFrictMat_CohFrictPhys,
                          Law2_ScGeom6D_CohFrictPhys_CohesionMoment)
from . import homogenise, materials
from yade import pack  # after yade_env (YADE's path)
from .file_io import atomic_path

THICKNESS = 0.1  # m, out-of-plane size of the cell and of every disc


def contact_engines(material=None):
    """The engines a prepared RVE needs while it is deformed (no controller), for the contact law of
    ``material`` (see yade_rve.materials; default: linear)."""
    p = materials.complete(material)
    if p["contact_law"] == "linear":
        interactions = InteractionLoop([Ig2_Sphere_Sphere_ScGeom()], [Ip2_FrictMat_FrictMat_FrictPhys()],
                                       [Law2_ScGeom_FrictPhys_CundallStrack()])
    else:
        interactions = InteractionLoop(
            [Ig2_Sphere_Sphere_ScGeom6D()],
            [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys(setCohesionNow=False, setCohesionOnNewContacts=False,
                                                       label="cohesion_ip2")],
            [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(useIncrementalForm=True, always_use_moment_law=False)])
    return [ForceResetter(), InsertionSortCollider([Bo1_Sphere_Aabb()]), interactions,
            NewtonIntegrator(damping=p["damping"], label="newton")]


def particle_material(p, friction):
    """The YADE material of the parameter set ``p`` (complete), with the friction angle ``friction`` (rad)."""
    common = dict(young=p["young"], poisson=p["ks_kn"], density=p["density"], frictionAngle=friction)
    if p["contact_law"] == "linear":
        return FrictMat(**common)
    return CohFrictMat(isCohesive=p["normal_cohesion"] > 0 or p["shear_cohesion"] > 0,
                       momentRotationLaw=p["rolling_stiffness"] > 0, alphaKr=p["rolling_stiffness"],
                       etaRoll=p["rolling_friction"] if p["rolling_friction"] > 0 else -1.0, alphaKtw=0.0,
                       normalCohesion=p["normal_cohesion"], shearCohesion=p["shear_cohesion"], **common)


# The controller's done hook ends the run after the step it fires in, as O.run's own step count does: the
# worker thread stops once the step is complete.  O.pause() from the hook would stop the loop at once, so
# O.run(..., True) could return while the worker still finished that step, racing the next engine change or
# run: a possible cause of the one CI run in which two same-seed packings differed from the 8th digit on
# (not reproduced: 60 same-seed packings under five-fold CPU load were identical, before and after).  The
# packings are those O.pause() gave; only the saved scene's stopAtIter differs (-1 against the last run's end:
# unused, the RVEs are stepped by O.step).
STOP_AFTER_THIS_STEP = "O.stopAtIter = O.iter + 1"


def _cell_size(n, r_mean, fuzz, fraction=0.5, dim=2):
    """Side (m) of a square (2D) or cubic (3D) cell holding n discs or spheres at the given area or volume
    fraction (radii uniform between r_mean (1 -+ fuzz))."""
    r0, r1 = r_mean * (1 - fuzz), r_mean * (1 + fuzz)
    if dim == 3:
        mean_r3 = (r1 ** 4 - r0 ** 4) / (4 * (r1 - r0)) if fuzz else r_mean ** 3
        return (n * 4 / 3 * math.pi * mean_r3 / fraction) ** (1 / 3)
    mean_r2 = (r1 ** 3 - r0 ** 3) / (3 * (r1 - r0)) if fuzz else r_mean ** 2
    return math.sqrt(n * math.pi * mean_r2 / fraction)


def build_packing(particles, pressure, seed, loose, max_steps=400000, dim=2, material=None):
    """Build and compact the packing (``dim`` 2: discs, 3: spheres) of ``material`` (yade_rve.materials;
    default Guo & Zhao's) in the current YADE scene; return its summary dict."""
    p = dict(materials.complete(material), particles=particles, pressure=pressure, seed=seed, loose=loose, dim=dim)
    O.reset()
    O.periodic = True
    size = _cell_size(particles, p["r_mean"], p["r_fuzz"], fraction=0.5 if dim == 2 else 0.25, dim=dim)
    mat = particle_material(p, p["friction"] if loose else 0.0)
    O.materials.append(mat)
    sp = pack.SpherePack()
    # in 2D a flat box (z fixed at mid-thickness) makes makeCloud generate discs
    z0, z1 = (THICKNESS / 2, THICKNESS / 2) if dim == 2 else (0, size)
    n = sp.makeCloud(minCorner=Vector3(0, 0, z0), maxCorner=Vector3(size, size, z1), rMean=p["r_mean"],
                     rRelFuzz=p["r_fuzz"], num=particles, periodic=True, seed=seed)
    if n != particles:
        raise RuntimeError(f"makeCloud placed {n} of {particles} {'discs' if dim == 2 else 'spheres'}")
    O.cell.hSize = Matrix3(size, 0, 0, 0, size, 0, 0, 0, THICKNESS if dim == 2 else size)
    for centre, radius in sp:
        b = utils.sphere(centre, radius, material=mat, color=(0.6, 0.6, 0.6))
        if dim == 2:  # a disc of the cell's thickness, turning in its plane only
            b.state.blockedDOFs = "zXY"
            b.state.mass = p["density"] * THICKNESS * math.pi * radius ** 2
            inertia = 0.5 * b.state.mass * radius ** 2
            b.state.inertia = Vector3(0.5 * inertia, 0.5 * inertia, inertia)
        O.bodies.append(b)
    O.dt = utils.PWaveTimeStep()
    mask = (1, 1, 0) if dim == 2 else (1, 1, 1)
    ctrl = PeriTriaxController(dynCell=True, goal=Vector3(*[-pressure * m for m in mask]),
                               stressMask=3 if dim == 2 else 7,
                               relStressTol=1e-3, maxUnbalanced=1e-3, maxStrainRate=Vector3(*[0.5 * m for m in mask]),
                               doneHook=STOP_AFTER_THIS_STEP, label="compactor")
    O.tags["femxdem_dim"] = str(dim)
    return _compact(ctrl, p, size, dim=dim, max_steps=max_steps)


def _compact(ctrl, p, size, dim, max_steps):
    """Compact the scene with the controller ``ctrl`` to the isotropic pressure, servo it there with
    friction off (dense) or on (loose), set the friction, zero the cell's history; return the summary."""
    pressure, particles, seed, loose = p["pressure"], p["particles"], p["seed"], p["loose"]
    material = {k: p[k] for k in materials.PARAMETERS}
    eng = contact_engines(material)
    O.engines = eng[:3] + [ctrl] + eng[3:]
    t0 = time.time()
    while O.iter < max_steps:
        O.run(2000, True)
        report("compaction", pressure, dim, t0)
        if not O.running and ctrl_done(pressure, dim=dim):
            break
    else:
        raise RuntimeError(f"compaction to {pressure} Pa did not converge in {max_steps} steps")
    O.engines = contact_engines(material)
    _servo_isotropic(pressure, dim, t0=t0)  # still frictionless for a dense packing: no shear forces yet
    utils.setContactFriction(p["friction"])
    report("friction set", pressure, dim, t0)
    if p["normal_cohesion"] > 0 or p["shear_cohesion"] > 0:
        _bond_contacts()
    compact_steps = O.iter
    O.cell.trsf = Matrix3.Identity
    O.cell.velGrad = Matrix3.Zero
    for b in O.bodies:
        b.state.vel = Vector3.Zero
        b.state.angVel = Vector3.Zero
        b.state.refPos = b.state.pos
        b.state.refOri = b.state.ori
    O.step()  # lets the zeroed velocity gradient take effect (one-step lag)
    O.step()
    for key in ("isoTime", "id", "d.id", "id.d"):  # time stamps: a seed gives the same file
        O.tags[key] = f"rve-{'loose' if loose else 'dense'}-n{particles}-s{seed}" + ("-3d" if dim == 3 else "")
    summary = homogenise.summary()
    summary.update(parameters=p, cell_size=size, dt=O.dt, compaction_steps=compact_steps,
                   compaction_seconds=time.time() - t0)
    return summary


def _bond_contacts():
    """Make cohesive bonds between the particles in contact now (cohesive-rolling law; YADE's
    CohFrictPhys.initCohesion, taken at the next step with the current state as the bond's rest state)."""
    contacts = [i for i in O.interactions if i.isReal]
    for i in contacts:
        i.phys.initCohesion = True
    O.step()
    if not contacts or any(i.phys.cohesionBroken for i in contacts):
        raise RuntimeError(f"cohesive bonds were not made on all {len(contacts)} contacts")


def report(stage, pressure, dim, t0):
    """One progress line of the preparation on stdout (``PROGRESS {json}``: the stage, DEM steps, the mean
    stress and its target (Pa, compression positive), YADE's unbalanced force ratio, seconds since ``t0``), which
    the coupling shows as the preparation's progress (coupling.rve_files.yade_rve)."""
    s = utils.getStress()
    mean = -sum(s[i, i] for i in range(dim)) / dim
    print("PROGRESS " + json.dumps(dict(stage=stage, iterations=O.iter, stress=mean, target=pressure,
                                        unbalanced=utils.unbalancedForce(), seconds=time.time() - t0)), flush=True)


def _servo_isotropic(pressure, dim=2, tol=2e-3, max_chunks=20000, t0=None):
    """Servo the cell (normal and shear stresses) to the isotropic stress -pressure at relative ``tol``
    (progress reported every 100 chunks when ``t0``, the preparation's start, is given)."""
    from .exchange import VOIGT_PAIRS
    from .reference import MixedControl
    ctl = MixedControl(strain_per_step=1e-4, chunk=20, gain=0.5)
    targets = {pair: (-pressure if pair[0] == pair[1] else 0.0) for pair in VOIGT_PAIRS[dim]}
    goal = np.array(list(targets.values()))
    for chunk in range(max_chunks):
        if t0 is not None and chunk % 100 == 0:
            report("isotropic servo", pressure, dim, t0)
        s, _ = homogenise.stress_and_tangent(dim)
        if np.max(np.abs(s - goal)) < tol * pressure and utils.unbalancedForce() < 1e-2:
            break
        ctl.advance({}, targets)
    else:
        raise RuntimeError(f"could not bring the packing to an isotropic {pressure} Pa")
    O.cell.velGrad = Matrix3.Zero


def ctrl_done(pressure, tol=1e-3, dim=2):
    """True when the cell stress is isotropic at -pressure to relative tol."""
    s = utils.getStress()
    return (all(abs(s[i, i] + pressure) < 2 * tol * pressure for i in range(dim))
            and utils.unbalancedForce() < 1e-2)


def prepare(out, particles=400, pressure=1.0e5, seed=1, loose=False, dim=2, material=None):
    """Write the prepared RVE of ``material`` (yade_rve.materials) to ``out`` (.xml.bz2), its fast copy
    (.scene) and its summary (.json, with the complete parameter set)."""
    if not str(out).endswith(".xml.bz2"):
        raise ValueError(f"--out {out}: the RVE file must end with .xml.bz2")
    from .scene_strings import write_fast_copy
    summary = build_packing(particles, pressure, seed, loose, dim=dim, material=material)
    with atomic_path(out) as tmp:
        O.save(tmp)
    write_fast_copy(out)  # what the workers read at start-up (see scenes.scene_string)
    json_path = str(out)[: -len(".xml.bz2")] + ".json"
    with atomic_path(json_path) as tmp:
        with open(tmp, "w") as f:
            json.dump(summary, f, indent=1)
    return summary
