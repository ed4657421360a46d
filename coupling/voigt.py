"""Voigt notation: the one place that knows the dimension's component order.

Stress: [sxx, syy, sxy] in 2D, [sxx, syy, szz, syz, sxz, sxy] in 3D (Pa, Cauchy, tension positive).
Strain in the same order with engineering shears (gamma_ij = 2 e_ij = dw_i/dx_j + dw_j/dx_i), so that
stress . strain is the work per volume and a tangent D (size x size, Pa) maps strain increments to
stress increments: dstress = D @ dstrain.  The RVEs (``yade_rve.exchange``) use the same order.
"""
import numpy as np
import ufl

from yade_rve.exchange import VOIGT_PAIRS as PAIRS  # the order the RVEs answer in


def size(dim):
    """Number of Voigt components in dimension ``dim`` (3 in 2D, 6 in 3D)."""
    return len(PAIRS[dim])


def engineering(dim):
    """Factors (size,) turning tensor components into Voigt strains: 1 for normal, 2 for shear components."""
    return np.array([1.0 if i == j else 2.0 for i, j in PAIRS[dim]])


def strain_voigt(w):
    """UFL engineering strain of a vector field w, in the Voigt order of its dimension."""
    dim = w.ufl_shape[0]
    return ufl.as_vector([w[i].dx(i) if i == j else w[i].dx(j) + w[j].dx(i) for i, j in PAIRS[dim]])


def to_tensor(stress, dim):
    """(n, dim, dim) symmetric tensors of (n, size) Voigt stresses."""
    s = np.asarray(stress, dtype=float).reshape(-1, size(dim))
    t = np.empty((len(s), dim, dim))
    for v, (i, j) in enumerate(PAIRS[dim]):
        t[:, i, j] = t[:, j, i] = s[:, v]
    return t


def from_tensor(t):
    """(n, size) Voigt components of (n, dim, dim) symmetric tensors."""
    dim = np.shape(t)[-1]
    return np.stack([t[:, i, j] for i, j in PAIRS[dim]], axis=1)


def p_q(stress, dim):
    """Mean pressure p (Pa, compression positive) and deviator q (Pa) of (n, size) Voigt stresses: in 2D the
    in-plane p = (s1 + s3) / 2 and q = s1 - s3, in 3D p = -tr / 3 and q = sqrt(3 J2)."""
    s = np.asarray(stress, dtype=float).reshape(-1, size(dim))
    if dim == 2:
        return -(s[:, 0] + s[:, 1]) / 2, np.sqrt((s[:, 0] - s[:, 1]) ** 2 + 4 * s[:, 2] ** 2)
    p = -(s[:, 0] + s[:, 1] + s[:, 2]) / 3
    dev = s[:, :3] + p[:, None]
    return p, np.sqrt(3 * (0.5 * np.sum(dev ** 2, axis=1) + np.sum(s[:, 3:] ** 2, axis=1)))


def first_piola(stress, dH):
    """First Piola stress P = J sigma F^-T (n, dim, dim) of the Cauchy stress ``stress`` (n, size) reached by
    the increment F = I + dH (n, dim, dim) from the last converged configuration (its reference).

    P integrated on the last converged mesh gives the same nodal forces as sigma on the current mesh."""
    dim = np.shape(dH)[-1]
    F = np.eye(dim) + np.asarray(dH, dtype=float).reshape(-1, dim, dim)
    J = np.linalg.det(F)
    return J[:, None, None] * to_tensor(stress, dim) @ np.swapaxes(np.linalg.inv(F), 1, 2)


def deviatoric_increment(dH):
    """Deviatoric strain increment de1 - de3 (largest minus smallest principal value of the symmetric part)
    of (n, dim, dim) gradients; in 2D sqrt((dexx - deyy)^2 + (2 dexy)^2)."""
    e = 0.5 * (dH + np.swapaxes(dH, 1, 2))
    if e.shape[-1] == 2:
        return np.sqrt((e[:, 0, 0] - e[:, 1, 1]) ** 2 + 4 * e[:, 0, 1] ** 2)
    principal = np.linalg.eigvalsh(e)
    return principal[:, -1] - principal[:, 0]


def mean_normal_stiffness(tangent):
    """Mean of the tangents' normal diagonal entries (D11, D22[, D33]) of (n, size, size) tangents (Pa)."""
    dim = {3: 2, 6: 3}[np.shape(tangent)[-1]]
    idx = list(range(dim))
    return float(np.mean(tangent[:, idx, idx])) if len(tangent) else 0.0


def floored_tangent(tangent, floor):
    """The (n, size, size) tangents with the shortfall of the smallest eigenvalue of their symmetric part below
    ``floor`` (Pa) added on the diagonal: where a Gauss point lost its stiffness (liquefaction, contact loss)
    the Jacobian stays invertible; healthy tangents are returned as they are."""
    if floor > 0 and len(tangent):
        lowest = np.linalg.eigvalsh(0.5 * (tangent + np.swapaxes(tangent, 1, 2)))[:, 0]
        lift = np.maximum(floor - lowest, 0.0)
        if np.any(lift > 0):
            tangent = tangent + lift[:, None, None] * np.eye(tangent.shape[-1])
    return tangent


def gradient_strain(dH):
    """Small-strain Voigt strains (engineering shears) of displacement-gradient increments ``dH`` (n, dim, dim)."""
    dH = np.asarray(dH, dtype=float)
    dim = dH.shape[-1]
    pairs = PAIRS[dim]
    return np.stack([dH[:, i, j] if i == j else dH[:, i, j] + dH[:, j, i] for i, j in pairs], axis=1)


def secant_scale(d_strain, d_stress, tangent, stress, floor, previous):
    """Per Gauss point, how much softer than ``tangent`` (n, k, k) its RVE answered: the stress change
    ``d_stress`` (n, k) projected on the change the tangent predicted for ``d_strain`` (n, k), over that
    prediction's size squared, clipped to [floor, 1].  Where the prediction is below 1e-3 x |``stress``| (an
    iterate that hardly moved: its ratio is noise) the ``previous`` scale (n,) is kept."""
    pred = np.einsum("nij,nj->ni", tangent, d_strain)
    size2 = np.sum(pred * pred, axis=1)
    judged = size2 > (1e-3 * np.linalg.norm(stress, axis=1)) ** 2
    ratio = np.where(judged, np.sum(d_stress * pred, axis=1) / np.where(judged, size2, 1.0), previous)
    return np.clip(ratio, floor, 1.0)
