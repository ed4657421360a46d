"""Homogenised quantities of the current periodic YADE scene: a 2D disc packing or a 3D sphere packing.

Conventions: SI units, tension positive (YADE's own), the Voigt order of
:data:`yade_rve.exchange.VOIGT_PAIRS` with engineering shear strains: in 2D
strain = [exx, eyy, gamma_xy = 2 exy] and stress = [sxx, syy, sxy]; in 3D
[xx, yy, zz, yz, xz, xy].  The volume is det(hSize) (in 2D the cell's 0.1 m
thickness included), as in YADE.
"""
import math

import numpy as np

from .yade_env import O, utils
from .exchange import VOIGT_PAIRS

DIM_TAG = "femxdem_dim"  # scene tag written by yade_rve.packing: "2" (discs) or "3" (spheres)
# YADE's Matrix6r tangent is ordered xx, yy, zz, yz, xz, xy (engineering shears) and only its upper
# triangle is filled; the 2D tangent for [exx, eyy, 2exy] -> [sxx, syy, sxy] takes its rows/columns
# 0, 1 and 5, the 3D one all six (the project's 3D order is YADE's).
YADE_ROWS = {2: (0, 1, 5), 3: (0, 1, 2, 3, 4, 5)}


def dimension():
    """2 for a disc packing, 3 for a sphere packing: the scene's tag, else (a packing made elsewhere, e.g. the
    original authors' ``prepareRVE.py``) 2 when its first particle cannot move out of plane."""
    try:
        return int(O.tags[DIM_TAG])
    except KeyError:
        return 2 if len(O.bodies) and "z" in O.bodies[0].state.blockedDOFs else 3


def stress_eq4():
    """Cauchy stress (Eq. 4) summed in Python over real contacts, 3x3 numpy array in Pa.

    sigma = 1/V sum_c f_c (x) d_c with d the branch vector from body 1 to body 2
    (periodic shift included) and f the force on body 2.  Used to check YADE's
    C++ homogenisation; the RVE step itself uses :func:`stress_and_tangent`.
    """
    cell = O.cell
    h = np.array(cell.hSize)
    sig = np.zeros((3, 3))
    for i in O.interactions:
        if not i.isReal:
            continue
        p1 = np.array(O.bodies[i.id1].state.pos)
        p2 = np.array(O.bodies[i.id2].state.pos) + h @ np.array(i.cellDist, dtype=float)
        f = np.array(i.phys.normalForce) + np.array(i.phys.shearForce)
        sig -= np.outer(f, p2 - p1)
    return sig / abs(np.linalg.det(h))


def stress_and_tangent(dim=None):
    """Stress (Voigt, Pa, symmetrised) and the Eq. 5 tangent (Voigt x Voigt, Pa) of the scene.

    ``dim``: the scene's dimension (default :func:`dimension`).  The tangent maps strain increments
    with engineering shears to stress increments; it is symmetric by construction (mirrored from
    YADE's upper triangle).
    """
    dim = dim or dimension()
    s, t = utils.getStressAndTangent(volume=0, symmetry=True)
    # YADE's matrices indexed element by element: converting them whole to numpy costs ~0.1 ms per call,
    # a few percent of a continued evaluation
    rows = YADE_ROWS[dim]
    d = np.array([[t[min(a, b), max(a, b)] for b in rows] for a in rows])
    return np.array([0.5 * (s[i, j] + s[j, i]) for i, j in VOIGT_PAIRS[dim]]), d


def contact_normals():
    """Angles (rad, in [0, pi)) of the real contacts' normals and their normal force magnitudes (N): in 2D in
    the x-y plane, in 3D of the normals projected on the x-z plane (z: the triaxial test's axis)."""
    ang, fn = [], []
    up = 1 if dimension() == 2 else 2
    for i in O.interactions:
        if i.isReal:
            n = i.geom.normal
            ang.append(math.atan2(n[up], n[0]) % math.pi)
            fn.append(i.phys.normalForce.norm())
    return np.array(ang), np.array(fn)


def sliding_share():
    """Share of the real contacts at the Coulomb limit (|Fs| = tan(phi) Fn), 0 without contacts.

    A Python loop over the contacts (about 2.4 ms for 400 discs, 8 x the rest of
    :func:`micro_state`), so it is not part of the per-step micro state: the
    prepared RVE's summary and the micro output report it (:func:`summary`)."""
    n_real, n_slide = 0, 0
    for i in O.interactions:  # minieigen norms: numpy conversions here would cost 25x more
        if not i.isReal:
            continue
        n_real += 1
        ph = i.phys
        if ph.shearForce.norm() >= (1 - 1e-6) * ph.normalForce.norm() * ph.tangensOfFrictionAngle > 0:
            n_slide += 1
    return n_slide / max(n_real, 1)


def void_ratio(dim=None):
    """Void ratio of the periodic packing: in 2D of the discs' section (YADE's voidratio2D), in 3D
    (V - Vs) / Vs with Vs the spheres' volume."""
    if (dim or dimension()) == 2:
        return float(utils.voidratio2D(zlen=O.cell.hSize[2, 2]))
    n = utils.porosity()
    return float(n / (1 - n))


def micro_state(states=None, dim=None):
    """Micro-structural descriptors of the scene as a dict of floats (MICRO_KEYS; about 0.5 ms for 400 discs).

    ``states``: the particles' State objects, if the caller has them (saves fetching them).

    void_ratio (:func:`void_ratio`), coordination (mean contacts per particle), fabric_ij (the
    contact-normal fabric tensor; in 2D fabric_zz = fabric_yz = fabric_xz = 0), anisotropy (2 x the
    difference of the fabric's largest and smallest principal values), rotation (mean particle rotation
    since preparation, rad: in 2D the in-plane one, counter-clockwise positive; in 3D the mean rotation
    angle, positive), unbalanced (YADE's unbalanced force ratio), bonds (:func:`intact_bonds`, a count).
    """
    dim = dim or dimension()
    n_real = O.interactions.countReal()
    fab = np.array(utils.fabricTensor(splitTensor=False)[0]) if n_real else np.zeros((3, 3))
    if dim == 2:
        fab[2, :] = fab[:, 2] = 0.0
    eig = np.linalg.eigvalsh(fab[:dim, :dim])
    states = states if states is not None else [b.state for b in O.bodies]
    rot = [st.rot()[2] for st in states] if dim == 2 else [st.rot().norm() for st in states]
    return dict(
        void_ratio=void_ratio(dim),
        coordination=2.0 * n_real / max(len(O.bodies), 1),
        fabric_xx=float(fab[0, 0]), fabric_yy=float(fab[1, 1]), fabric_zz=float(fab[2, 2]),
        fabric_yz=float(fab[1, 2]), fabric_xz=float(fab[0, 2]), fabric_xy=float(fab[0, 1]),
        anisotropy=float(2 * (eig[-1] - eig[0])),
        rotation=float(np.mean(rot)) if rot else 0.0,
        unbalanced=float(utils.unbalancedForce()),
        bonds=float(intact_bonds()),
    )


def intact_bonds():
    """The number of real contacts of the scene holding an intact cohesive bond (cohesive-rolling contacts,
    ``CohFrictPhys.cohesionBroken`` False); 0 with the unbonded law (without looking at the contacts)."""
    if not any(getattr(m, "isCohesive", False) for m in O.materials):  # FrictMat, or CohFrictMat without bonds
        return 0
    return sum(1 for i in O.interactions if i.isReal and getattr(i.phys, "cohesionBroken", True) is False)


def summary():
    """JSON-friendly description of the scene: dimension, particles, stress (Voigt order), micro state."""
    dim = dimension()
    s, _ = stress_and_tangent(dim)
    m = micro_state(dim=dim)
    fabric = np.array([[m["fabric_xx"], m["fabric_xy"], m["fabric_xz"]],
                       [m["fabric_xy"], m["fabric_yy"], m["fabric_yz"]],
                       [m["fabric_xz"], m["fabric_yz"], m["fabric_zz"]]])[:dim, :dim]
    m.update(dim=dim, sliding=sliding_share(), particles=len(O.bodies), fabric=fabric.tolist(),
             **{f"stress_{'xyz'[i]}{'xyz'[j]}": float(v) for (i, j), v in zip(VOIGT_PAIRS[dim], s)})
    return m
