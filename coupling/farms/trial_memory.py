"""Will the RVEs and their trials fit in memory?  Holding them (live scenes, :func:`check_holding`) is checked before
the workers load them; the trials' copies once the workers hold them, before the first load step.

A fork trial (``--trials fork``, the default) runs in a fork of the process that holds the converged RVEs,
and its DEM steps copy the pages they write, a share of the holder's private memory that grows with the RVEs
towards ``COPY_SHARE`` (measured in ``benchmarks/trial_memory.py``; figures in benchmarks/README.md).  With
continued evaluations two such forks live while an evaluation runs (the step's branch point and the trial).  A
run whose copies do not fit would be killed at its first evaluation: it stops here instead, with the advice to
use ``--trials restore`` (no copies: each RVE keeps a scene-string copy of its converged state, which the
holder's memory already includes, at a restore's cost per RVE and evaluation).  ``FEMXDEM_MEMORY_AVAILABLE_MB`` sets the memory the check assumes (e.g. to run anyway).
"""
import os
import sys

COPY_SHARE = 0.85  # of the holder's private memory, copied by one fork trial (above an RVE's own share)
# MB per particle that a worker holds for an RVE, by dimension (benchmarks/rve_state_costs.py: a stepped live scene;
# its scene string, which restore trials keep beside it): what check_holding expects before the workers load
LIVE_MB_PER_PARTICLE = {2: 1.48 / 400, 3: 4.54 / 1000}
STRING_MB_PER_PARTICLE = {2: 0.37 / 400, 3: 1.21 / 1000}


def available_mb():
    """Memory this process may still use (MB): the smaller of /proc/meminfo's MemAvailable and its cgroup's
    limit less its use (a batch job's --mem); ``FEMXDEM_MEMORY_AVAILABLE_MB`` overrides both.  None if
    unknown."""
    override = os.environ.get("FEMXDEM_MEMORY_AVAILABLE_MB")
    if override:
        return float(override)
    found = []
    try:
        with open("/proc/meminfo") as f:
            found += [int(l.split()[1]) / 1024 for l in f if l.startswith("MemAvailable:")]
    except OSError:
        pass
    try:
        with open("/proc/self/cgroup") as f:
            path = [l.strip().split(":", 2)[2] for l in f if l.startswith("0::")][0]
        base = os.path.join("/sys/fs/cgroup", path.lstrip("/"))
        with open(os.path.join(base, "memory.max")) as f:
            limit = f.read().strip()
        if limit != "max":
            with open(os.path.join(base, "memory.current")) as f:
                found.append((int(limit) - int(f.read())) / 2 ** 20)
    except (OSError, IndexError, ValueError):
        pass
    return min(found) if found else None


def _size(mb):
    return f"{mb / 1024:.1f} GB" if mb >= 1024 else f"{mb:.0f} MB"


def rollup_mb(pid, *fields):
    """The sum of the ``fields`` (e.g. "Pss") of process ``pid``'s /proc/PID/smaps_rollup, MB; 0 if unknown."""
    try:
        with open(f"/proc/{pid}/smaps_rollup") as f:
            return sum(int(l.split()[1]) for l in f if l.split(":")[0] in fields) / 1024
    except (OSError, ValueError, IndexError):
        return 0.0


def private_mb(pid):
    """Private memory (MB, clean and dirty) of process ``pid``; 0 if unknown."""
    return rollup_mb(pid, "Private_Clean", "Private_Dirty")


def trial_need_mb(farm):
    """(MB that one trial copy of this rank's RVEs takes, the copies an evaluation holds at once) for
    ``farm``; (0, 0) for a farm whose trials copy nothing."""
    copies = farm.trial_copies() if hasattr(farm, "trial_copies") else 0
    return (COPY_SHARE * farm.held_mb() if copies else 0.0), copies


def holding_mb(rves, particles, dim, trials):
    """MB that persistent workers will hold for ``rves`` RVEs of ``particles`` particles (``dim`` 2 or 3) with
    ``trials``: a live scene each (and its string with restore trials); 0 with compact trials, which hold only
    compressed strings (about a third of a live scene in 3D, measured in benchmarks/memory_per_rve.py)."""
    if trials == "compact":
        return 0.0
    per = LIVE_MB_PER_PARTICLE[dim] + (STRING_MB_PER_PARTICLE[dim] if trials == "restore" else 0.0)
    return rves * particles * per


def _stop_if_short(mine, comm, message):
    """Stop the run (SystemExit 2 on every rank) if the node sums of this rank's ``mine`` ({name: (MB, MPI op)},
    "need" the MB that must fit; MPI's shared-memory split) exceed the memory available there; ``message(sums,
    available)`` is printed once per node that is short."""
    from mpi4py import MPI
    node = comm.Split_type(MPI.COMM_TYPE_SHARED)
    sums = {k: node.allreduce(v, op=op) for k, (v, op) in mine.items()}
    avail = node.bcast(available_mb() if node.rank == 0 else None, root=0)
    first_on_node = node.rank == 0
    node.Free()
    short = avail is not None and sums["need"] > avail
    if comm.allreduce(short, op=MPI.LOR):
        if short and first_on_node:
            print(message(sums, avail), file=sys.stderr, flush=True)
        raise SystemExit(2)


def check_holding(rves, particles, dim, trials, comm):
    """Stop the run (SystemExit 2, every rank, the message once per node) before the workers load their RVEs if
    holding this rank's ``rves`` RVEs, summed over the node's ranks (holding_mb), exceeds the memory available there:
    the workers would otherwise be killed while they load (the 3D paper run with fork trials on a workstation)."""
    from mpi4py import MPI
    _stop_if_short(dict(need=(holding_mb(rves, particles, dim, trials), MPI.SUM)), comm, lambda sums, avail: (
        f"error: holding the RVEs as live YADE scenes ({trials} trials) needs about {_size(sums['need'])} on this "
        f"node, but {_size(avail)} is available: the workers would be killed while they load them. Use "
        "--trials compact (only compressed scene strings, about a quarter of that; slower per evaluation), "
        "fewer RVEs, or more nodes (mpirun); FEMXDEM_MEMORY_AVAILABLE_MB sets the memory this check assumes"))


def check_trials(farm, comm):
    """Stop the run (SystemExit 2, every rank, the message once per node) if the trial copies an evaluation
    makes of the RVEs of the ranks on a node (trial_need_mb, summed over the node's ranks: MPI's
    shared-memory split) exceed the memory available there."""
    from mpi4py import MPI
    one, copies = trial_need_mb(farm)
    mine = dict(need=(one * copies, MPI.SUM), held=(one / COPY_SHARE if copies else 0.0, MPI.SUM),
                copies=(copies, MPI.MAX))
    _stop_if_short(mine, comm, lambda sums, avail: (
        f"error: the RVE trials need about {_size(sums['need'])} more on this node while an evaluation runs "
        f"({sums['copies']} copies of {COPY_SHARE:g} x the {_size(sums['held'])} the workers hold), but "
        f"{_size(avail)} is available: the run would be killed at its first evaluation. Use --trials restore (no "
        "copies; about 11 ms more per RVE and evaluation), --trials compact (no live scene per RVE; "
        "slower still), fewer RVEs, or more nodes (mpirun); "
        "FEMXDEM_MEMORY_AVAILABLE_MB sets the memory this check assumes"))
