"""YADE-side measurements for tests/test_materials.py, run in a subprocess of Debian's Python.

Prepares a 60-disc RVE of a non-default cohesive-rolling material and measures its contacts against the
closed forms of yade_rve.materials; prints one RESULT json.  Usage: material_checks.py WORKDIR
``material_checks.py --bonds FILE ...``: the intact bonds of each saved scene, counted here from the contacts
(RESULT json {file: count}).
"""
import json
import os
import sys

from yade_rve import packing
from yade_rve.yade_env import O

MATERIAL = dict(young=1.2e9, ks_kn=0.5, friction=0.4, damping=0.2, contact_law="cohesive-rolling",
                rolling_stiffness=1.5, rolling_friction=0.2, normal_cohesion=3e6, shear_cohesion=5e6)


def worst_relative(pairs):
    """Largest |measured / expected - 1| of (measured, expected) pairs."""
    return max(abs(m / e - 1) for m, e in pairs)


def main(work):
    path = os.path.join(work, "cohesive.xml.bz2")
    packing.prepare(path, particles=60, pressure=1e5, seed=4, material=MATERIAL)
    O.load(path)
    m = MATERIAL
    kn, ks, kr, adh_n, adh_s, roll = [], [], [], [], [], []
    contacts = [i for i in O.interactions if i.isReal]
    for i in contacts:
        r1, r2 = O.bodies[i.id1].shape.radius, O.bodies[i.id2].shape.radius
        ph = i.phys
        kn.append((ph.kn, 2 * m["young"] * r1 * r2 / (r1 + r2)))
        ks.append((ph.ks, m["ks_kn"] * ph.kn))
        kr.append((ph.kr, m["rolling_stiffness"] * ph.ks * r1 * r2))
        roll.append((ph.maxRollPl, m["rolling_friction"] * min(r1, r2)))
        adh_n.append((ph.normalAdhesion, m["normal_cohesion"] * min(r1, r2) ** 2))
        adh_s.append((ph.shearAdhesion, m["shear_cohesion"] * min(r1, r2) ** 2))
    newton = [e for e in O.engines if type(e).__name__ == "NewtonIntegrator"][0]
    law = O.engines[2].lawDispatcher.functors[0]
    result = dict(contacts=len(contacts), bonded=sum(1 for i in contacts if not i.phys.cohesionBroken),
                  kn=worst_relative(kn), ks=worst_relative(ks), kr=worst_relative(kr), roll=worst_relative(roll),
                  normal_adhesion=worst_relative(adh_n), shear_adhesion=worst_relative(adh_s),
                  friction=O.materials[0].frictionAngle, tan_friction=contacts[0].phys.tangensOfFrictionAngle,
                  damping=newton.damping, law=type(law).__name__,
                  summary_parameters=json.load(open(path[:-8] + ".json"))["parameters"])
    from yade_rve.homogenise import intact_bonds
    result["intact_bonds"] = intact_bonds()
    for i in contacts[:5]:  # five bonds broken by hand: the count must follow
        i.phys.cohesionBroken = True
    result["intact_bonds_after_five_broken"] = intact_bonds()
    print("RESULT " + json.dumps(result))


def bonds(files):
    """{file: real contacts with an intact bond} of the saved scenes ``files``."""
    counts = {}
    for f in files:
        O.load(f)
        counts[f] = sum(1 for i in O.interactions if i.isReal and not i.phys.cohesionBroken)
    print("RESULT " + json.dumps(counts))


if __name__ == "__main__":
    if sys.argv[1] == "--bonds":
        bonds(sys.argv[2:])
    else:
        main(sys.argv[1])
