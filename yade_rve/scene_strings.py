"""RVE states as YADE scene strings: reading files into strings without touching the active scene, and
the fast-loading ``.scene`` copy of a prepared RVE (tied to its file's SHA-256 and the YADE build)."""
import os

from .yade_env import O
from .file_io import atomic_path, fast_copy_path


def is_scene_string(state):
    """True for a scene string (``O.sceneToString()``), False for a file path."""
    return isinstance(state, (bytes, bytearray)) or (
        isinstance(state, str) and not state.endswith((".bz2", ".gz", ".xml", ".bin")))


_scratch = []
FAST_COPY_MAGIC = b"femxdem-scene-1"


def _fast_copy_header(path):
    """First line of a valid fast copy of ``path``: tied to this YADE build and to the file's SHA-256."""
    import hashlib
    from yade import config
    with open(path, "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()
    return b" ".join([FAST_COPY_MAGIC, config.version.encode(), str(config.highPrecisionBits).encode(),
                      digest.encode()]) + b"\n"


def _load_scene_string(path):
    active = O.thisScene
    if not _scratch:
        _scratch.append(O.addScene())
    O.switchToScene(_scratch[0])
    O.load(str(path))
    s = O.sceneToString()
    O.switchToScene(active)
    return s


def scene_string(path):
    """The scene of a YADE file as a string (bytes), read in a scratch scene (the active one is untouched).

    An .xml.bz2 file takes about 0.2 s for 400 discs; if its fast copy (:func:`write_fast_copy`) is
    valid for this file and this YADE, the same bytes are read from it in about 1 ms instead."""
    fast = fast_copy_path(path)
    if fast and os.path.exists(fast):
        with open(fast, "rb") as f:
            head, data = f.readline(), f.read()
        if head == _fast_copy_header(path):
            return data
    return _load_scene_string(path)


def write_fast_copy(path):
    """Write the fast-loading copy of the .xml.bz2 scene ``path``: the scene string YADE reads from it.

    Used for prepared RVEs, which every worker reads at start-up; checkpoints stay .xml.bz2 only."""
    with atomic_path(fast_copy_path(path)) as tmp:
        with open(tmp, "wb") as f:
            f.write(_fast_copy_header(path) + _load_scene_string(path))
