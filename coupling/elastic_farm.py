"""The elastic test double of an RVE farm (see :mod:`coupling.farms`): the FEM side without YADE."""
import os

import numpy as np

from yade_rve.exchange import STEP_INFO_KEYS, MICRO_KEYS


def polar_log(dH):
    """Rotation R and logarithmic (Hencky) stretch log U of F = I + dH = R U, (n, 2, 2) each."""
    F = np.eye(2) + np.asarray(dH, dtype=float).reshape(-1, 2, 2)
    lam, vec = np.linalg.eigh(np.swapaxes(F, 1, 2) @ F)  # C = F^T F = V diag(lam) V^T
    U_inv = vec @ (lam[:, :, None] ** -0.5 * np.swapaxes(vec, 1, 2))
    log_u = vec @ (0.5 * np.log(lam)[:, :, None] * np.swapaxes(vec, 1, 2))
    return F @ U_inv, log_u


class ElasticFarm:
    """Objective linear elastic plane-strain material at every Gauss point (test double for the FEM side).

    An increment F = I + dH = R U adds C [exx, eyy, 2exy] of its Hencky strain log U to the converged
    stress and rotates the sum by R: rigid rotations rotate the stress and strain nothing; along a
    coaxial path (e.g. a homogeneous biaxial test) the stress is C times the total Hencky strain.
    E (Pa), nu; ``stress0`` the initial stress [sxx, syy, sxy] (Pa).
    """

    def __init__(self, gps, young=1e7, poisson=0.3, stress0=(0.0, 0.0, 0.0)):
        self.gps = np.asarray(gps)
        lam = young * poisson / ((1 + poisson) * (1 - 2 * poisson))
        mu = young / (2 * (1 + poisson))
        self.C = np.array([[lam + 2 * mu, lam, 0], [lam, lam + 2 * mu, 0], [0, 0, mu]])
        self.stress = np.tile(np.asarray(stress0, float), (len(self.gps), 1))
        self._trial = None
        self.timing = {}

    def converged(self):
        return self.stress.copy(), np.broadcast_to(self.C, (len(self.gps), 3, 3)).copy()

    def evaluate(self, dH):
        R, log_u = polar_log(dH)
        eps = np.stack([log_u[:, 0, 0], log_u[:, 1, 1], 2 * log_u[:, 0, 1]], axis=1)
        s = self.stress + eps @ self.C.T
        t = np.stack([np.stack([s[:, 0], s[:, 2]], 1), np.stack([s[:, 2], s[:, 1]], 1)], 1)
        t = R @ t @ np.swapaxes(R, 1, 2)
        self._trial = np.stack([t[:, 0, 0], t[:, 1, 1], t[:, 0, 1]], axis=1)
        n = len(self.gps)
        info = {k: np.zeros(n) for k in STEP_INFO_KEYS}
        return self._trial.copy(), np.broadcast_to(self.C, (n, 3, 3)).copy(), info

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
