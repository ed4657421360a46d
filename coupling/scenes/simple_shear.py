"""The cyclic simple-shear specimen (paper Figs. 7 to 9) and its load control.

A W x H rectangle of NX x NY quadrilaterals (paper: 15 x 10) in a simple-shear
box with rigid, hinged side walls:

* bottom: fixed (both components);
* top: a rigid platen; its horizontal displacement is the control; vertically it
  carries the constant normal stress (``pressure``, the initial confining value,
  shared by the platen's nodes as a rigid platen would) or, with
  ``constant_volume``, it is held (no vertical displacement: no volume change);
* sides: tied to the box, horizontal increment du_x = du_top * y / y_c, y_c the
  current height of the wall's top corner (the walls turn about their bottom
  hinges and end at the top platen: one value at the corners), vertical
  displacement free (smooth walls).

These are the boundary conditions of a simple-shear apparatus with rotating
walls: every boundary follows the homogeneous simple shear u_x = gamma y, so a
single element deforms exactly like the periodic RVE of the pure-DEM reference
(gamma controlled, exx = 0, syy held or eyy = 0), and a mesh shows where the
specimen departs from uniform shear.

Control (per half cycle): stress-controlled, the top moves in steps of
``shear_per_step`` x H until the mean shear stress on the top (horizontal force
/ width) reaches +amplitude, then back until -amplitude, for ``cycles`` cycles;
a step that would overshoot the amplitude by more than ``tolerance`` x amplitude
is ended early at the secant estimate of the turning point.  Constant volume:
strain-controlled, gamma = u_top / H reverses at +-amplitude exactly.
Liquefaction: the mean p of the Gauss points below ``liquefaction_ratio`` x its
initial value.  Tension positive; shear stress and strain positive for the top
moving in +x.
"""
import os
import shutil
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

from yade_rve.file_io import read_csv, save_figure

from coupling.rve_files import rve_of, yade_rve
from coupling.conditions import Dirichlet, Platen, Pressure
from coupling.specimen import RectangleSpecimen, rectangle_edges


@dataclass
class SimpleShearSpecimen(RectangleSpecimen):
    width: float = 0.15
    nx: int = 15
    ny: int = 10
    amplitude: float = 3.0e4       # Pa (shear stress), or a shear strain with constant_volume
    cycles: int = 2
    shear_per_step: float = 1e-3   # shear strain increment of a full load step
    constant_volume: bool = False
    tolerance: float = 0.02        # allowed overshoot of the stress amplitude, relative
    liquefaction_ratio: float = 0.05
    fixed_steps = False

    def __post_init__(self):
        self.direction, self.reversals = 1.0, 0
        self.tau_start = 0.0
        self.p0, self.liquefied_at = None, None

    def boundaries(self):
        edges = rectangle_edges(self.width, self.height)
        tol = 1e-9 * max(self.width, self.height)
        corner = lambda x, left: np.isclose(x[1], self.height, atol=tol) & np.isclose(  # noqa: E731
            x[0], 0.0 if left else self.width, atol=tol)
        return {"bottom": edges["bottom"], "top": edges["top"],
                "sides": (edges["left"], edges["right"]),
                "point:top_left": lambda x: corner(x, True), "point:top_right": lambda x: corner(x, False)}

    def dirichlet(self):
        h = self.height
        self._corners = (h, h)  # current heights (m) of the top corners: the walls' lengths up to the top platen
        # the walls turn about their bottom hinges: a side node at height y moves y / (its wall's top corner's
        # height) x the top's increment, so the corners move with the top, one value (the walls straight) as
        # the top settles or dilates
        bcs = [Dirichlet("bottom", 0, 0.0), Dirichlet("bottom", 1, 0.0),
               Dirichlet("sides", 0, self.shear_per_step * h, profile=self._wall_profile),
               Dirichlet("top", 0, self.shear_per_step * h)]
        if self.constant_volume:
            bcs.append(Dirichlet("top", 1, 0.0))
        self._driven = bcs[2:4]
        return bcs

    def loads(self):
        return [] if self.constant_volume else [Pressure("top", self.pressure)]

    def platens(self):
        return [] if self.constant_volume else [Platen("top", 1)]

    # -- measurements ----------------------------------------------------
    def response(self, solver):
        """Shear strain (top displacement / H), top stresses from the platen force, mean p of the RVEs (weighted
        by the Gauss points' current volumes)."""
        w = self.width  # the top keeps its width in simple shear
        ux = solver.boundary_mean("top", 0) - self.width / 2
        uy = solver.boundary_mean("top", 1) - self.height
        s = solver.stress_conv
        p = solver.gauss_mean(-(s[:, 0] + s[:, 1]) / 2)
        return dict(shear_strain=ux / self.height, vertical_strain=uy / self.height,
                    shear_stress=solver.boundary_force("top", 0) / w, normal_stress=solver.boundary_force("top", 1) / w,
                    p=p)

    # -- control -----------------------------------------------------------
    def _set_direction(self):
        for bc in self._driven:
            bc.per_step = self.direction * self.shear_per_step * self.height

    def _wall_profile(self, x):
        """The side walls' share of the top's horizontal increment at the (current) points x: y / the height of
        the top corner of the wall they lie on (left or right of the specimen's middle)."""
        left, right = self._corners
        return x[1] / np.where(x[0] < self.width / 2, left, right)

    def control(self, solver):
        self._corners = (solver.boundary_mean("point:top_left", 1), solver.boundary_mean("point:top_right", 1))
        self._set_direction()
        if self.constant_volume:  # end the step exactly on the strain amplitude
            gamma = self._gamma
            left = (self.amplitude - self.direction * gamma) / self.shear_per_step
            return (min(1.0, left) if left > 1e-9 else 1.0), None
        self.tau_start = self._tau
        return 1.0, self._turning

    def _turning(self, solver, reached):
        """Secant estimate of the fraction at which the shear stress reaches the amplitude, if overshot."""
        tau = solver.boundary_force("top", 0) / self.width
        over = self.direction * tau - self.amplitude
        if over <= self.tolerance * self.amplitude:
            return None
        rise = self.direction * (tau - self.tau_start)
        if rise <= 0:
            return None
        return reached * (self.amplitude - self.direction * self.tau_start) / rise

    def accepted(self, solver, row, acc_dev):
        self._gamma, self._tau = row["shear_strain"], row["shear_stress"]
        if self.p0 is None:
            self.p0 = row["p"]
        if row["step"] > 0:
            if self.constant_volume:
                turned = self.direction * row["shear_strain"] >= self.amplitude - 1e-9 * self.shear_per_step
            else:
                turned = self.direction * row["shear_stress"] >= (1 - self.tolerance) * self.amplitude
            if turned:
                self.direction, self.reversals = -self.direction, self.reversals + 1
        if self.liquefied_at is None and row["p"] < self.liquefaction_ratio * self.p0:
            self.liquefied_at = row["step"]
        row.update(direction=self.direction, reversals=self.reversals, cycle=self.reversals / 2,
                   liquefied=int(self.liquefied_at is not None))

    def restore(self, rows, acc_dev):
        self.p0 = rows[0]["p"]
        last = rows[-1]
        self.direction, self.reversals = float(last["direction"]), int(last["reversals"])
        self._gamma, self._tau = last["shear_strain"], last["shear_stress"]
        liq = [r["step"] for r in rows if r.get("liquefied")]
        self.liquefied_at = liq[0] if liq else None

    def finished(self, k, steps):
        return self.reversals >= 2 * self.cycles or k >= steps

    def progress(self, k, steps):
        return max(self.reversals / (2 * self.cycles), k / steps)

    def highlights(self, rows):
        """Cycles run, the mean stress p's lowest and last value, and liquefaction."""
        from coupling.specimen import extremes
        last = rows[-1]
        return [f"{last['cycle']:.1f} cycles, " + extremes(rows, lambda r: r["p"] / 1e3, lambda r: r["step"],
                                                           "p (kPa)", "step", "%.1f", "%d", largest=False),
                f"liquefied at step {self.liquefied_at}" if self.liquefied_at is not None else "no liquefaction"]

    def summary(self, row):
        return (f"gamma {row['shear_strain']:+.5f}, tau {row['shear_stress'] / 1e3:+.2f} kPa, sigma_n "
                f"{row['normal_stress'] / 1e3:.2f} kPa, p {row['p'] / 1e3:.2f} kPa, cycle {row['cycle']:.1f}"
                + (f", liquefied since step {self.liquefied_at}" if self.liquefied_at is not None else ""))

    def micro_points(self, xy, deviatoric, void_ratio):
        """The Gauss point nearest the specimen's centre (the paper's N 390)."""
        centre = xy.mean(axis=0)
        return {"middle": int(np.argmin(np.sum((xy - centre) ** 2, axis=1)))}


def path_length(shear_strain):
    """Accumulated |d gamma| along a response (the parameter that orders a cyclic path)."""
    g = np.asarray(shear_strain, float)
    return np.concatenate([[0.0], np.cumsum(np.abs(np.diff(g)))])


def cyclic_deviations(ms, ref, amplitude_stress):
    """Multiscale single element vs pure-DEM cyclic simple shear.

    Returns dict: ``tau_rms`` (RMS of the shear-stress difference at equal accumulated shear strain,
    relative to ``amplitude_stress``), ``sn_rms`` (the same for the normal stress, relative to the initial
    normal stress), ``turning_strain`` (largest difference of the shear strain at the matching turning
    points, absolute) and the number of turning points compared."""
    lam_m, lam_r = path_length(ms["shear_strain"]), path_length(ref["shear_strain"])
    keep = lam_m <= lam_r[-1] + 1e-12
    tau_r = np.interp(lam_m[keep], lam_r, ref["sxy"])
    sn_r = np.interp(lam_m[keep], lam_r, ref["syy"])
    sn0 = abs(ref["syy"][0])
    tau_rms = float(np.sqrt(np.mean((ms["shear_stress"][keep] - tau_r) ** 2)) / amplitude_stress)
    sn_rms = float(np.sqrt(np.mean((ms["normal_stress"][keep] - sn_r) ** 2)) / sn0)
    tm = np.where(np.diff(ms["reversals"]) > 0)[0] + 1  # the multiscale row that reached the turn
    tr = np.where(np.diff(ref["cycle"]) > 0)[0]          # the reference's last row before it turned
    n = min(len(tm), len(tr))
    gap = float(np.max(np.abs(ms["shear_strain"][tm[:n]] - ref["shear_strain"][tr[:n]]))) if n else float("nan")
    return dict(tau_rms=tau_rms, sn_rms=sn_rms, turning_strain=gap, turning_points=n)


def plot_cyclic(ms, ref, path, title):
    """Fig. 8: (a) shear stress against shear strain loops, (b) the stress path: shear stress against
    the mean stress p of the RVEs (kPa, compression positive), multiscale and (if given) pure DEM."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.8))
    series = [(ms["shear_strain"], ms["shear_stress"], ms["p"], "o-", "multiscale FEM x DEM")]
    if ref is not None:
        series.append((ref["shear_strain"], ref["sxy"], ref["p"], "-", "pure DEM (one RVE)"))
    for g, tau, p, style, label in series:
        ax[0].plot(100 * g, tau / 1e3, style, ms=2, lw=1, label=label)
        ax[1].plot(p / 1e3, tau / 1e3, style, ms=2, lw=1, label=label)
    ax[0].set_xlabel("shear strain (%)")
    ax[0].set_ylabel("shear stress (kPa)")
    ax[1].set_xlabel("mean stress p (kPa, compression positive)")
    ax[1].set_ylabel("shear stress (kPa)")
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    fig.suptitle(title)
    save_figure(fig, path)


def cyclic_report(args, spec, title, reference=False):
    """After a cyclic simple-shear run (rank 0): liquefaction report, loops plot and, with ``reference``,
    the pure-DEM cyclic test of the same RVE under the same control (reference.csv) and the deviations."""
    if MPI.COMM_WORLD.rank != 0:
        return None
    out = os.path.abspath(args.out)
    ms = read_csv(os.path.join(out, "response.csv"))
    ref, dev = None, None
    if reference and not args.no_reference:
        rve = rve_of(args, dim=2, loose=True)
        ref_dir = os.path.join(out, "work", "reference")
        control = (["--constant-volume", "--amplitude", spec.amplitude] if spec.constant_volume
                   else ["--amplitude", spec.amplitude])
        yade_rve("reference", "--rve", rve, "--test", "cyclic-simple-shear", "--pressure", args.pressure,
                 "--cycles", spec.cycles, "--strain-per-step", args.dem_strain_rate, *control, "--out", ref_dir,
                 log=os.path.join(out, "logs", "reference.log"))
        shutil.copyfile(os.path.join(ref_dir, "response.csv"), os.path.join(out, "reference.csv"))
        ref = read_csv(os.path.join(out, "reference.csv"))
        scale = spec.amplitude if not spec.constant_volume else float(np.max(np.abs(ref["sxy"])))
        dev = cyclic_deviations(ms, ref, scale)
        print(f"{title} vs pure DEM: shear stress RMS {100 * dev['tau_rms']:.2f} % of "
              f"{scale / 1e3:.1f} kPa, normal stress RMS {100 * dev['sn_rms']:.2f} % of the initial, "
              f"largest turning-point shear strain difference {100 * dev['turning_strain']:.3f} % "
              f"over {dev['turning_points']} turning points")
    liquefied = np.where(ms["liquefied"] > 0)[0]
    if len(liquefied):
        i = liquefied[0]
        print(f"liquefaction (mean p below {100 * spec.liquefaction_ratio:g} % of its initial "
              f"{ms['p'][0] / 1e3:.1f} kPa) at step {int(ms['step'][i])}, cycle {ms['cycle'][i]:.1f}")
    else:
        print(f"no liquefaction: mean p went from {ms['p'][0] / 1e3:.1f} to {ms['p'][-1] / 1e3:.1f} kPa "
              f"(lowest {ms['p'].min() / 1e3:.1f} kPa) over {ms['cycle'][-1]:.1f} cycles")
    plot_cyclic(ms, ref, os.path.join(out, "response.png"), title)
    return dev
