"""Prepared RVE files and pure-DEM reference runs, made by the YADE side in subprocesses.

The coupling never imports YADE: it calls ``python -m yade_rve ...`` with
Debian's interpreter (the one running dolfinx) and reads the files it writes.
"""
import json
import os
import subprocess
import sys
import time

from yade_rve.file_io import atomic_write_text, fast_copy_path
from yade_rve.materials import cache_key, complete

from coupling.farms import ROOT, worker_env

PROGRESS = "PROGRESS "  # the prefix of yade_rve's progress lines (yade_rve.packing.report)


def cache_dir():
    """Folder of prepared RVEs ($FEMXDEM_CACHE, default ~/.cache/femxdem).

    Where the home folder cannot hold it (a container run as a user with no home, such as ``docker run -u``),
    the default falls back to femxdem-cache-<uid> in the temporary folder; a $FEMXDEM_CACHE that cannot be
    made is an error that names it."""
    given = os.environ.get("FEMXDEM_CACHE")
    d = given or os.path.join(os.path.expanduser("~"), ".cache", "femxdem")
    try:
        os.makedirs(d, exist_ok=True)
    except OSError as e:
        if given:
            raise RuntimeError(f"FEMXDEM_CACHE={given}: cannot make the folder of prepared RVEs there ({e})") from e
        import stat
        import tempfile
        d = os.path.join(tempfile.gettempdir(), f"femxdem-cache-{os.getuid()}")
        os.makedirs(d, mode=0o700, exist_ok=True)
        st = os.lstat(d)  # a shared temporary folder: the cache must be this user's own, not a planted one
        if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o022:  # (a link: not a dir)
            raise RuntimeError(f"{d} (the RVE cache without a writable home folder) is not a folder of this user's "
                               "alone: set FEMXDEM_CACHE to one")
    return d


def yade_rve(*args, log=None, progress=None):
    """Run ``python -m yade_rve ARGS``; return its output; raise RuntimeError with it if it fails.

    Its ``PROGRESS {json}`` lines (``yade_rve.progress``) go to ``progress(dict)`` as they come, not into the
    output."""
    proc = subprocess.Popen([sys.executable, "-m", "yade_rve", *map(str, args)], env=worker_env(), cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    for line in proc.stdout:
        if line.startswith(PROGRESS):
            if progress is not None:
                try:
                    progress(json.loads(line[len(PROGRESS):]))
                except ValueError:
                    pass
            continue
        lines.append(line)
    proc.wait()
    output = "".join(lines)
    if log:
        with open(log, "a") as f:
            f.write(output)
    if proc.returncode != 0:
        raise RuntimeError(f"python -m yade_rve {' '.join(map(str, args))} failed ({proc.returncode}):\n"
                           + output[-3000:])
    return output


def prepared_rve(particles, pressure, seed=1, loose=False, dim=2, material=None):
    """Path of a prepared RVE with these parameters, preparing it once into the cache.

    ``material``: a dict of yade_rve.materials parameters (default: Guo & Zhao's).  The cache entry is
    named by every input of the preparation and by the recipe's source (``yade_rve.materials.cache_key``),
    so a changed parameter or an edited recipe prepares a new RVE.  Preparing also writes the file's
    fast-loading copy (``.scene``, see ``yade_rve.scene_strings.scene_string``); an entry without one is prepared
    again (a seed always gives the same file).  ``dim`` 2: discs, 3: spheres."""
    material = complete(material)
    kind = ("loose" if loose else "dense") + ("_3d" if dim == 3 else "")
    key = cache_key(particles, pressure, seed, loose, dim, material)
    path = os.path.join(cache_dir(), f"rve_{kind}_n{particles}_p{pressure:g}_s{seed}_{key}.xml.bz2")
    if not (os.path.exists(path) and os.path.exists(fast_copy_path(path))):
        spec = path[: -len(".xml.bz2")] + ".material.json"
        atomic_write_text(spec, json.dumps(material, indent=1))
        from coupling.progress import current
        console, t0 = current(), time.perf_counter()
        what = (f"{particles}-{'disc' if dim == 2 else 'sphere'} {'loose' if loose else 'dense'} RVE at "
                f"{pressure / 1e3:g} kPa, seed {seed}")
        console.preparing(what)
        yade_rve("prepare", "--dim", dim, "--particles", particles, "--pressure", pressure, "--seed", seed,
                 *(["--loose"] if loose else []), "--material", spec, "--out", path,
                 progress=lambda update: console.preparing(what, update))
        console.prepared(time.perf_counter() - t0)
    return path


def rve_of(args, dim, loose=False, seed_offset=0):
    """The RVE a demo's options name: ``--rve``, or the one prepared from --particles, --pressure (or the
    effective pressure ``args.rve_pressure`` of a saturated problem), --seed (+ ``seed_offset``) and
    --material."""
    if args.rve and not seed_offset:
        return args.rve
    pressure = getattr(args, "rve_pressure", None) or args.pressure
    return prepared_rve(args.particles, pressure, args.seed + seed_offset, loose=loose, dim=dim,
                        material=getattr(args, "material_parameters", None))


def rve_summary(path):
    """The summary of the RVE file ``path`` (dimension, particles, stress, micro state): the json that
    ``yade_rve prepare`` wrote beside it, or, for a scene made elsewhere, one computed once by ``yade_rve
    summary`` into the cache (keyed by the file's SHA-256; about a second)."""
    import hashlib
    from yade_rve.exchange import MICRO_KEYS
    beside = str(path)[: -len(".xml.bz2")] + ".json"
    if os.path.exists(beside):
        found = json.load(open(beside))
        if all(k in found for k in MICRO_KEYS):  # (else one written before a micro key was added: computed again)
            return found
    with open(path, "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()
    cached = os.path.join(cache_dir(), "summaries", digest + ".json")
    if not os.path.exists(cached):
        os.makedirs(os.path.dirname(cached), exist_ok=True)
        yade_rve("summary", "--rve", path, "--out", cached)
    return json.load(open(cached))
