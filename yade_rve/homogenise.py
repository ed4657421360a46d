"""Homogenised quantities of the current 2D periodic YADE scene.

Conventions: SI units, tension positive (YADE's own), 2D Voigt order with
engineering shear strain, strain = [exx, eyy, gamma_xy = 2 exy] and
stress = [sxx, syy, sxy].  The volume is det(hSize) (the cell's 0.1 m
thickness included), as in YADE.
"""
import math

import numpy as np

from .yade_env import O, utils

# YADE's Matrix6r tangent is ordered xx, yy, zz, yz, xz, xy and only its upper
# triangle is filled; the 2D tangent for [exx, eyy, 2exy] -> [sxx, syy, sxy]
# takes rows/columns 0, 1 and 5 of it and mirrors the upper triangle.
VOIGT_2D = (0, 1, 5)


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


def stress_and_tangent():
    """Stress [sxx, syy, sxy] (Pa, symmetrised) and the Eq. 5 tangent (3x3, Pa).

    The tangent maps [dexx, deyy, dgamma_xy] to [dsxx, dsyy, dsxy]; it is
    symmetric by construction (mirrored from YADE's upper triangle).
    """
    s, t = utils.getStressAndTangent(volume=0, symmetry=True)
    s = np.array(s)
    t6 = np.array(t)
    d = t6[np.ix_(VOIGT_2D, VOIGT_2D)]
    d = np.triu(d) + np.triu(d, 1).T
    return np.array([s[0, 0], s[1, 1], 0.5 * (s[0, 1] + s[1, 0])]), d


def contact_normals():
    """Angles (rad, in [0, pi)) of the real contacts' normals and their normal force magnitudes (N)."""
    ang, fn = [], []
    for i in O.interactions:
        if i.isReal:
            n = i.geom.normal
            ang.append(math.atan2(n[1], n[0]) % math.pi)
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


def micro_state(states=None):
    """Micro-structural descriptors of the scene as a dict of floats (MICRO_KEYS; about 0.5 ms for 400 discs).

    ``states``: the discs' State objects, if the caller has them (saves fetching them).

    void_ratio (2D, periodic), coordination (mean contacts per disc),
    fabric_xx/yy/xy (contact-normal fabric tensor), anisotropy (2 x the
    difference of the fabric's principal values), rotation (mean in-plane
    particle rotation since preparation, rad, counter-clockwise positive),
    unbalanced (YADE's unbalanced force ratio).
    """
    n_real = O.interactions.countReal()
    fab = np.array(utils.fabricTensor(splitTensor=False)[0]) if n_real else np.zeros((3, 3))
    eig = np.linalg.eigvalsh(fab[:2, :2])
    rot = [st.rot()[2] for st in (states if states is not None else (b.state for b in O.bodies))]
    return dict(
        void_ratio=float(utils.voidratio2D(zlen=O.cell.hSize[2, 2])),
        coordination=2.0 * n_real / max(len(O.bodies), 1),
        fabric_xx=float(fab[0, 0]), fabric_yy=float(fab[1, 1]), fabric_xy=float(fab[0, 1]),
        anisotropy=float(2 * (eig[1] - eig[0])),
        rotation=float(np.mean(rot)) if rot else 0.0,
        unbalanced=float(utils.unbalancedForce()),
    )


def summary():
    """JSON-friendly description of the scene: particles, stress, micro state."""
    s, _ = stress_and_tangent()
    m = micro_state()
    m.update(sliding=sliding_share(), particles=len(O.bodies), stress_xx=s[0], stress_yy=s[1], stress_xy=s[2],
             fabric=[[m["fabric_xx"], m["fabric_xy"]], [m["fabric_xy"], m["fabric_yy"]]])
    return m
