"""Micro output of one RVE state for ParaView and plots (paper Figs. 6 and 9b).

* ``<name>-spheres-00000000.vtk``: discs (radius, in-plane rotation in rad, counter-clockwise positive) or, in 3D,
  spheres (radius, rotation angle in rad);
* ``<name>-intrs-00000000.vtk``: contact-force network as lines between particle centres with
  the normal force magnitude ``force_n`` (N) and shear force magnitude ``force_s``
  (colour/tube by force_n in ParaView to see force chains);
* ``<name>_rose.csv``: contact-normal distribution, 18 bins over [0, pi) (rad), counts and
  summed normal force (in 3D of the normals projected on the x-z plane, z the axial direction);
  ``<name>_rose.png``: its rose diagram (both directions drawn);
* ``<name>_micro.json``: the state's micro descriptors (:func:`homogenise.summary`: void ratio,
  coordination, fabric, rotation, sliding share, stress in Pa, tension positive).
"""
import json
import math
import os

import numpy as np

from .yade_env import O
from . import homogenise
from . import file_io
from .file_io import atomic_write_text

BINS = 18


def rose_data(bins=BINS):
    """(bin edges in rad over [0, pi], contact counts, summed normal force in N) of the current scene."""
    ang, fn = homogenise.contact_normals()
    edges = np.linspace(0, math.pi, bins + 1)
    counts, _ = np.histogram(ang, bins=edges)
    force, _ = np.histogram(ang, bins=edges, weights=fn)
    return edges, counts, force


def write_micro(state_path, out_dir, name):
    """Load ``state_path`` (any YADE format) and write the VTK files and rose diagram of it into ``out_dir``,
    and the state itself as ``<name>.xml.bz2`` (the state format, for opening in YADE)."""
    from yade import export
    from .file_io import atomic_path
    os.makedirs(out_dir, exist_ok=True)
    O.load(str(state_path))
    in_place = os.path.dirname(os.path.abspath(state_path)) == os.path.abspath(out_dir)
    if not str(state_path).endswith(".xml.bz2") or not in_place:
        with atomic_path(os.path.join(out_dir, f"{name}.xml.bz2")) as tmp:
            O.save(tmp)
    vtk = export.VTKExporter(os.path.join(out_dir, name))
    rotation = "b.state.rot()[2]" if homogenise.dimension() == 2 else "b.state.rot().norm()"
    vtk.exportSpheres(what=dict(radius="b.shape.radius", rotation=rotation))
    vtk.exportInteractions(what=dict(force_n="i.phys.normalForce.norm()", force_s="i.phys.shearForce.norm()"))
    edges, counts, force = rose_data()
    lines = ["angle_from_rad,angle_to_rad,contacts,normal_force_N"]
    lines += [f"{a!r},{b!r},{c},{f!r}" for a, b, c, f in zip(edges[:-1], edges[1:], counts, force)]
    atomic_write_text(os.path.join(out_dir, f"{name}_rose.csv"), "\n".join(lines) + "\n")
    plot_rose(edges, counts, os.path.join(out_dir, f"{name}_rose.png"), name)
    summary = homogenise.summary()
    atomic_write_text(os.path.join(out_dir, f"{name}_micro.json"), json.dumps(summary, indent=1))
    return dict(contacts=int(counts.sum()), sliding=summary["sliding"])


def plot_rose(edges, counts, path, title):
    """Polar bar chart of the contact-normal counts, mirrored to the full circle."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    width = edges[1] - edges[0]
    fig = plt.figure(figsize=(3.6, 3.6))
    ax = fig.add_subplot(projection="polar")
    frac = counts / max(counts.sum(), 1)
    for shift in (0.0, math.pi):
        ax.bar(edges[:-1] + shift, frac, width=width, align="edge", color="tab:blue", edgecolor="k", lw=0.4)
    ax.set_title(title, fontsize=9)
    ax.set_yticklabels([])
    file_io.save_figure(fig, path, dpi=100)
