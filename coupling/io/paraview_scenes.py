"""Run by ``pvpython`` (see :mod:`coupling.io.render`): headless renders of a run's last step.

Usage: pvpython paraview_scenes.py OUT_DIR RENDER_DIR [MICRO_NAME ...]
* ``fields_<field>.png``: the deformed specimen (Warp By Vector with the displacement) coloured by the cell
  field, for deviatoric_strain, void_ratio and particle_rotation (the paper's Fig. 5 panels);
* ``force_chains_<name>.png`` for each micro output name (e.g. most_sheared_step40): the RVE's discs in grey
  and the contact force chains as tubes whose colour and radius follow the normal force (Fig. 6).
Imports only ParaView.
"""
import glob
import os
import sys

from paraview.simple import (CellDatatoPointData, ColorBy, CreateView, GetColorTransferFunction, GetScalarBar, Glyph,
                             LegacyVTKReader, Show, Tube, WarpByVector, XDMFReader, SaveScreenshot, Delete)

FIELDS = {"deviatoric_strain": "accumulated deviatoric strain", "void_ratio": "void ratio",
          "particle_rotation": "particle rotation (rad)"}


def label(bar, title):
    bar.Title, bar.ComponentTitle = title, ""
    bar.TitleColor = bar.LabelColor = [0, 0, 0]
    bar.TitleFontSize = bar.LabelFontSize = 14


def view(size, three_d=False):
    v = CreateView("RenderView")
    v.ViewSize = size
    v.OrientationAxesVisibility = 0
    v.Background = [1, 1, 1]
    try:
        v.UseColorPaletteForBackground = 0
    except AttributeError:
        pass
    v.InteractionMode = "3D" if three_d else "2D"
    return v


def oblique(v):
    """An oblique view of a 3D specimen (z up), from the x, -y, z octant."""
    v.CameraPosition, v.CameraFocalPoint, v.CameraViewUp = [1.0, -1.4, 0.9], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]
    v.ResetCamera()


def fields(out, render_dir):
    reader = XDMFReader(FileNames=[os.path.join(out, "fields.xdmf")])
    t = reader.TimestepValues[-1]
    warp = WarpByVector(Input=reader, Vectors=["POINTS", "displacement"])
    warp.UpdatePipeline(t)
    bounds = warp.GetDataInformation().GetBounds()
    three_d = bounds[5] - bounds[4] > 1e-9 * (bounds[1] - bounds[0])
    for field, title in FIELDS.items():
        v = view([700, 900], three_d)
        v.ViewTime = t
        d = Show(warp, v)
        ColorBy(d, ("CELLS", field))
        lut = GetColorTransferFunction(field)
        lut.ApplyPreset("Jet" if field != "particle_rotation" else "Cool to Warm", True)
        lo, hi = warp.CellData[field].GetRange()
        lut.RescaleTransferFunction(lo, hi if hi > lo else lo + 1e-12)
        d.SetScalarBarVisibility(v, True)
        label(GetScalarBar(lut, v), title)
        oblique(v) if three_d else v.ResetCamera()
        SaveScreenshot(os.path.join(render_dir, f"fields_{field}.png"), v, ImageResolution=[700, 900])
        Delete(v)


def force_chains(micro, name, render_dir):
    discs = LegacyVTKReader(FileNames=sorted(glob.glob(os.path.join(micro, f"{name}-spheres-*.vtk")))[-1:])
    chains = LegacyVTKReader(FileNames=sorted(glob.glob(os.path.join(micro, f"{name}-intrs-*.vtk")))[-1:])
    v = view([800, 800])
    glyph = Glyph(Input=discs, GlyphType="Sphere")
    glyph.GlyphType.ThetaResolution, glyph.GlyphType.PhiResolution = 32, 16
    glyph.ScaleArray = ["POINTS", "radius"]
    glyph.ScaleFactor = 2.0  # the sphere source has unit diameter
    glyph.GlyphMode = "All Points"
    gd = Show(glyph, v)
    gd.DiffuseColor = gd.AmbientColor = [0.8, 0.8, 0.8]
    gd.Opacity = 0.25  # the chains run through the discs' centres: see them through the discs
    ColorBy(gd, None)
    tubes = Tube(Input=CellDatatoPointData(Input=chains))
    tubes.Scalars = ["POINTS", "force_n"]
    tubes.VaryRadius = "By Scalar"
    lo, hi = chains.CellData["force_n"].GetRange()
    tubes.Radius = 0.0003
    tubes.RadiusFactor = 8.0
    tubes.NumberofSides = 12
    td = Show(tubes, v)
    ColorBy(td, ("POINTS", "force_n"))
    lut = GetColorTransferFunction("force_n")
    lut.ApplyPreset("Inferno (matplotlib)", True)
    lut.RescaleTransferFunction(lo, hi if hi > lo else lo + 1e-12)
    td.SetScalarBarVisibility(v, True)
    label(GetScalarBar(lut, v), "normal force (N)")
    v.ResetCamera()
    SaveScreenshot(os.path.join(render_dir, f"force_chains_{name}.png"), v, ImageResolution=[800, 800])
    Delete(v)


if __name__ == "__main__":
    out, render_dir, names = sys.argv[1], sys.argv[2], sys.argv[3:]
    os.makedirs(render_dir, exist_ok=True)
    fields(out, render_dir)
    for name in names:
        force_chains(os.path.join(out, "micro"), name, render_dir)
    print("RENDERED", render_dir)
