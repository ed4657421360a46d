"""Pure-DEM reference tests on one RVE (no FEM): biaxial, simple shear, cyclic simple shear (2D discs) and
triaxial compression (3D spheres).

Each test drives the periodic cell through its velocity gradient with some
components strain-controlled (at the coupling's DEM rate, ``strain_per_step``
per DEM step) and some stress-controlled by a servo that uses the RVE's
Eq. 5 tangent.  The kinematics are the coupled RVE's (:func:`yade_rve.deformation._deform`):
the discs carry the cell's spin (the skew part of the velocity gradient) in
their angular velocities exactly while the cell turns at that rate.  Strains are engineering, from the
cell's deformation gradient
F (exx = Fxx - 1, eyy = Fyy - 1, gamma = Fxy, ev = det F - 1); stresses in Pa;
tension positive throughout.  p = -(sxx + syy)/2 (positive in compression),
q = sigma_1 - sigma_3 = sqrt((sxx - syy)^2 + 4 sxy^2).  Triaxial (3D): axial = ezz, p = -(sxx + syy + szz)/3,
q = sqrt(3 J2) (= |szz - sxx| when sxx = syy and no shear), volumetric strain det F - 1.
"""
import math

import numpy as np

from .yade_env import O, Matrix3, utils
from . import homogenise
from . import file_io
from .deformation import _add_spin, spin_of
from .exchange import VOIGT_PAIRS

COLUMNS = ("axial_strain", "lateral_strain", "volumetric_strain", "shear_strain", "sxx", "syy", "sxy",
           "p", "q", "void_ratio", "dem_steps")
COLUMNS_3D = ("axial_strain", "lateral_strain", "volumetric_strain", "sxx", "syy", "szz", "syz", "sxz", "sxy",
              "p", "q", "void_ratio", "dem_steps")


def load(rve_path, dim):
    """Load the RVE ``rve_path`` for a test of dimension ``dim``; ValueError naming it if it has the other one."""
    O.load(str(rve_path))
    if homogenise.dimension() != dim:
        raise ValueError(f"--rve {rve_path} is a {homogenise.dimension()}D RVE; this test needs a {dim}D one "
                         f"({'discs' if dim == 2 else 'spheres'})")


def p_q(s):
    """Mean pressure p (positive in compression) and deviator q = s1 - s3 of [sxx, syy, sxy]."""
    s = np.asarray(s, dtype=float)
    return -(s[..., 0] + s[..., 1]) / 2, np.sqrt((s[..., 0] - s[..., 1]) ** 2 + 4 * s[..., 2] ** 2)


class MixedControl:
    """Drives the cell: velGrad components either at a given strain rate or servoed to a stress.

    ``strain_per_step`` is the largest strain increment per DEM step; the servo
    updates its rates every ``chunk`` steps from the stress error and the
    diagonal of the Eq. 5 tangent.  Stress targets are keyed by velGrad
    component: (0, 0) sxx, (1, 1) syy, (0, 1) sxy (and in 3D (2, 2) szz, (1, 2) syz, (0, 2) sxz); a shear
    component (i, j), i < j, is driven through L_ij alone (a simple shear).
    """

    def __init__(self, strain_per_step=1e-5, chunk=2, gain=10):
        self.rate = strain_per_step
        self.chunk = chunk
        self.gain = gain
        self.f_start = np.array(O.cell.trsf)
        self.steps = 0
        self.states = [b.state for b in O.bodies]
        self.dim = homogenise.dimension()
        self.voigt = {pair: v for v, pair in enumerate(VOIGT_PAIRS[self.dim])}
        self.spin = np.zeros(3)  # the cell's spin (rad/s) now on the particles

    def strains(self):
        f = np.array(O.cell.trsf) @ np.linalg.inv(self.f_start)
        return f[0, 0] - 1, f[1, 1] - 1, f[0, 1], np.linalg.det(f[:2, :2]) - 1

    def advance(self, strain_rates, stress_targets, fluid=None):
        """Run one chunk.  strain_rates: {(i, j): strain per DEM step}; stress_targets: {(i, i): Pa}.

        ``fluid``: a :class:`PoreFluid` in the cell (undrained): the normal stress targets are then total
        stresses (effective minus its pore pressure), whose stiffness includes the fluid's."""
        s, d = homogenise.stress_and_tangent(self.dim)
        inc = np.zeros((3, 3))  # strain increment per DEM step
        for (i, j), r in strain_rates.items():
            inc[i, j] = r
        prescribed_dilation = sum(r for (i, j), r in strain_rates.items() if i == j)
        for (i, j), target in stress_targets.items():
            # dstress_v ~ D_vv * dstrain_v: the strain that closes a share of the error over a chunk
            v = self.voigt[(i, j)]
            if fluid is not None and i == j:
                # the total stress's rate from the prescribed strains (the fluid's -dp = K_f/n dev at once, and
                # the packing's coupling D_vw) is compensated, so the servo holds it without a lag
                coupled = sum(d[v, self.voigt[w]] * r * (1 if w[0] == w[1] else 2) for w, r in strain_rates.items())
                error = target - s[v] + fluid.pressure
                fluid.integral[v] = fluid.integral.get(v, 0.0) + error  # integral action: no steady offset
                inc[i, j] = ((self.gain * (error + 0.2 * fluid.integral[v]) / self.chunk - coupled
                              - fluid.stiffness * prescribed_dilation) / (d[v, v] + fluid.stiffness))
            else:
                inc[i, j] = self.gain * (target - s[v]) / max(d[v, v], 1.0) / self.chunk
        # no component faster than the DEM rate: slow the whole increment down, keeping its direction
        peak = np.max(np.abs(inc))
        if peak > self.rate:
            inc *= self.rate / peak
        lg = inc / O.dt
        O.cell.velGrad = Matrix3(*lg.ravel())
        O.step()  # still at the previous rate (YADE's one-step lag), with its spin on the discs
        spin = spin_of(lg)
        _add_spin(self.states, spin - self.spin)  # the discs turn with the cell, as in the coupled RVE
        self.spin = spin
        for _ in range(self.chunk - 1):
            O.step()
        self.steps += self.chunk
        if fluid is not None:
            fluid.follow(self.strains()[3])

    def gradient(self):
        """Deformation gradient of the cell since the start of the test (3x3)."""
        return np.array(O.cell.trsf) @ np.linalg.inv(self.f_start)

    def row_3d(self):
        s, _ = homogenise.stress_and_tangent(3)
        f = self.gradient()
        p, q = p_q_3d(s)
        return dict(axial_strain=f[2, 2] - 1, lateral_strain=0.5 * (f[0, 0] + f[1, 1]) - 1,
                    volumetric_strain=np.linalg.det(f) - 1, **dict(zip(("sxx", "syy", "szz", "syz", "sxz", "sxy"), s)),
                    p=float(p), q=float(q), void_ratio=homogenise.void_ratio(3),
                    dem_steps=self.steps)

    def row(self):
        s, _ = homogenise.stress_and_tangent()
        exx, eyy, g, ev = self.strains()
        p, q = p_q(s)
        return dict(axial_strain=eyy, lateral_strain=exx, volumetric_strain=ev, shear_strain=g,
                    sxx=s[0], syy=s[1], sxy=s[2], p=float(p), q=float(q),
                    void_ratio=utils.voidratio2D(zlen=O.cell.hSize[2, 2]), dem_steps=self.steps)


def run_biaxial(rve_path, pressure, axial_strain, strain_per_step=1e-5, rows=100, servo_gain=10):
    """Biaxial compression: eyy strain-controlled to -|axial_strain|, sxx held at -pressure, sxy at 0.

    The shear stress is servoed to zero through the simple shear Fxy, as in a sample between
    smooth platens with pressure on its sides (the single FEM element): a packing that
    develops shear stress is free to shear, instead of being held at gamma = 0."""
    load(rve_path, 2)
    ctl = MixedControl(strain_per_step, gain=servo_gain)
    target = -abs(axial_strain)
    out = [ctl.row()]
    every = abs(target) / rows
    nxt = every
    while ctl.strains()[1] > target:
        ctl.advance({(1, 1): -strain_per_step}, {(0, 0): -pressure, (0, 1): 0.0})
        if -ctl.strains()[1] >= nxt - 1e-12:
            out.append(ctl.row())
            nxt += every
    return out


class PoreFluid:
    """The pore fluid of an undrained RVE as a volumetric spring: pore pressure (Pa, compression positive)
    p = p0 - sum K_f / n dev over the cell's volumetric-strain increments dev (tension positive), with n the
    current porosity (2D: e / (1 + e) of the discs' section)."""

    def __init__(self, pressure, bulk_modulus, strain=0.0):
        self.pressure, self.kf, self.strain = float(pressure), float(bulk_modulus), strain
        self.stiffness = self.kf / porosity()
        self.integral = {}  # the servo's integrated stress errors (Pa), by Voigt component

    def follow(self, strain):
        """Update the pressure to the cell's volumetric strain ``strain`` (since the test's start)."""
        self.pressure -= self.stiffness * (strain - self.strain)
        self.strain = strain
        self.stiffness = self.kf / porosity()


def porosity():
    """Porosity of the 2D packing: e / (1 + e), e its void ratio (YADE's voidratio2D)."""
    e = homogenise.void_ratio(2)
    return e / (1 + e)


def run_undrained_biaxial(rve_path, confining, pore_pressure, bulk_modulus, axial_strain, strain_per_step=1e-5,
                          rows=100, servo_gain=0.5):
    """Undrained biaxial compression of a saturated 2D RVE: eyy strain-controlled to -|axial_strain|, the
    total lateral stress sxx - p held at -``confining`` (Pa), sxy at 0, the pore fluid a volumetric spring
    (:class:`PoreFluid`, initial ``pore_pressure``, fluid bulk modulus ``bulk_modulus``, Pa).  The RVE must be
    prepared at the effective pressure confining - pore_pressure.  Rows: the biaxial columns (effective
    stresses; p is p') and pore_pressure, excess_pore_pressure (Pa).  The servo's gain is below 1: the
    fluid's stiffness (K_f / n, about 1e10 Pa) answers a lateral strain at once, without the packing's lag."""
    load(rve_path, 2)
    s0 = homogenise.stress_and_tangent(2)[0]
    effective = confining - pore_pressure
    if abs(-(s0[0] + s0[1]) / 2 - effective) > 0.05 * effective:
        raise ValueError(f"--rve {rve_path}: its mean stress {-(s0[0] + s0[1]) / 2:.4g} Pa is not the effective "
                         f"confining pressure {effective:.4g} Pa (confining - pore pressure)")
    ctl = MixedControl(strain_per_step, gain=servo_gain)
    fluid = PoreFluid(pore_pressure, bulk_modulus)

    def row():
        return dict(ctl.row(), pore_pressure=fluid.pressure, excess_pore_pressure=fluid.pressure - pore_pressure)
    target = -abs(axial_strain)
    out = [row()]
    every = abs(target) / rows
    nxt = every
    while ctl.strains()[1] > target:
        ctl.advance({(1, 1): -strain_per_step}, {(0, 0): -confining, (0, 1): 0.0}, fluid=fluid)
        if -ctl.strains()[1] >= nxt - 1e-12:
            out.append(row())
            nxt += every
    return out


def p_q_3d(s):
    """Mean pressure p = -tr(sigma)/3 (positive in compression) and q = sqrt(3 J2) of 3D Voigt stresses."""
    s = np.asarray(s, dtype=float)
    p = -(s[..., 0] + s[..., 1] + s[..., 2]) / 3
    dev = s[..., :3] + p[..., None]
    j2 = 0.5 * np.sum(dev ** 2, axis=-1) + np.sum(s[..., 3:] ** 2, axis=-1)
    return p, np.sqrt(3 * j2)


def run_triaxial(rve_path, pressure, axial_strain, strain_per_step=1e-5, rows=100, servo_gain=10):
    """Triaxial compression of a 3D RVE: ezz strain-controlled to -|axial_strain|, sxx and syy held at
    -pressure, the three shear stresses servoed to zero (free shears, as the single brick between smooth
    platens with pressure on its sides)."""
    load(rve_path, 3)
    ctl = MixedControl(strain_per_step, gain=servo_gain)
    target = -abs(axial_strain)
    out = [ctl.row_3d()]
    every = abs(target) / rows
    nxt = every
    while ctl.gradient()[2, 2] - 1 > target:
        ctl.advance({(2, 2): -strain_per_step},
                    {(0, 0): -pressure, (1, 1): -pressure, (1, 2): 0.0, (0, 2): 0.0, (0, 1): 0.0})
        if 1 - ctl.gradient()[2, 2] >= nxt - 1e-12:
            out.append(ctl.row_3d())
            nxt += every
    return out


def run_simple_shear(rve_path, pressure, shear_strain, strain_per_step=1e-5, rows=100):
    """Simple shear at constant normal stress: gamma = Fxy to shear_strain, syy held at -pressure, exx = 0."""
    load(rve_path, 2)
    ctl = MixedControl(strain_per_step)
    out = [ctl.row()]
    every = abs(shear_strain) / rows
    nxt = every
    sign = math.copysign(1, shear_strain)
    while abs(ctl.strains()[2]) < abs(shear_strain):
        ctl.advance({(0, 1): sign * strain_per_step}, {(1, 1): -pressure})
        if abs(ctl.strains()[2]) >= nxt - 1e-12:
            out.append(ctl.row())
            nxt += every
    return out


def run_cyclic_simple_shear(rve_path, pressure, amplitude, cycles, strain_per_step=1e-5,
                            constant_volume=False, max_steps=2_000_000, liquefaction_ratio=0.05):
    """Cyclic simple shear.  Stress-controlled: shear reverses when |sxy| reaches amplitude (Pa),
    syy held at -pressure.  Constant volume: strain-controlled, gamma reverses at +-amplitude
    (a strain), eyy = exx = 0.  Stops after ``cycles`` full cycles, at liquefaction
    (p below liquefaction_ratio x initial p) or after max_steps."""
    load(rve_path, 2)
    ctl = MixedControl(strain_per_step)
    out = [dict(ctl.row(), cycle=0)]
    p0 = out[0]["p"]
    direction, reversals = 1.0, 0
    while reversals < 2 * cycles and ctl.steps < max_steps:
        if constant_volume:
            ctl.advance({(0, 1): direction * strain_per_step}, {})
            reached = direction * ctl.strains()[2] >= amplitude
        else:
            ctl.advance({(0, 1): direction * strain_per_step}, {(1, 1): -pressure})
            reached = direction * homogenise.stress_and_tangent()[0][2] >= amplitude
        if ctl.steps % 100 == 0 or reached:
            out.append(dict(ctl.row(), cycle=reversals / 2))
        if reached:
            direction, reversals = -direction, reversals + 1
        if out[-1]["p"] < liquefaction_ratio * p0:
            break
    if out[-1]["cycle"] != reversals / 2:  # the final state, marked as past its last turning point
        out.append(dict(ctl.row(), cycle=reversals / 2))
    return out


def write_csv(rows, path):
    """Write the reference rows to ``path`` atomically (the COLUMNS first)."""
    file_io.write_csv(path, rows, first=COLUMNS_3D if "szz" in rows[0] else COLUMNS)
