"""A run's outputs: fields.xdmf (one dataset per time step), response.csv, the micro output, versions.

* ``response.csv``: one row per converged load step (strains, boundary stresses, p, q, Newton
  iterations, residual, wall seconds, mean micro state);
* ``fields.xdmf`` + ``.h5``: time series of the displacement (nodal) and cell fields (stress tensor, p,
  q, void ratio, accumulated deviatoric strain, mean particle rotation, coordination, fabric anisotropy; with
  bonded RVEs the intact bonds per RVE);
* ``micro/``: force chains and rose diagrams of chosen Gauss points (made by the YADE side).
"""
import os
import platform
import sys

import numpy as np
from mpi4py import MPI

from yade_rve.file_io import atomic_write_text, write_csv

from coupling import voigt
from coupling.io.xdmf import FieldSeries


def emptied(folder):
    """Remove everything inside ``folder`` but keep the folder itself (``--overwrite``): it may be a mount point,
    such as the Docker image's /work/out volume, which cannot be removed (EBUSY), or a folder whose owner and
    permissions the user set up.  Symbolic links are removed, never followed."""
    import shutil
    for entry in os.scandir(folder):
        if entry.is_dir(follow_symlinks=False):
            shutil.rmtree(entry.path)
        else:
            os.unlink(entry.path)


def versions():
    import dolfinx
    v = dict(python=sys.version.split()[0], dolfinx=dolfinx.__version__, numpy=np.__version__,
             platform=platform.platform(), mpi_ranks=MPI.COMM_WORLD.size)
    import subprocess
    for pkg in ("yade", "python3-dolfinx", "paraview"):  # Debian package versions
        p = subprocess.run(["dpkg-query", "-W", "-f", "${Version}", pkg], capture_output=True, text=True)
        v[pkg] = p.stdout.strip() if p.returncode == 0 else "not installed"
    return v


class FieldWriter:
    """fields.xdmf: on the initial mesh, one dataset per time step with the total displacement (nodal: warp by
    it in ParaView) and every cell field (:mod:`coupling.io.xdmf`)."""

    def __init__(self, solver, path):
        from dolfinx import fem
        self.solver = solver
        self.total = fem.Function(solver.V)
        self.series = FieldSeries(solver.msh, path)

    def write(self, t, u, cells):
        """Write time t: the displacement dof array ``u`` and the cell fields {name: (n_own[, 4])}; those named
        ``node_<name>`` are nodal fields <name> (values at the geometry nodes)."""
        self.total.x.array[:] = u
        nodes = {"displacement": self.solver.configuration.nodal_values(self.total)}
        nodes.update({k[len("node_"):]: v for k, v in cells.items() if k.startswith("node_")})
        self.series.write(t, nodes, {k: v for k, v in cells.items() if not k.startswith("node_")})

    def close(self):
        self.series.close()


def cell_fields(solver, acc_dev, micro):
    """Cell averages of the Gauss-point quantities for fields.xdmf."""
    q = solver.q
    s = q.cell_mean(solver.stress_conv)
    tensor = voigt.to_tensor(s, q.dim).reshape(len(s), -1)
    p, qq = voigt.p_q(s, q.dim)
    out = {"stress": tensor, "p": p, "q": qq, "deviatoric_strain": q.cell_mean(acc_dev)}
    names = {"void_ratio": "void_ratio", "rotation": "particle_rotation", "coordination": "coordination",
             "anisotropy": "fabric_anisotropy"}
    for key, name in names.items():
        out[name] = q.cell_mean(micro[key])
    if getattr(solver, "shows_bonds", False):  # bonded RVEs (coupling.run.shows_bonds): the intact bonds per RVE
        out["intact_bonds"] = q.cell_mean(micro["bonds"])
    out.update(solver.extra_fields())
    return out


def write_response(path, rows):
    """Rewrite response.csv atomically with all rows so far."""
    write_csv(path, rows)


def micro_output(solver, specimen, out, acc_dev, last_step, states_of):
    """Force-chain VTK, rose diagrams and states of the specimen's chosen Gauss points (``micro_points``;
    Fig. 6: least and most sheared, most dilated) at the first and last step, into ``out/micro/`` (made by
    the YADE side).  The first step's states come from the fast binary copies saved then (``states_of(out,
    1)``), the last step's are written now for the chosen points only.  Collective."""
    from coupling.rve_files import yade_rve
    from yade_rve.exchange import state_file_name
    comm = solver.comm
    rows = comm.gather(np.column_stack([solver.q.gps, acc_dev, solver.micro["void_ratio"],
                                        solver.q.coordinates()]), root=0)
    picks = None
    if comm.rank == 0:
        rows = np.vstack(rows)
        picks = {role: (i, (int(rows[i, 0]), int(rows[i, 1])))
                 for role, i in specimen.micro_points(rows[:, 4:6], rows[:, 2], rows[:, 3]).items()}
    picks = comm.bcast(picks, root=0)
    mine = {tuple(map(int, g)) for g in solver.q.gps}
    solver.farm.save_states(states_of(out, last_step), keys=[gp for _, gp in picks.values() if gp in mine])
    comm.barrier()
    if comm.rank != 0:
        return
    lines, pairs = ["role,cell,point,deviatoric_strain,void_ratio"], []
    for role, (i, gp) in picks.items():
        lines.append(f"{role},{gp[0]},{gp[1]},{rows[i, 2]!r},{rows[i, 3]!r}")
        for step in sorted({1, last_step}):
            folder = states_of(out, step)
            state = next((p for p in (os.path.join(folder, state_file_name(gp, s)) for s in (".xml.bz2", ".bin"))
                          if os.path.exists(p)), None)
            if state is None:  # e.g. a run resumed from an older version's checkpoint
                print(f"  micro output: no state of Gauss point {gp} at step {step}; skipped", flush=True)
                continue
            pairs += ["--rve", state, "--name", f"{role}_step{step}"]
    if pairs:  # one YADE process for all of them (its start-up is most of each one's cost)
        yade_rve("micro", *pairs, "--out", os.path.join(out, "micro"), log=os.path.join(out, "logs", "micro.log"))
    atomic_write_text(os.path.join(out, "micro", "points.csv"), "\n".join(lines) + "\n")
    import shutil
    shutil.rmtree(os.path.dirname(states_of(out, 1)), ignore_errors=True)
