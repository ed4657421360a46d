"""Accuracy of the single-element multiscale test against the pure-DEM test of its RVE (paper Fig. 3).

Runs demos/single_element.py (1 Q1 element, 4 RVEs of 400 discs, 50 steps of 1e-3, its defaults) and
measures, up to 1, 2, 3 and 5 % axial strain, the RMS deviation of q/p (relative) and the largest
volumetric-strain difference; as a yardstick, the same measures between two pure-DEM runs of the same
RVE whose lateral-stress servos differ only in gain (the reproducibility of the reference itself).

Usage: scripts/py benchmarks/accuracy.py      Writes benchmarks/results/accuracy.csv and accuracy.png.
"""
import json
import os
import shutil
import subprocess
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(ROOT, "benchmarks", "results")


def main():
    from coupling.comparisons.biaxial import deviations
    from yade_rve.file_io import read_csv
    py = os.path.join(ROOT, "scripts", "py")
    with tempfile.TemporaryDirectory() as work:
        out = os.path.join(work, "se")
        subprocess.run([py, os.path.join(ROOT, "demos", "single_element.py"), "--out", out, "--no-micro"],
                       check=True, stdout=subprocess.DEVNULL)
        ms, ref = read_csv(os.path.join(out, "response.csv")), read_csv(os.path.join(out, "reference.csv"))
        # a second reference with a different servo gain: how reproducible is the pure-DEM curve itself?
        code = ("from yade_rve import reference\n"
                "rows = reference.run_biaxial(%r, 1e5, 0.05, servo_gain=20)\nreference.write_csv(rows, %r)\n")
        rve = json.load(open(os.path.join(out, "config.json")))["rve"]
        alt = os.path.join(work, "alt.csv")
        subprocess.run([py, "-c", code % (rve, alt)], check=True, stdout=subprocess.DEVNULL)
        alt = read_csv(alt)
        rows = []
        for strain in (0.01, 0.02, 0.03, 0.05):
            keep = -ms["axial_strain"] <= strain + 1e-9
            rms, dev = deviations({k: v[keep] for k, v in ms.items()}, ref)
            keep = -ref["axial_strain"] <= strain + 1e-9
            rms_r, dev_r = deviations({k: v[keep] for k, v in ref.items()}, alt)
            rows.append(dict(up_to_axial_strain=strain, qp_rms_multiscale_vs_dem=rms, ev_max_multiscale_vs_dem=dev,
                             qp_rms_dem_vs_dem=rms_r, ev_max_dem_vs_dem=dev_r))
            print(", ".join(f"{k} {v:.4g}" for k, v in rows[-1].items()))
        from yade_rve.file_io import write_csv
        write_csv(os.path.join(RESULTS, "accuracy.csv"), rows)
        shutil.copyfile(os.path.join(out, "response.png"), os.path.join(RESULTS, "accuracy.png"))


if __name__ == "__main__":
    main()
