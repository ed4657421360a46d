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
