"""Persistent RVE worker: one YADE process holding many RVEs in memory.

Started by the coupling as ``python -m yade_rve worker``; it reads framed
requests (:mod:`yade_rve.exchange`) from stdin and answers on the original
stdout, which is moved to a private descriptor so that YADE's own printing
goes to stderr (the worker's log).  Each RVE has a YADE scene of its own, so
trials of all its RVEs stay in memory until commit.  Requests (dicts):

* ``{"cmd": "load", "rves": {gp: path_or_scene_string}, "strain_per_step": x, "relax_tol": y,
  "tangent": "eq5" | "perturbation"}``
* ``{"cmd": "evaluate", "dH": {gp: 2x2}}`` -> ``{gp: (stress, tangent, info)}``
* ``{"cmd": "commit"}`` -> ``{gp: micro}``; ``{"cmd": "revert"}``
* ``{"cmd": "save", "paths": {gp: path}}`` writes converged states
* ``{"cmd": "export", "gps": [...]}`` -> ``{gp: scene string}`` and forgets them (migration)
* ``{"cmd": "quit"}``

Every answer is ``{"ok": True, "result": ...}`` or ``{"ok": False, "error": text}``.
"""
import os
import sys
import traceback


def serve():
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything printed (YADE, warnings) goes to the log, not into the exchange
    inp = os.fdopen(os.dup(0), "rb")
    from . import exchange
    from .rve import RVE
    rves = {}
    while True:
        try:
            req = exchange.receive(inp)
        except EOFError:
            return 0
        cmd = req.get("cmd")
        try:
            if cmd == "quit":
                exchange.send(out, {"ok": True, "result": None})
                return 0
            if cmd == "load":
                for gp, state in req["rves"].items():
                    rves[gp] = RVE(state, strain_per_step=req["strain_per_step"],
                                   relax_tol=req.get("relax_tol"), own_scene=True,
                                   tangent=req.get("tangent", "eq5"))
                result = sorted(rves)
            elif cmd == "evaluate":
                result = {}
                for gp, dh in req["dH"].items():
                    print(f"evaluating {gp[0]} {gp[1]}", file=sys.stderr, flush=True)
                    fault = exchange.injected_fault(gp)
                    if fault == "garble":
                        out.write(b"\x01" * 64)
                        out.flush()
                    exchange.fire_fault(fault)
                    result[gp] = rves[gp].apply(dh)
                    if fault == "nan":
                        result[gp] = (result[gp][0] * float("nan"),) + result[gp][1:]
            elif cmd == "commit":
                result = {gp: r.commit() for gp, r in rves.items()}
            elif cmd == "revert":
                for r in rves.values():
                    r.revert()
                result = None
            elif cmd == "save":
                for gp, path in req["paths"].items():
                    rves[gp].save(path)
                result = None
            elif cmd == "export":
                result = {gp: rves.pop(gp).converged_state for gp in req["gps"]}
            else:
                raise ValueError(f"unknown request {cmd!r}")
            exchange.send(out, {"ok": True, "result": result})
        except Exception as e:  # reported to the coupling, which decides what to do
            traceback.print_exc(file=sys.stderr)
            exchange.send(out, {"ok": False, "error": f"{type(e).__name__}: {e}"})


if __name__ == "__main__":
    sys.exit(serve())
