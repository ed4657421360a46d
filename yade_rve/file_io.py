"""Crash-safe file writing: write to a temporary name, fsync, then rename."""
import contextlib
import os


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; on success fsync it and rename it onto ``path``.

    The temporary name keeps the final suffix (YADE picks the format from it).
    On error the temporary file is removed and ``path`` is left untouched.
    """
    path = os.fspath(path)
    d, base = os.path.split(path)
    tmp = os.path.join(d, f".tmp{os.getpid()}_{base}")
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def atomic_write_text(path, text):
    """Write ``text`` to ``path`` crash-safely."""
    with atomic_path(path) as tmp:
        with open(tmp, "w") as f:
            f.write(text)


def fast_copy_path(path):
    """Where the fast-loading copy of the .xml.bz2 scene ``path`` lives (``.scene`` beside it), or None.

    (Written by ``yade_rve prepare``; see ``yade_rve.scene_strings.scene_string``.)"""
    path = os.fspath(path)
    return path[: -len(".xml.bz2")] + ".scene" if path.endswith(".xml.bz2") else None


def rve_file_problem(path):
    """Why ``path`` is not a usable YADE .xml.bz2 scene (missing, truncated, not YADE), or None.

    Cheap (no YADE): the bz2 stream must decompress to its end and start like a YADE scene.
    """
    import bz2
    if not os.path.isfile(path):
        return "no such file"
    if not str(path).endswith(".xml.bz2"):
        return "not an .xml.bz2 file"
    try:
        with bz2.open(path, "rb") as f:
            head = f.read(400)
            while f.read(1 << 20):
                pass
    except (OSError, EOFError) as e:
        return f"not a complete bz2 file ({e})"
    if b"<boost_serialization" not in head or b"<scene" not in head:
        return "not a YADE scene"
    return None


def write_csv(path, rows, first=()):
    """Write ``rows`` (dicts) to the CSV file ``path`` crash-safely: columns ``first``, then every other key
    in order of appearance; floats as repr (round-trip exact), missing cells empty."""
    import csv
    import io
    import numpy as np
    cols = list(dict.fromkeys(list(first) + [k for r in rows for k in r]))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(float(v)) if isinstance(v, (float, np.floating)) else v) for k, v in r.items()})
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    atomic_write_text(path, buf.getvalue())


def read_csv(path):
    """Columns of a CSV file as numpy arrays of floats (empty or non-numeric cells as NaN)."""
    import csv
    import numpy as np

    def number(x):
        try:
            return float(x)
        except (TypeError, ValueError):
            return np.nan
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([number(r[k]) for r in rows]) for k in rows[0]}


def save_figure(fig, path, dpi=110):
    """Lay out, write crash-safely and close a matplotlib figure."""
    import matplotlib.pyplot as plt
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
