"""The dolfinx multiscale solver: elastic Newton check, Gauss-point identities, real multiscale runs."""
import json
import os
import re
import subprocess

import numpy as np
import pytest

from conftest import ENV, PY, ROOT, check_one_dataset_per_step, fields_as_read, run_py, shutil_which
from yade_rve.file_io import read_csv


def elastic(check, *element, mpi=0):
    out = run_py(ROOT / "tests" / "elastic_check.py", check, *element, mpi=mpi)
    return json.loads([l for l in out.splitlines() if l.startswith("RESULT ")][-1][7:])


@pytest.fixture(scope="module")
def elastic_runs():
    return elastic("biaxial"), elastic("biaxial", mpi=2)


def _closed_form_holds(r):
    for row in r["rows"]:
        assert row["residual"] < 1e-10
        assert abs(row["lateral"] - row["lateral_exact"]) < 1e-9 * abs(row["lateral_exact"])
        assert abs(row["top"] - row["top_exact"]) < 1e-9 * abs(row["top_exact"])
        # every Gauss point's stress is the closed form's (sxx = -p, syy, no shear): a pointwise check of the
        # homogeneous state (the side's force / height is the applied pressure at any converged state)
        assert row["gp_stress_err"] < 1e-9 * 2e4, row


def test_homogeneous_biaxial_matches_the_closed_form_on_1_and_2_ranks(elastic_runs):
    """Follower side pressure, updated mesh and the objective test double: the homogeneous solution
    (in every element's space) to 1e-9, three steps, serial and partitioned."""
    for r in elastic_runs:
        _closed_form_holds(r)
    assert [x["top"] for x in elastic_runs[0]["rows"]] == pytest.approx([x["top"] for x in elastic_runs[1]["rows"]],
                                                                        rel=1e-10)


def _triaxial_closed_form_holds(r):
    for row in r["rows"]:
        assert row["residual"] < 1e-10
        for k in ("lateral", "szz", "volumetric"):
            assert abs(row[k] - row[k + "_exact"]) < 1e-9 * abs(row[k + "_exact"]), k
        assert row["gp_stress_err"] < 1e-9 * 2e4, row  # sxx = syy = -p, szz, no shear at every Gauss point


def test_homogeneous_triaxial_3d_matches_the_closed_form_on_1_and_2_ranks():
    """3D through the same solver: 8-node bricks (2 x 2 x 2 Gauss points), the follower pressure on four
    faces, the updated mesh: the Hencky closed form to 1e-9 in three steps, serial and on 2 ranks."""
    serial, ranks2 = elastic("triaxial"), elastic("triaxial", mpi=2)
    assert serial["nq"] == 8 and serial["n"] == 2 * 2 * 3 * 8
    for r in (serial, ranks2):
        _triaxial_closed_form_holds(r)
    assert [x["szz"] for x in serial["rows"]] == pytest.approx([x["szz"] for x in ranks2["rows"]], rel=1e-10)


def test_twenty_node_bricks_with_eight_gauss_points():
    """The original authors' element: 20-node serendipity bricks with 2 x 2 x 2 Gauss points (basix 0.5 has
    them); the same closed form."""
    r = elastic("triaxial", "S", 2, 2)
    assert r["nq"] == 8
    _triaxial_closed_form_holds(r)


@pytest.mark.parametrize("element,nq", [(("CG", 2, 4), 9), (("S", 2, 3), 4)])
def test_quadratic_elements_with_matching_rules(element, nq):
    r = elastic("biaxial", *element)
    assert r["nq"] == nq
    _closed_form_holds(r)


@pytest.mark.parametrize("mpi", [0, 2])
def test_quadratic_specimens_move_with_their_edge_nodes(mpi):
    """Eight- and 20-node specimens (the retaining wall, the 3D triaxial test's H20) have degree-2 geometry, so
    the updated mesh follows a quadratic displacement that bulges a side: area (volume) to 1e-12 of the closed
    form.  (On the straight-edged geometry they had before, only the vertices moved: the bulge was lost and
    the area stayed at its unmoved value, 1.6 % under here.)"""
    for name, r in elastic("follow", mpi=mpi).items():
        assert r["degree"] == 2, name
        assert abs(r["measured"] - r["exact"]) < 1e-12 * r["exact"], (name, r)
        assert abs(r["exact"] - r["unmoved"]) > 1e-2 * r["exact"]  # the closed form tells the two apart


def test_rigid_rotation_keeps_the_rotated_prestress_with_zero_residual():
    """A block pre-stressed to diag(-2e5, -1e5) Pa turned by 30 degrees in 10 steps: the first Piola stress
    on the last converged mesh and the follower pressures keep it in equilibrium as a rigid body.  (The
    previous formulation, Cauchy stress and pressures on the last converged mesh, gave 2.7 % stress and
    9 % bottom-force errors here.)"""
    r = elastic("rotation")
    assert max(r["residuals"]) < 1e-10
    assert r["stress_err"] < 1e-9 and r["disp_err"] < 1e-9
    assert np.allclose(r["bottom_force"], r["bottom_force_exact"], rtol=1e-8, atol=1e-6)


def test_a_diverging_iterate_cuts_the_step_and_the_strain_sums_its_substeps():
    """60 % compression in one step: the first iterate (max|dH| = 0.6) fails the iteration without reaching
    the material, the step is cut in two, and the accumulated deviatoric strain is the sum of the two
    sub-steps' increments, each on the configuration it was solved on (closed form)."""
    r = elastic("cuts")
    assert r["cuts"] == 1 and abs(r["axial"] + 0.6) < 1e-12
    assert abs(r["lateral"] - r["lateral_exact"]) < 1e-9
    assert abs(r["acc_dev_min"] - r["acc_dev_expected"]) < 1e-9 * r["acc_dev_expected"]
    assert abs(r["acc_dev_max"] - r["acc_dev_expected"]) < 1e-9 * r["acc_dev_expected"]


def test_gauss_point_ids_stable_across_rank_counts(elastic_runs):
    serial, par = ({(int(c), int(k)): (x, y) for c, k, x, y in r["gps"]} for r in elastic_runs)
    assert len(serial) == 4 * 6 * 4 and set(serial) == set(par)
    assert all(np.allclose(serial[g], par[g], atol=1e-12) for g in serial)
    again = {(int(c), int(k)): (x, y) for c, k, x, y in elastic("biaxial")["gps"]}
    assert again == serial


def cell_stress(path):
    """The cells' Cauchy stress tensors of every step of fields.xdmf as meshio reads it, (steps, cells, 9): xx, xy,
    xz, yx, ... (Pa)."""
    import meshio
    with meshio.xdmf.TimeSeriesReader(str(path)) as reader:
        reader.read_points_cells()
        return np.array([reader.read_data(k)[2]["stress"][0] for k in range(reader.num_steps)])


def demo(script, out, *opts, check=True, mpi=0):
    return run_py(ROOT / "demos" / script, "--out", out, "--overwrite", *opts, check=check, mpi=mpi)


@pytest.fixture(scope="module")
def short_run(tmp_path_factory, cache):
    out = tmp_path_factory.mktemp("short") / "out"
    log = demo("single_element.py", out, "--particles", "60", "--steps", "3", "--strain-per-step", "2e-3",
               "--checkpoint-every", "1", "--no-reference")
    return out, log


@pytest.mark.slow
def test_short_multiscale_run_converges_and_writes_outputs(short_run):
    out, log = short_run
    r = read_csv(out / "response.csv")
    assert list(r["step"]) == [0, 1, 2, 3]
    assert np.all(r["iterations"][1:] >= 1) and np.all(r["residual"][1:] < 1e-3)
    assert np.allclose(r["axial_strain"], [0, -2e-3, -4e-3, -6e-3], atol=1e-12)
    # the lateral pressure reaches the RVEs: their own stress (fields.xdmf, the element's mean over its Gauss
    # points, written from the farm's answers) has sxx = -1e5 within 1 % at every step (response.csv's sxx, the
    # side's force over its height, is the applied pressure at any converged state)
    assert np.all(np.abs(cell_stress(out / "fields.xdmf")[:, :, 0] + 1e5) < 0.01e5)
    assert np.all(np.diff(-r["syy"]) > 0)                           # compression hardens
    assert np.all((r["void_ratio"][1:] > 0.1) & (r["void_ratio"][1:] < 0.4))
    for k in (1, 2, 3):                                             # committed states, one per Gauss point
        ck = out / "checkpoints" / f"step_{k:05d}"
        assert sorted(os.listdir(ck / "states")) == [f"rve_0_{q}.xml.bz2" for q in range(4)]
        assert (ck / "COMPLETE").exists() and (ck / "fem_rank0.npz").exists()
    # the terminal: one line per load step; the Newton iterations in logs/run.log
    assert [line.split(":")[0] for line in log.splitlines() if line.startswith("step ")] == [
        "step 1/3", "step 2/3", "step 3/3"] and "left" in log and "iteration 1: residual" not in log
    run_log = (out / "logs" / "run.log").read_text()
    assert "iteration 1: residual" in run_log and "load step 3/3" in run_log
    # DEM work: the accepted evaluations of each step ran, per RVE, ceil(|dH_yy| / rate) + 1 DEM steps
    # (one for YADE's lag), dH_yy = dh / h of the homogeneous element; every evaluation counts in the total
    timing = json.load(open(out / "timing.json"))
    h = 1 + r["axial_strain"]
    needed = sum(4 * (np.ceil(abs(h[k] - h[k - 1]) / h[k - 1] / 1e-5 - 1e-9) + 1) for k in (1, 2, 3))
    assert abs(timing["dem_steps_needed"] - needed) <= 12, (timing["dem_steps_needed"], needed)
    assert np.all(r["dem_work"][1:] >= 1) and np.all(r["dem_work"][1:] <= 2 * r["iterations"][1:])
    assert timing["dem_work_mean"] == pytest.approx(timing["dem_steps"] / timing["dem_steps_needed"])
    # the machine's CPU time over the run, split (coupling.cpu_time): the documented keys reach timing.json (the
    # reading itself is checked against a busy loop in test_cpu_counters_count_a_busy_core)
    shares = {f"cpu_{k}_share" for k in ("user", "system", "idle", "steal")}
    assert {k for k in timing if k.startswith("cpu_")} == shares
    assert sum(timing[f"cpu_{k}_share"] for k in ("user", "system", "idle", "steal")) == pytest.approx(1)
    assert "DEM work" in log
    cfg = json.load(open(out / "config.json"))
    assert cfg["versions"]["dolfinx"] == "0.5.2" and cfg["options"]["particles"] == 60


@pytest.mark.slow
def test_yade_workers_remove_their_temporary_folders(short_run):
    """``import yade`` makes a folder /tmp/yade-XXXXXX that only YADE's launcher removes; the persistent
    workers, which end with os._exit, remove theirs (yade_rve.yade_env), so runs leave none behind."""
    out, _ = short_run
    logs = sorted((out / "work").glob("rank*/logs/worker_*.log"))
    folders = [re.search(r"its temporary folder (\S+)", p.read_text()).group(1) for p in logs]
    assert logs and all(os.path.basename(f).startswith("yade-") for f in folders), folders
    assert [f for f in folders if os.path.exists(f)] == []


@pytest.mark.slow
def test_pictures_of_the_last_step_are_rendered(short_run):
    """The run ends with ParaView renders (coupling.io.render, pvpython on its own Xvfb): the deformed specimen
    coloured by three cell fields and the force chains of the micro output's RVEs at the last step."""
    import matplotlib.image
    out, log = short_run
    names = {f"fields_{f}.png" for f in ("deviatoric_strain", "void_ratio", "particle_rotation")}
    names |= {f"force_chains_{role}_step3.png" for role in ("least_sheared", "most_sheared", "most_dilated")}
    why = [line for line in log.splitlines() if "pictures rendered" in line]
    assert {p.name for p in (out / "render").glob("*.png")} == names and "rendered 6 pictures" in log, why
    for name in names:
        img = matplotlib.image.imread(out / "render" / name)[..., :3]
        colours = len(np.unique((img.reshape(-1, 3) * 255).astype(int), axis=0))
        assert img.shape[0] >= 700 and colours > 20, (name, img.shape, colours)  # a picture, not a blank frame


def test_each_render_gets_its_own_x_server_and_a_failed_one_is_named():
    """coupling.io.render.display: two at once get different displays (Xvfb -displayfd picks a free one), each
    served by a live Xvfb (its socket accepts a connection) that is stopped on exit; an Xvfb that cannot start raises
    OSError with Xvfb's own message."""
    import socket
    from coupling.io.render import display

    def serving(d):
        with socket.socket(socket.AF_UNIX) as c:
            return c.connect_ex(f"/tmp/.X11-unix/X{d[1:]}") == 0

    xvfb = [shutil_which("Xvfb"), "-screen", "0", "640x480x24", "-nolisten", "tcp"]
    with display(xvfb) as a, display(xvfb) as b:
        assert a != b and serving(a) and serving(b)
    assert not serving(a) and not serving(b)
    with pytest.raises(OSError, match="Xvfb did not start.*nosuchoption"):
        with display(xvfb + ["-nosuchoption"]):
            pass


def test_fields_xdmf_is_one_dataset_per_step(short_run):
    out, _ = short_run
    check_one_dataset_per_step(out / "fields.xdmf", "quad", 1, [0.0, 1.0, 2.0, 3.0])


@pytest.mark.slow
@pytest.mark.parametrize("dim", [2, 3])
def test_batch_backend_matches_persistent(tmp_path, cache, dim):
    """yade-batch jobs, persistent workers forking their trials (default), restoring scene strings and holding
    compact states agree
    (2D discs, two steps; 3D: eight 100-sphere RVEs in one brick, one step, as yade-batch costs about 9 s per
    iteration there).  Restored 3D scenes continue from a copy that differs at round-off, which the 3D
    packing amplifies (measured 3e-8 in the second step): 1e-6 for them."""
    runs = {}
    size = ["--particles", "60", "--steps", "2"] if dim == 2 else ["--dim", "3", "--particles", "100", "--steps", "1",
                                                                    "--rtol", "1e-2"]
    for name, opts in (("fork", []), ("batch", ["--backend", "batch"]), ("restore", ["--trials", "restore"]),
                       ("compact", ["--trials", "compact"])):
        demo("single_element.py", tmp_path / name, *size, "--strain-per-step",
             "2e-3", "--no-reference", "--no-micro", "--checkpoint-every", "0", *opts)
        runs[name] = read_csv(tmp_path / name / "response.csv")
    if dim == 2:  # --continuation off: every iteration restarts the RVEs from their converged states (as every
        # step's first evaluation does in the runs above), and each farm's restarts against the fork workers
        demo("single_element.py", tmp_path / "fork-off", *size, "--strain-per-step", "2e-3", "--no-reference",
             "--no-micro", "--checkpoint-every", "0", "--continuation", "off")
        off = read_csv(tmp_path / "fork-off" / "response.csv")
        assert off["iterations"][1:].min() >= 2
        # continued evaluations re-run a quarter of the step's DEM path where the fork workers hold its branch
        # point; the restore trials and yade-batch jobs run it from the converged states (the same answers)
        assert np.all(runs["fork"]["dem_work"][1:] < 0.7 * off["dem_work"][1:])
        assert not np.allclose(off["sxx"], runs["fork"]["sxx"], rtol=1e-9)  # another path: the comparison can fail
        for name, opts in (("batch-off", ["--backend", "batch"]), ("restore-off", ["--trials", "restore"])):
            # every iteration of the step a restart (one step: yade-batch costs about 10 s an iteration)
            demo("single_element.py", tmp_path / name, *size, "--steps", "1", "--strain-per-step", "2e-3",
                 "--no-reference", "--no-micro", "--checkpoint-every", "0", "--continuation", "off", *opts)
            other = read_csv(tmp_path / name / "response.csv")
            for col in other:
                if col != "wall_seconds":
                    assert np.allclose(off[col][:2], other[col], rtol=1e-9, atol=1e-12, equal_nan=True), (name, col)
    for other in ("batch", "restore", "compact"):
        tol = 1e-6 if dim == 3 and other in ("restore", "compact") else 1e-9
        for col in runs["fork"]:  # (continued: only the fork workers save DEM work)
            if col not in ("wall_seconds", "dem_work"):
                assert np.allclose(runs["fork"][col], runs[other][col], rtol=tol, atol=1e-12, equal_nan=True), \
                    (other, col)


@pytest.mark.slow
@pytest.mark.parametrize("opts", [[], ["--secant-tangent", "0.1"]], ids=["default", "secant"])
def test_single_element_matches_pure_dem(tmp_path, cache, opts):
    """The floor: to 3 % axial strain, past the peak, q/p RMS <= 2 % and volumetric strain within 0.1 %
    of the independent pure-DEM biaxial run of the same 400-disc RVE (shear stress servoed to zero); also with the
    secant-scaled tangent (--secant-tangent, off by default: it changes the iterations, not the answer's floor)."""
    log = demo("single_element.py", tmp_path / "se", "--steps", "30", "--strain-per-step", "1e-3", *opts)
    ms, ref = read_csv(tmp_path / "se" / "response.csv"), read_csv(tmp_path / "se" / "reference.csv")
    from coupling.comparisons.biaxial import deviations
    rms, dev_ev = deviations(ms, ref)
    assert rms < 0.02 and dev_ev < 0.001, (rms, dev_ev)
    assert "q/p RMS deviation" in log and (tmp_path / "se" / "response.png").stat().st_size > 10000


@pytest.mark.parametrize("opts,name", [(["--particles", "5"], "--particles"), (["--backend", "foo"], "--backend"),
                                       (["--mesh", "0", "2"], "--mesh"), (["--pressure", "-1"], "--pressure"),
                                       (["--steps", "0"], "--steps"), (["--tail", "0"], "--tail"),
                                       (["--continuation", "0"], "--continuation"),
                                       (["--relax", "1e-3", "--continuation", "on"], "--continuation"),
                                       (["--branch-distance", "0"], "--branch-distance"),
                                       (["--extrapolation", "1.5"], "--extrapolation"),
                                       (["--carry-relaxation", "0.5"], "--carry-relaxation"),
                                       (["--secant-tangent", "1.5"], "--secant-tangent"),
                                       (["--rt", "1e-3"], "--rt"), (["--pap"], "--pap")])
def test_bad_options_exit_2_naming_the_input(tmp_path, opts, name):
    p = subprocess.run([PY, str(ROOT / "demos" / "biaxial.py"), "--out", str(tmp_path / "o"), *opts],
                       capture_output=True, text=True, env=ENV, timeout=120)
    assert p.returncode == 2 and name in p.stderr and not (tmp_path / "o").exists()


def test_bad_rve_files_exit_2_before_any_computation(tmp_path, small_rve):
    good = open(small_rve, "rb").read()
    cases = {"missing.xml.bz2": None, "truncated.xml.bz2": good[: len(good) // 2],
             "notyade.xml.bz2": __import__("bz2").compress(b"<html>not a scene</html>" * 100)}
    for name, data in cases.items():
        path = tmp_path / name
        if data is not None:
            path.write_bytes(data)
            path.with_suffix("").with_suffix(".json").write_text("{}")
        p = subprocess.run([PY, str(ROOT / "demos" / "biaxial.py"), "--out", str(tmp_path / "o"), "--rve", str(path)],
                           capture_output=True, text=True, env=ENV, timeout=120)
        assert p.returncode == 2 and "--rve" in p.stderr and name in p.stderr, (name, p.stderr)
        assert not (tmp_path / "o").exists()


def test_unwritable_output_folder_exits_2(tmp_path):
    p = subprocess.run([PY, str(ROOT / "demos" / "biaxial.py"), "--out", "/proc/femxdem/out"],
                       capture_output=True, text=True, env=ENV, timeout=120)
    assert p.returncode == 2 and "--out" in p.stderr


def test_existing_output_is_not_overwritten(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "response.csv").write_text("precious\n")
    p = subprocess.run([PY, str(ROOT / "demos" / "biaxial.py"), "--out", str(out)], capture_output=True,
                       text=True, env=ENV, timeout=120)
    assert p.returncode == 2 and "--overwrite" in p.stderr
    assert (out / "response.csv").read_text() == "precious\n"


def test_output_path_that_is_a_file_exits_2_and_keeps_it(tmp_path):
    out = tmp_path / "o"
    out.write_text("precious\n")
    p = subprocess.run([PY, str(ROOT / "demos" / "biaxial.py"), "--out", str(out), "--overwrite"],
                       capture_output=True, text=True, env=ENV, timeout=120)
    assert p.returncode == 2 and "--out" in p.stderr and "not a folder" in p.stderr
    assert out.read_text() == "precious\n"


def test_overwrite_empties_the_output_folder_and_keeps_it(tmp_path, cache):
    """--overwrite empties the output folder and keeps the folder itself.  The Docker image's command writes to
    its /work/out volume, a mount point, which cannot be removed: removing the folder (as --overwrite did)
    made the image's main job fail with EBUSY before step 1.  Here the folder is a bind mount where mounting
    is permitted (root), else a plain folder whose inode must survive; a link inside it is removed, not
    followed."""
    out, volume, outside = tmp_path / "out", tmp_path / "volume", tmp_path / "outside"
    for d in (out, volume, outside):
        d.mkdir()
    (outside / "keep.txt").write_text("keep\n")
    mounted = subprocess.run(["mount", "--bind", str(volume), str(out)], capture_output=True).returncode == 0
    try:
        (out / "old.txt").write_text("old\n")
        (out / "old").mkdir()
        (out / "old" / "f.txt").write_text("x\n")
        (out / "link").symlink_to(outside)
        inode = os.stat(out).st_ino
        demo("single_element.py", out, "--particles", "60", "--steps", "1", "--no-reference", "--no-micro",
             "--no-render")
        assert os.stat(out).st_ino == inode
        if mounted:  # (os.path.ismount cannot see a bind mount within one file system)
            assert str(out) in [l.split()[4] for l in open("/proc/self/mountinfo")]
        assert not any(os.path.lexists(out / n) for n in ("old.txt", "old", "link"))
        assert (outside / "keep.txt").read_text() == "keep\n"
        assert len(read_csv(out / "response.csv")["step"]) == 2  # the new run: step 0 and step 1
    finally:
        if mounted:
            subprocess.run(["umount", str(out)], check=True)


def test_a_writable_output_folder_in_a_read_only_parent_is_used(tmp_path, cache):
    """The Docker image run as the user (``docker run -u UID:GID``): the /work/out volume is writable, its parent
    /work is not.  The run needs only the output folder itself (the check asked for a writable parent and
    exited 2).  Here: a read-only bind mount as the parent, a writable folder bound onto the output folder
    inside it (skipped where mounting is not permitted)."""
    parent, writable = tmp_path / "parent", tmp_path / "writable"
    out = parent / "out"
    out.mkdir(parents=True)
    writable.mkdir()
    mounts = []
    try:
        for cmd in (["mount", "--bind", str(parent), str(parent)],
                    ["mount", "-o", "remount,bind,ro", str(parent)],
                    ["mount", "--bind", str(writable), str(out)]):
            if subprocess.run(cmd, capture_output=True).returncode != 0:
                pytest.skip(f"{' '.join(cmd)} is not permitted here")
            if cmd[1] == "--bind":
                mounts.append(cmd[-1])
        assert not os.access(parent, os.W_OK) and os.access(out, os.W_OK)
        demo("single_element.py", out, "--particles", "60", "--steps", "1", "--no-reference", "--no-micro",
             "--no-render")
        assert len(read_csv(writable / "response.csv")["step"]) == 2
    finally:
        for m in reversed(mounts):
            subprocess.run(["umount", m], check=True)


def test_the_rve_cache_falls_back_to_the_temporary_folder_without_a_writable_home(monkeypatch, tmp_path):
    """``docker run -u`` gives a user with no home folder: the prepared RVEs go to the temporary folder instead,
    into a folder of the user's alone (one that others can write, as a planted one, is an error); a
    $FEMXDEM_CACHE that cannot be made is an error naming it."""
    import tempfile
    from coupling.rve_files import cache_dir
    monkeypatch.delenv("FEMXDEM_CACHE", raising=False)
    monkeypatch.setenv("HOME", "/proc/femxdem-home")  # (not writable, even by root)
    d = cache_dir()
    assert d == os.path.join(tempfile.gettempdir(), f"femxdem-cache-{os.getuid()}") and os.path.isdir(d)
    monkeypatch.setenv("FEMXDEM_CACHE", "/proc/femxdem-cache")
    with pytest.raises(RuntimeError, match="FEMXDEM_CACHE=/proc/femxdem-cache"):
        cache_dir()
    monkeypatch.delenv("FEMXDEM_CACHE")
    monkeypatch.setattr(tempfile, "gettempdir", lambda: str(tmp_path))
    planted = tmp_path / f"femxdem-cache-{os.getuid()}"
    planted.mkdir(mode=0o777)
    planted.chmod(0o777)  # as another user could plant it in a shared /tmp
    with pytest.raises(RuntimeError, match="not a folder of this user's alone"):
        cache_dir()


def test_ranks_checking_options_late_still_start(tmp_path):
    """Rank 0 fills --out while rank 1 still checks the options: both start (one verdict for all)."""
    p = subprocess.run([shutil_which("mpirun"), "-n", "2", "--oversubscribe", PY,
                        str(ROOT / "tests" / "mpi_start_check.py"), "late", str(tmp_path / "o")],
                       capture_output=True, text=True, env=ENV, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "rank 0 started" in p.stdout and "rank 1 started" in p.stdout


def test_an_exception_on_one_rank_ends_the_job(tmp_path):
    """An uncaught exception on rank 1 only aborts the 2-rank job (it used to hang at exit)."""
    p = subprocess.run([shutil_which("mpirun"), "-n", "2", "--oversubscribe", PY,
                        str(ROOT / "tests" / "mpi_start_check.py"), "raise", str(tmp_path / "o")],
                       capture_output=True, text=True, env=ENV, timeout=120)
    assert p.returncode != 0 and "rank 1 fails alone" in p.stdout + p.stderr
    assert "rank 0 started" not in p.stdout


def same_response(a, b):
    """Every response column of runs on different rank counts to 1e-8 (residual and correction, ratios of the
    norms of nearly cancelling vectors: 1e-6); the wall time not compared."""
    assert set(a) == set(b)
    for col in a:
        if col != "wall_seconds":
            tol = 1e-6 if col in ("residual", "correction") else 1e-8
            assert np.allclose(a[col], b[col], rtol=tol, atol=1e-12, equal_nan=True), col


def same_fields(serial, parallel, cell_type=None):
    """Two fields.xdmf files: the same mesh, steps and fields (1e-8)."""
    (f1, _), (f2, _) = fields_as_read(serial), fields_as_read(parallel)
    assert np.array_equal(f1["points"], f2["points"]) and len(f1["steps"]) == len(f2["steps"]) == 3
    assert cell_type is None or f1["cell_type"] == f2["cell_type"] == cell_type
    for (t1, p1, c1), (t2, p2, c2) in zip(f1["steps"], f2["steps"]):
        assert t1 == t2 and np.allclose(p1["displacement"], p2["displacement"], rtol=1e-8, atol=1e-15)
        for name in c1:
            assert np.allclose(c1[name][0], c2[name][0], rtol=1e-8, atol=1e-12), name


@pytest.mark.slow
def test_two_and_four_ranks_give_the_serial_response(tmp_path, cache):
    """The biaxial specimen of 2 x 2 elements on 1, 2 and 4 MPI ranks (4: one element each, oversubscribed):
    the serial response through two steps, each RVE's state checkpointed once, one fields.xdmf."""
    for n in (1, 2, 4):
        demo("biaxial.py", tmp_path / f"r{n}", "--mesh", "2", "2", "--particles", "60", "--steps", "2",
             "--no-reference", "--no-render", "--checkpoint-every", "2", mpi=n)
    serial = read_csv(tmp_path / "r1" / "response.csv")
    for n in (2, 4):
        assert len(os.listdir(tmp_path / f"r{n}" / "checkpoints" / "step_00002" / "states")) == 16, n
        same_fields(tmp_path / "r1" / "fields.xdmf", tmp_path / f"r{n}" / "fields.xdmf")
        same_response(serial, read_csv(tmp_path / f"r{n}" / "response.csv"))


@pytest.mark.slow
def test_the_same_run_repeats_exactly(tmp_path, cache):
    """RVE migrations between workers follow DEM step counts, not timings: a run repeats bit for bit."""
    opts = ("--particles", 60, "--steps", 6, "--strain-per-step", 2e-3, "--no-reference", "--no-micro")
    for name in ("a", "b"):
        demo("single_element.py", tmp_path / name, *opts)
    a, b = read_csv(tmp_path / "a" / "response.csv"), read_csv(tmp_path / "b" / "response.csv")
    for col in a:
        if col != "wall_seconds":
            assert np.array_equal(a[col], b[col], equal_nan=True), col


# -- 3D -------------------------------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("element,cell_type", [("H8", "hexahedron"), ("H20", "hexahedron27")])
def test_rough_triaxial_3d_runs_and_writes_hexahedral_fields(tmp_path, cache, element, cell_type):
    """demos/triaxial.py on 2 x 2 x 3 bricks of 100-sphere RVEs, 3 steps: every output a user opens, the
    rough ends (no lateral motion of the platens) making the specimen bulge at mid-height.  The 20-node
    bricks' fields are 27-node cells (their degree-2 geometry), which ParaView reads curved: the warped
    volume, from VTK's own shape functions, is the solver's (its volumetric strain) to 1e-9."""
    out = tmp_path / "tx"
    log = demo("triaxial.py", out, "--mesh", 2, 2, 3, "--particles", 100, "--steps", 3, "--strain-per-step", 2e-3,
               "--element", element, "--no-render")
    assert "2 x 2 x 3 elements, 100-sphere RVEs" in log
    r = read_csv(out / "response.csv")
    assert np.allclose(r["axial_strain"], [0, -2e-3, -4e-3, -6e-3], atol=1e-12)
    assert np.all(r["q"][1:] > 0.5 * r["p"][1:])   # sheared (rough platens: sxx in response.csv is the applied -1e5)
    check_one_dataset_per_step(out / "fields.xdmf", cell_type, 12, [0.0, 1.0, 2.0, 3.0])
    ms, pv = fields_as_read(out / "fields.xdmf")
    x, u = ms["points"], ms["steps"][-1][1]["displacement"]
    radial = lambda sel: np.abs((x[sel, 0] - 0.025) * u[sel, 0] + (x[sel, 1] - 0.025) * u[sel, 1]).max()  # noqa: E731
    ends = np.isclose(x[:, 2], 0) | np.isclose(x[:, 2], 0.1)
    middle = np.isclose(x[:, 2], 0.1 / 3) | np.isclose(x[:, 2], 0.2 / 3)
    assert radial(ends) < 1e-12 and radial(middle) > 1e-6
    volume = 0.05 * 0.05 * 0.1 * (1 + r["volumetric_strain"][-1])
    assert abs(pv["size"] - volume) < 1e-9 * volume, (pv["size"], volume)
    micro = {p.name for p in (out / "micro").glob("*_micro.json")}
    assert {"most_sheared_step3_micro.json", "least_sheared_step1_micro.json"} <= micro
    assert json.load(open(out / "micro" / "most_sheared_step3_micro.json"))["dim"] == 3


@pytest.mark.slow
def test_3d_single_element_matches_pure_dem(tmp_path, cache):
    """One brick of eight 1000-sphere RVEs between smooth platens against the pure-DEM triaxial test of the
    same RVE, to the peak (0.35 %) plus 1 % of axial strain: q/p RMS 1.7 %, volumetric strain 0.03 %
    (measured); floors 2 % and 0.1 %."""
    from coupling.comparisons.biaxial import deviations
    out = tmp_path / "se3"
    log = demo("single_element.py", out, "--dim", 3, "--steps", 13, "--strain-per-step", 1e-3, "--no-micro")
    assert "1 x 1 x 1 elements, 1000-sphere RVEs" in log
    ms, ref = read_csv(out / "response.csv"), read_csv(out / "reference.csv")
    qp = ref["q"] / ref["p"]
    assert 0.002 < -ref["axial_strain"][np.argmax(qp)] < 0.005   # the peak, as measured
    rms, dev_ev = deviations(ms, ref)
    assert rms < 0.02 and dev_ev < 0.001, (rms, dev_ev)


def test_3d_bad_inputs_exit_2_before_any_yade_process(tmp_path, cache):
    """--dim other than 2 or 3, a 2D mesh for 3D, a 3D RVE on a 2D problem: exit 2 naming the input."""
    cases = [(["single_element.py", "--dim", "4"], "--dim"), (["triaxial.py", "--mesh", "2", "2"], "--mesh"),
             (["single_element.py", "--dim", "3", "--mesh", "1", "1"], "--mesh")]
    for args, name in cases:
        p = subprocess.run([PY, str(ROOT / "demos" / args[0]), "--out", str(tmp_path / "o"), *args[1:]],
                           capture_output=True, text=True, env=ENV, timeout=120)
        assert p.returncode == 2 and name in p.stderr and not (tmp_path / "o").exists(), (args, p.stderr)
    rve3 = tmp_path / "s.xml.bz2"  # a 3D RVE given to the 2D biaxial demo
    run_py("-m", "yade_rve", "prepare", "--dim", 3, "--particles", 100, "--out", rve3)
    p = subprocess.run([PY, str(ROOT / "demos" / "biaxial.py"), "--out", str(tmp_path / "o"), "--rve", str(rve3)],
                       capture_output=True, text=True, env=ENV, timeout=120)
    assert p.returncode == 2 and "3D RVE" in p.stderr and not (tmp_path / "o").exists(), p.stderr


@pytest.mark.slow
def test_two_and_four_ranks_give_the_serial_3d_response(tmp_path, cache):
    """The rough-ended triaxial test on 2 x 2 x 2 bricks (64 sphere RVEs) on 1, 2 and 4 MPI ranks (4:
    oversubscribed): the serial response through two steps and one hexahedral fields.xdmf."""
    for n in (1, 2, 4):
        demo("triaxial.py", tmp_path / f"r{n}", "--mesh", 2, 2, 2, "--particles", 100, "--steps", 2, "--no-micro",
             "--no-render", "--checkpoint-every", 2, mpi=n)
    serial = read_csv(tmp_path / "r1" / "response.csv")
    for n in (2, 4):
        assert len(os.listdir(tmp_path / f"r{n}" / "checkpoints" / "step_00002" / "states")) == 64, n
        same_fields(tmp_path / "r1" / "fields.xdmf", tmp_path / f"r{n}" / "fields.xdmf", "hexahedron")
        same_response(serial, read_csv(tmp_path / f"r{n}" / "response.csv"))


# -- heterogeneous RVE fields ------------------------------------------------------------------------------

def test_continuation_option_counts_the_restarts_before_the_continued_evaluations():
    from coupling.newton import continue_after
    assert [continue_after(c) for c in ("off", "on", "1", "3")] == [None, 1, 1, 3]
    for bad in ("0", "-2", "2.5", "x", ""):
        with pytest.raises(ValueError, match="continuation"):
            continue_after(bad)


def test_newton_floor_needs_a_stalled_small_residual_and_a_converged_displacement():
    from coupling.newton import NewtonOptions, at_floor
    o = NewtonOptions(rtol=1e-2, utol=3e-2, floor_factor=3.0)
    assert at_floor([1.30e-2, 1.28e-2], 1e-2, o)             # stalled, below 3 rtol, displacement converged
    assert not at_floor([2.0e-2, 1.28e-2], 1e-2, o)          # still falling (by 36 %)
    assert not at_floor([1.30e-2, 1.28e-2], 5e-2, o)         # the displacement still moves
    assert not at_floor([3.2e-2, 3.1e-2], 1e-2, o)           # stalled above 3 rtol: a failure, not noise
    assert not at_floor([1.28e-2], 1e-2, o)                  # one residual says nothing about a stall
    assert not at_floor([1.30e-2, 1.28e-2], 1e-2, NewtonOptions(rtol=1e-2, floor_factor=0))


class _LinearSystem:
    """A NewtonLoop system (FEM-side test double): a linear response A du = f per load step, with a "tangent"
    ``stiff`` x A too stiff, like the Eq. 5 tangent of a yielding RVE, and a drive ``sense`` per step."""

    def __init__(self, stiff):
        self.A = np.array([[3.0, 1.0], [1.0, 2.0]])
        self.K = stiff * self.A
        self.f = np.array([1.0, -0.5])
        self.sense, self.step_count, self.relaxation_prev = 1.0, 0, 1.0
        self.du = self.ddu = np.zeros(2)

    def start(self, fraction):
        self.du = np.zeros(2)

    def steady(self, fraction):
        return self.step_count > 0 and self.sense == self.last_sense

    def residual(self):
        self.r = self.sense * self.f - self.A @ self.du
        return float(np.linalg.norm(self.r) / np.linalg.norm(self.f))

    def solve_correction(self):
        self.ddu = np.linalg.solve(self.K, self.r)
        return self.ddu.copy()

    def correction_size(self, omega, fraction):
        return float(omega * np.linalg.norm(self.ddu) / max(np.linalg.norm(self.du + omega * self.ddu), 1e-30))

    def apply_correction(self, omega, fraction):
        size = self.correction_size(omega, fraction)
        self.du = self.du + omega * self.ddu
        return size

    def evaluate(self, continued=False):
        return "linear"

    def converged(self, fraction):
        self.last_sense = self.sense

    def accept(self):
        pass

    def revert(self):
        pass


def test_a_steady_step_starts_relaxed_by_the_step_befores_first_aitken_factor():
    """With --carry-relaxation c, a step driven like the one before relaxes its first correction by the first
    Aitken factor of that step (clipped to [1, c]).  For a linear response with a tangent twice too stiff the
    Aitken factor is 2 exactly: the next step then converges in one correction instead of two, a cap of 1.5
    leaves a quarter of the error after it, and a reversal of the drive starts unrelaxed again."""
    from coupling.newton import NewtonLoop, NewtonOptions

    def evaluations(carry, senses=(1.0, 1.0)):
        system = _LinearSystem(stiff=2.0)
        loop = NewtonLoop(system, NewtonOptions(rtol=1e-9, utol=1e-9, predictor=False, carry_relaxation=carry),
                          lambda *a, **k: None)
        out = []
        for sense in senses:
            system.sense = sense
            out.append(loop.step().iterations)
            assert np.allclose(system.A @ system.du, sense * system.f, rtol=1e-9)
        return out, system.relaxation_prev

    assert evaluations(0.0) == ([2, 2], pytest.approx(2.0))  # the first Aitken factor: 2 (kept, not used)
    assert evaluations(2.0) == ([2, 1], pytest.approx(2.0))  # the second step's first correction is exact
    assert evaluations(5.0) == ([2, 1], pytest.approx(2.0))  # (the cap only clips)
    assert evaluations(1.5)[0] == [2, 2]        # 1.5: a quarter of the error left, then Aitken
    assert evaluations(2.0, senses=(1.0, -1.0))[0] == [2, 2]   # a reversal: not steady, unrelaxed


def test_background_work_overlaps_and_its_failure_reaches_the_caller():
    """run()'s pictures render in a Background thread while the pure-DEM comparison runs: the two overlap, and
    a failure in the thread is raised by join() in the caller, not lost."""
    import threading
    from coupling.run import Background
    caller_went_on, seen = threading.Event(), []
    # the job waits for the caller to go on past Background(): run in place, it would time out instead
    job = Background(lambda: seen.append(caller_went_on.wait(timeout=30)))
    caller_went_on.set()
    job.join()
    assert seen == [True]

    def fails():
        raise OSError("no display")
    with pytest.raises(OSError, match="no display"):
        Background(fails).join()


def test_rve_field_assignment_depends_on_the_gauss_point_alone():
    """The packing of a Gauss point is drawn from (field seed, cell, point): the same for any partition or
    order of the Gauss points, spread over all packings, and another field seed gives another field."""
    from coupling.rve_field import assignment, field_states
    gps = np.array([(c, k) for c in range(50) for k in range(4)])
    a = assignment(gps, 4, 1)
    order = np.random.default_rng(0).permutation(len(gps))
    assert np.array_equal(assignment(gps[order], 4, 1), a[order])
    assert set(a) == {0, 1, 2, 3} and np.bincount(a).min() > 30
    assert not np.array_equal(assignment(gps, 4, 2), a)
    states = field_states(gps[:3], ["a", "b", "c", "d"], 1)
    assert [states[tuple(g)] for g in gps[:3]] == [["a", "b", "c", "d"][i] for i in a[:3]]


def test_a_users_own_scene_without_summary_runs(tmp_path, small_rve):
    """--rve with a YADE scene that yade_rve prepare did not write (no json beside it): its summary is
    computed (once, cached by content) and the run goes on with the scene's own micro state."""
    import shutil
    own = tmp_path / "own" / "my_packing.xml.bz2"
    own.parent.mkdir()
    shutil.copy(small_rve, own)
    demo("single_element.py", tmp_path / "o", "--rve", own, "--steps", 1, "--strain-per-step", 2e-3,
         "--no-reference", "--no-micro", "--checkpoint-every", 0)
    assert sorted(p.name for p in own.parent.iterdir()) == ["my_packing.xml.bz2"]   # nothing written beside it
    r = read_csv(tmp_path / "o" / "response.csv")
    prepared = json.load(open(str(small_rve)[: -len(".xml.bz2")] + ".json"))
    assert abs(r["void_ratio"][0] - prepared["void_ratio"]) < 1e-9 and r["q"][1] > r["q"][0]


def test_checkpoint_policy_keeps_unscheduled_checkpoints_within_its_budget():
    """Policy.affordable (the checkpoint before a step is cut): by default only once 20 x the last
    checkpoint's cost has passed since it (within 5 % of the run), always with a forced step interval, never
    with --checkpoint-every 0; a scheduled checkpoint by wall time waits for the minutes as well."""
    from mpi4py import MPI
    from coupling.io.checkpoint import Policy
    now = [0.0]
    policy = Policy(None, 10.0, 4, 2, MPI.COMM_SELF)  # first estimate: 4 states x 0.35 s / 2 writers = 0.7 s
    policy.clock = lambda: now[0]
    policy.since = 0.0
    now[0] = 13.9
    assert not policy.affordable()
    now[0] = 14.1
    assert policy.affordable() and not policy.due(5, False)  # (the schedule waits for its 10 minutes)
    policy.done(2.0)  # a checkpoint of 2 s at 14.1 s
    now[0] = 14.1 + 39.9
    assert not policy.affordable()
    now[0] = 14.1 + 40.1
    assert policy.affordable()
    for every, expected in ((4, True), (0, False)):
        p = Policy(every, 10.0, 4, 2, MPI.COMM_SELF)
        p.clock = lambda: 0.0
        assert p.affordable() is expected


def test_the_predictor_extrapolates_only_along_a_steady_drive():
    """The predictor's weights on the last two converged increments (du_prev, du_prev2): the last one scaled
    to this step's prescribed increments; with --extrapolation a, plus a x the change between the two, and only
    where the two steps before were driven in this step's direction and sense (closed forms)."""
    from types import SimpleNamespace
    from coupling.newton import NewtonOptions
    from coupling.solver import MultiscaleSolver

    def solver(a, drive, prev, prev2):
        s = SimpleNamespace(du_prev=np.ones(3), du_prev2=np.ones(3), drive_prev=np.array(prev),
                            drive_prev2=None if prev2 is None else np.array(prev2), frac_prev=1.0,
                            options=NewtonOptions(extrapolation=a),
                            dirichlet=SimpleNamespace(drive=lambda f: f * np.array(drive)))
        s._drives = lambda f: MultiscaleSolver._drives(s, f)
        return s

    def weights(a, drive, prev, prev2, fraction=1.0):
        return MultiscaleSolver.predictor_weights(solver(a, drive, prev, prev2), fraction)

    def steady(drive, prev, fraction=1.0):  # (the carried relaxation's test of the same drive)
        return MultiscaleSolver.steady(solver(0.0, drive, prev, None), fraction)
    assert steady([-1e-3, 0.0], [-1e-3, 0.0]) and steady([-1e-3, 0.0], [-1e-3, 0.0], fraction=0.5)
    assert not steady([1e-3, 0.0], [-1e-3, 0.0]) and not steady([-1e-3, 0.0], [-1e-3, 1e-3])
    steady = ([-1e-3, 0.0], [-1e-3, 0.0], [-1e-3, 0.0])
    assert weights(0.0, *steady) == (1.0, 0.0)                              # the last increment alone
    assert np.allclose(weights(0.5, *steady), (1.5, -0.5))                  # du1 + 0.5 (du1 - du2)
    assert np.allclose(weights(0.5, *steady, fraction=0.5), (0.75, -0.25))  # a cut step: both scaled by 1/2
    assert np.allclose(weights(0.5, [-1e-3, 0.0], [-5e-4, 0.0], [-1e-3, 0.0]), (3.0, -0.5))  # after a cut
    assert weights(0.5, [1e-3, 0.0], [-1e-3, 0.0], [-1e-3, 0.0]) == (-1.0, 0.0)  # a reversal: no extrapolation
    assert weights(0.5, [-1e-3, 0.0], [-1e-3, 0.0], [1e-3, 0.0]) == (1.0, 0.0)   # the step after one
    assert weights(0.5, [-1e-3, 0.0], [-1e-3, 0.0], [-1e-3, 1e-3]) == (1.0, 0.0)  # another direction before
    assert weights(0.5, [-1e-3, 0.0], [1e-3, 0.0], [-1e-3, 0.0]) == (-1.0, 0.0)   # the last step reversed
    assert weights(0.5, [-1e-3, 0.0], [-1e-3, 1e-3], [-1e-3, 0.0]) == (0.5, 0.0)  # the last step another way
    assert weights(0.5, [-1e-3, 0.0], [-1e-3, 0.0], None) == (1.0, 0.0)    # the first steps: one increment
    assert weights(0.5, [], [], []) == (0.0, 0.0)                          # nothing prescribed: no predictor


def test_cpu_shares_of_the_machine_from_proc_stat_lines(tmp_path):
    """coupling.cpu_time reads Linux's /proc/stat "cpu" line and splits the time between two readings."""
    from coupling.cpu_time import cpu_counters, cpu_shares
    stat = tmp_path / "stat"
    stat.write_text("cpu  100 0 50 800 0 0 0 50 0 0\ncpu0 50 0 25 400 0 0 0 25 0 0\n")
    before = cpu_counters(str(stat))
    assert before == dict(user=100, nice=0, system=50, idle=800, iowait=0, irq=0, softirq=0, steal=50)
    stat.write_text("cpu  280 20 140 1390 10 5 5 150 0 0\n")  # +200 user, +100 kernel, +600 idle, +100 steal
    shares = cpu_shares(before, cpu_counters(str(stat)))
    assert shares == pytest.approx(dict(user=0.2, system=0.1, idle=0.6, steal=0.1))
    assert cpu_shares(before, before) == {} and cpu_shares(None, before) == {}
    stat.write_text("intr 1 2 3\n")
    assert cpu_counters(str(stat)) is None and cpu_counters(str(tmp_path / "missing")) is None


def test_cpu_counters_count_a_busy_core():
    """The real /proc/stat: half a second of this process's busy loop shows as at least a quarter second of
    user and kernel time of the machine (the rest of the machine only adds to it; steal could take some)."""
    import time
    from coupling.cpu_time import cpu_counters
    before = cpu_counters()
    if before is None:
        pytest.skip("no /proc/stat: not Linux")
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < 0.5:
        pass
    after = cpu_counters()
    busy = sum(after[k] - before[k] for k in ("user", "nice", "system", "irq", "softirq"))
    assert busy / os.sysconf("SC_CLK_TCK") >= 0.25, (before, after)
