"""The RVE's material parameters: the documented set that ``yade_rve prepare`` takes, and the cache key of a
prepared RVE.  No YADE here (the coupling imports it to name its cached RVEs).

A material is a JSON object of some of the names below (``--material FILE.json``); the rest keep their
defaults (Guo & Zhao's).  SI units; angles in radians.

Contact laws:

- ``linear`` (default): linear normal and shear springs with Coulomb friction (YADE's FrictMat,
  Law2_ScGeom_FrictPhys_CundallStrack); kn = 2 E r1 r2 / (r1 + r2), ks = ks_kn kn.
- ``cohesive-rolling``: the same springs and friction, plus rolling resistance and/or cohesive bonds
  (YADE's CohFrictMat, Law2_ScGeom6D_CohFrictPhys_CohesionMoment).  Rolling stiffness
  kr = rolling_stiffness ks r1 r2, rolling moment limited to rolling_friction min(r1, r2) |Fn|.
  Bonds are made at the end of preparation between the particles then in contact, with tensile strength
  normal_cohesion min(r1, r2)^2 and shear strength shear_cohesion min(r1, r2)^2 (N); a broken bond does not
  form again.
"""
import hashlib
import json
import os

CONTACT_LAWS = ("linear", "cohesive-rolling")

# name: (default, unit, meaning)
PARAMETERS = {
    "r_mean": (0.005, "m", "mean particle radius (radii uniform in r_mean (1 -+ r_fuzz))"),
    "r_fuzz": (0.4, "-", "relative half-range of the radii, in [0, 1)"),
    "young": (6.0e8, "Pa", "contact modulus E: kn = 2 E r1 r2 / (r1 + r2)"),
    "ks_kn": (0.8, "-", "shear to normal contact stiffness (YADE's FrictMat.poisson)"),
    "friction": (0.5, "rad", "inter-particle friction angle after preparation"),
    "density": (2650.0, "kg/m^3", "particle density"),
    "damping": (0.1, "-", "YADE's local (non-viscous) damping, in [0, 1)"),
    "contact_law": ("linear", "-", "linear | cohesive-rolling (see yade_rve.materials)"),
    "rolling_stiffness": (0.0, "-", "cohesive-rolling: kr = rolling_stiffness ks r1 r2 (YADE's alphaKr)"),
    "rolling_friction": (0.0, "-", "cohesive-rolling: moment limit / (min(r1, r2) |Fn|) (YADE's etaRoll)"),
    "normal_cohesion": (0.0, "Pa", "cohesive-rolling: bond tensile strength / min(r1, r2)^2"),
    "shear_cohesion": (0.0, "Pa", "cohesive-rolling: bond shear strength / min(r1, r2)^2"),
}
_LAW_ONLY = ("rolling_stiffness", "rolling_friction", "normal_cohesion", "shear_cohesion")


def defaults():
    """The default material (a fresh dict)."""
    return {name: spec[0] for name, spec in PARAMETERS.items()}


def complete(material=None, source="material"):
    """The full parameter set: ``material``'s values over the defaults, checked.

    Raises ValueError naming ``source`` and the parameter for an unknown name, a non-number, a value out of
    its range, or a cohesive-rolling parameter given to the linear law."""
    material = dict(material or {})
    unknown = sorted(set(material) - set(PARAMETERS))
    if unknown:
        raise ValueError(f"{source}: unknown parameter(s) {', '.join(unknown)}; known: {', '.join(PARAMETERS)}")
    p = defaults()
    p.update(material)
    if p["contact_law"] not in CONTACT_LAWS:
        raise ValueError(f"{source}: contact_law {p['contact_law']!r} is not one of {', '.join(CONTACT_LAWS)}")
    for name, value in p.items():
        if name == "contact_law":
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{source}: {name} must be a number, got {value!r}")
        p[name] = float(value)
    positive = ("r_mean", "young", "ks_kn", "density")
    for name in positive:
        if not p[name] > 0:
            raise ValueError(f"{source}: {name} must be positive, got {p[name]}")
    for name in ("r_fuzz", "damping"):
        if not 0 <= p[name] < 1:
            raise ValueError(f"{source}: {name} must be in [0, 1), got {p[name]}")
    if not 0 <= p["friction"] < 1.5707963:
        raise ValueError(f"{source}: friction must be an angle in [0, pi/2) rad, got {p['friction']}")
    if p["rolling_friction"] > 0 and not p["rolling_stiffness"] > 0:
        raise ValueError(f"{source}: rolling_friction needs a positive rolling_stiffness")
    for name in _LAW_ONLY:
        if p[name] < 0:
            raise ValueError(f"{source}: {name} must be >= 0, got {p[name]}")
        if p[name] and p["contact_law"] == "linear":
            raise ValueError(f"{source}: {name} needs contact_law cohesive-rolling")
    return p


def table():
    """The documented parameter set as text lines: name, default, unit, meaning."""
    return [f"{name:18s} {spec[0]!s:>9s} {spec[1]:7s} {spec[2]}" for name, spec in PARAMETERS.items()]


def read(path):
    """The material of the JSON file ``path``, completed (:func:`complete`); ValueError naming the file."""
    try:
        with open(path) as f:
            material = json.load(f)
    except (OSError, ValueError) as e:
        raise ValueError(f"--material {path}: cannot be read as JSON ({e})")
    if not isinstance(material, dict):
        raise ValueError(f"--material {path}: must hold a JSON object of parameters")
    return complete(material, source=f"--material {path}")


def recipe_digest():
    """SHA-256 of the preparation recipe's source (this module and yade_rve.packing): a change to either
    makes new cache keys, so an edited default never reuses stale RVEs."""
    h = hashlib.sha256()
    here = os.path.dirname(os.path.abspath(__file__))
    for name in ("materials.py", "packing.py"):
        with open(os.path.join(here, name), "rb") as f:
            h.update(f.read())
    return h.hexdigest()


def cache_key(particles, pressure, seed, loose, dim, material=None):
    """A short key naming a prepared RVE by every input of its preparation (packing and material
    parameters, and the recipe's source)."""
    inputs = dict(particles=int(particles), pressure=float(pressure), seed=int(seed), loose=bool(loose),
                  dim=int(dim), material=complete(material), recipe=recipe_digest())
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()[:16]
