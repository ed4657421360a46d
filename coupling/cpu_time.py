"""The machine's CPU time over a run, from Linux's ``/proc/stat``: which share of it went to user code, to the
kernel, to nothing (idle) and to the hypervisor (steal: time a virtual machine's cores were ready to run but
the host ran something else).

The counters are the whole machine's (every core, every process), not the run's alone; on a machine that runs
nothing else they are the run's.  They tell a run slowed by its host (steal) or by the kernel (for the fork
trials, the copies of the pages the DEM steps write) from a slower computation, which the wall time alone
cannot.  Where ``/proc/stat`` is missing (not Linux) the readings are None and the shares empty."""

FIELDS = ("user", "nice", "system", "idle", "iowait", "irq", "softirq", "steal")
# the shares reported, each a sum of /proc/stat fields
SHARES = {"user": ("user", "nice"), "system": ("system", "irq", "softirq"), "idle": ("idle", "iowait"),
          "steal": ("steal",)}


def cpu_counters(path="/proc/stat"):
    """The machine's cumulative CPU time by :data:`FIELDS` (clock ticks, every core summed; a field the
    kernel does not report is 0), or None if ``path`` cannot be read as Linux's /proc/stat."""
    try:
        with open(path) as f:
            parts = f.readline().split()
    except OSError:
        return None
    if not parts or parts[0] != "cpu":
        return None
    try:
        values = [int(v) for v in parts[1:1 + len(FIELDS)]]
    except ValueError:
        return None
    return dict(zip(FIELDS, values + [0] * (len(FIELDS) - len(values))))


def cpu_shares(before, after):
    """The shares (0 to 1, summing to 1) of the machine's CPU time between the readings ``before`` and
    ``after`` of :func:`cpu_counters`: user (user + nice), system (kernel: system + irq + softirq), idle (idle +
    iowait) and steal; {} if a reading is missing or no time passed between them."""
    if before is None or after is None:
        return {}
    spent = {k: after[k] - before[k] for k in FIELDS}
    total = sum(spent.values())
    if total <= 0:
        return {}
    return {name: sum(spent[k] for k in fields) / total for name, fields in SHARES.items()}
