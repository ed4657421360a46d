"""The elastic test double of an RVE farm (see :mod:`coupling.farms`): the FEM side without YADE."""
import os

import numpy as np

from yade_rve.exchange import STEP_INFO_KEYS, MICRO_KEYS

from coupling import voigt


def polar_log(dH):
    """Rotation R and logarithmic (Hencky) stretch log U of F = I + dH = R U, (n, dim, dim) each."""
    dH = np.asarray(dH, dtype=float)
    dim = dH.shape[-1]
    F = np.eye(dim) + dH.reshape(-1, dim, dim)
    lam, vec = np.linalg.eigh(np.swapaxes(F, 1, 2) @ F)  # C = F^T F = V diag(lam) V^T
    U_inv = vec @ (lam[:, :, None] ** -0.5 * np.swapaxes(vec, 1, 2))
    log_u = vec @ (0.5 * np.log(lam)[:, :, None] * np.swapaxes(vec, 1, 2))
    return F @ U_inv, log_u


def isotropic_stiffness(young, poisson, dim):
    """Isotropic elastic D (Voigt, engineering shears; plane strain in 2D), Pa."""
    lam = young * poisson / ((1 + poisson) * (1 - 2 * poisson))
    mu = young / (2 * (1 + poisson))
    n = voigt.size(dim)
    C = np.zeros((n, n))
    C[:dim, :dim] = lam
    C[range(dim), range(dim)] += 2 * mu
    C[range(dim, n), range(dim, n)] = mu
    return C


class ElasticFarm:
    """Objective linear elastic material (plane strain in 2D) at every Gauss point (test double for the FEM
    side).

    An increment F = I + dH = R U adds C times the Voigt strain of its Hencky strain log U to the converged
    stress and rotates the sum by R: rigid rotations rotate the stress and strain nothing; along a
    coaxial path (e.g. a homogeneous biaxial test) the stress is C times the total Hencky strain.
    E (Pa), nu; ``stress0`` the initial stress (Voigt, Pa; its length gives the dimension).
    """

    def __init__(self, gps, young=1e7, poisson=0.3, stress0=(0.0, 0.0, 0.0)):
        self.gps = np.asarray(gps)
        self.dim = {3: 2, 6: 3}[len(stress0)]
        self.C = isotropic_stiffness(young, poisson, self.dim)
        self.stress = np.tile(np.asarray(stress0, float), (len(self.gps), 1))
        self._trial = None
        self.timing = {}

    def _tangents(self, n):
        return np.broadcast_to(self.C, (n,) + self.C.shape).copy()

    def converged(self):
        return self.stress.copy(), self._tangents(len(self.gps))

    def evaluate(self, dH, continued=False):
        """(``continued`` changes nothing: the answer depends on dH alone.)"""
        R, log_u = polar_log(dH)
        eps = voigt.from_tensor(log_u) * voigt.engineering(self.dim)
        s = voigt.to_tensor(self.stress + eps @ self.C.T, self.dim)
        self._trial = voigt.from_tensor(R @ s @ np.swapaxes(R, 1, 2))
        n = len(self.gps)
        info = {k: np.zeros(n) for k in STEP_INFO_KEYS}
        return self._trial.copy(), self._tangents(n), info

    def commit(self):
        self.stress, self._trial = self._trial, None
        return {k: np.zeros(len(self.gps)) for k in MICRO_KEYS}

    def revert(self):
        self._trial = None

    def save_states(self, folder, keys=None, suffix=None):
        os.makedirs(folder, exist_ok=True)
        np.save(os.path.join(folder, "elastic_stress.npy"), self.stress)
        return {}

    def close(self):
        pass
