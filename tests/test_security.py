"""The default path opens no listening socket on a non-loopback interface (checked on the real process tree)."""
import os
import subprocess
import time

import pytest

from conftest import ENV, PY, ROOT


def tree(pid):
    """pid and all its descendants, from /proc."""
    children = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                ppid = int(open(f"/proc/{d}/stat").read().rsplit(")", 1)[1].split()[1])
            except OSError:
                continue
            children.setdefault(ppid, []).append(int(d))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += children.get(p, [])
    return out


def socket_inodes(pids):
    found = set()
    for p in pids:
        try:
            for fd in os.listdir(f"/proc/{p}/fd"):
                target = os.readlink(f"/proc/{p}/fd/{fd}")
                if target.startswith("socket:["):
                    found.add(target[8:-1])
        except OSError:
            pass
    return found


def listening(inodes):
    """(address, port) of the LISTEN tcp/tcp6 sockets among ``inodes``."""
    out = []
    for name in ("tcp", "tcp6"):
        for line in open(f"/proc/net/{name}").readlines()[1:]:
            f = line.split()
            if f[3] == "0A" and f[9] in inodes:
                addr, port = f[1].split(":")
                out.append((addr, int(port, 16)))
    return out


def is_loopback(hexaddr):
    if len(hexaddr) == 8:
        return hexaddr.endswith("7F")  # 127.x.x.x, little-endian
    return hexaddr == "00000000000000000000000001000000"


@pytest.mark.slow
def test_default_run_listens_on_no_external_interface(tmp_path, cache):
    p = subprocess.Popen([PY, str(ROOT / "demos" / "single_element.py"), "--out", str(tmp_path / "o"),
                          "--particles", "60", "--steps", "6", "--strain-per-step", "2e-3", "--no-reference"],
                         env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen, socks, t0 = [], set(), time.time()
    try:
        for line in p.stdout:
            if line.startswith("step "):        # a load step's line: the workers are up and working
                pids = tree(p.pid)
                seen.append(len(pids))
                socks |= set(listening(socket_inodes(pids)))
            if time.time() - t0 > 600:
                break
    finally:
        p.kill()
        p.wait()
    assert seen and max(seen) >= 3                  # the run and its two YADE workers were inspected
    assert [s for s in socks if not is_loopback(s[0])] == [], socks
