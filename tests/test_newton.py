"""Newton acceptance (coupling.newton): a residual floor is a stall, never a rise; the displacement is judged by
the correction the tangent says is left; coupled fields are relaxed by one factor; a cut u-p step
integrates its own share of time."""
import json

import numpy as np

from conftest import ROOT, run_py


class _Linear:
    """A NewtonLoop system (FEM-side test double) of independent fields: field i responds linearly, A_i du_i =
    f_i, and its "tangent" is ``stiff[i]`` x A_i (above 1: too stiff, like the Eq. 5 tangent of a yielding RVE;
    below 1: too soft, the iterations overshoot).  ``fields`` > 1: the corrections are returned per field."""

    def __init__(self, stiff, scales, fields=True):
        self.A = [np.array([[3.0, 1.0], [1.0, 2.0]]) * s for s in scales]
        self.K = [k * a for k, a in zip(stiff, self.A)]
        self.f = [np.array([1.0, -0.5]) * s for s in scales]
        self.fields, self.step_count = fields, 0
        self.du = [np.zeros(2) for _ in scales]

    def exact(self):
        return [np.linalg.solve(a, f) for a, f in zip(self.A, self.f)]

    def start(self, fraction):
        self.du = [np.zeros(2) for _ in self.A]

    def residual(self):
        self.r = [f - a @ d for f, a, d in zip(self.f, self.A, self.du)]
        return max(float(np.linalg.norm(r) / np.linalg.norm(f)) for r, f in zip(self.r, self.f))

    def solve_correction(self):
        self.ddu = [np.linalg.solve(k, r) for k, r in zip(self.K, self.r)]
        return tuple(d.copy() for d in self.ddu) if self.fields else np.concatenate(self.ddu)

    def _omegas(self, omega):
        return omega if isinstance(omega, tuple) else (omega,) * len(self.A)

    def correction_size(self, omega, fraction):
        w = self._omegas(omega)[0]
        return float(w * np.linalg.norm(self.ddu[0]) / max(np.linalg.norm(self.du[0] + w * self.ddu[0]), 1e-30))

    def apply_correction(self, omega, fraction):
        size = self.correction_size(omega, fraction)
        self.du = [d + w * dd for d, w, dd in zip(self.du, self._omegas(omega), self.ddu)]
        return size

    def evaluate(self, continued=False):
        return "linear"

    def converged(self, fraction):
        pass

    def accept(self):
        pass

    def revert(self):
        pass


def _loop(system, **options):
    from coupling.newton import NewtonLoop, NewtonOptions
    return NewtonLoop(system, NewtonOptions(predictor=False, **options), lambda *a, **k: None)


def test_a_rising_residual_is_never_a_floor():
    """at_floor accepted residuals that rose (1e-2 then 2.9e-2 at rtol 1e-2): a floor is a stall."""
    from coupling.newton import NewtonOptions, at_floor
    o = NewtonOptions(rtol=1e-2, utol=3e-2, floor_factor=3.0)
    assert not at_floor([1.0e-2, 2.9e-2], 1e-3, o)
    assert not at_floor([1.0e-2, 1.01e-2], 1e-3, o)
    assert at_floor([1.3e-2, 1.28e-2], 1e-3, o)


class _Noisy(_Linear):
    """One field whose tangent is ``stiff`` x its response, and a response whose noise alternates in sign from one
    evaluation to the next (the RVEs' stress scatter): the corrections oppose each other, and Aitken's factor
    falls step by step towards its clip."""

    def __init__(self, noise, stiff):
        super().__init__(stiff=(stiff,), scales=(1.0,))
        self.noise, self.sign = noise * np.linalg.norm(self.f[0]), 1.0

    def evaluate(self, continued=False):
        self.sign = -self.sign
        return "noisy"

    def residual(self):
        res = super().residual()
        self.r[0] = self.r[0] + self.sign * self.noise * np.array([1.0, 0.0])
        return res


def test_the_displacement_is_judged_by_the_raw_correction_unless_aitken_extrapolates_it():
    """The pending correction is judged as max(Aitken factor, 1) x raw: a factor above 1 (a too stiff tangent)
    extrapolates the error left, one below 1 (opposing corrections) only damps the next step.  A linear
    response with a tangent 3 x too soft still converges within utol; a noisy response (tangent 2 x too stiff)
    must fail rather than accept an iterate outside utol (judged by factor x raw, noise 0.1 was accepted at
    factor 0.285 with the error 2 x utol; with the factor at its clip, 0.2, a raw correction of 5 x utol
    passed)."""
    from coupling.newton import AITKEN_CLIP, NonConvergence, judged_relaxation
    assert judged_relaxation(0.5) == 1.0 and judged_relaxation(2.0) == 2.0
    assert judged_relaxation(AITKEN_CLIP[0]) == 1.0 and judged_relaxation((0.3, 3.0)) == (1.0, 3.0)
    for soft in (0.3, 0.5):
        system = _Linear(stiff=(soft,), scales=(1.0,))
        _loop(system, rtol=0.5, utol=1e-2, max_iter=40, floor_factor=0).step()
        exact = system.exact()[0]
        assert np.linalg.norm(system.du[0] - exact) / np.linalg.norm(exact) < 1e-2
    utol = 1e-2
    for noise in (0.02, 0.05, 0.1, 0.2):
        system = _Noisy(noise, stiff=2.0)
        try:
            _loop(system, rtol=0.5, utol=utol, max_iter=15, max_cuts=0, floor_factor=0).step()
        except NonConvergence:
            continue
        exact = system.exact()[0]
        error = np.linalg.norm(system.du[0] - exact) / np.linalg.norm(exact)
        assert error < utol, (noise, error)


def test_coupled_fields_share_one_factor_from_all_their_components():
    """A coupled problem's corrections (a tuple of fields) get one Aitken factor, the one of the block vector
    they make: the relaxed correction keeps the coupled Newton direction (the undrained run's check:
    tests/test_porous.py).  Two fields whose tangents are both 2 x too stiff converge as one field does."""
    from coupling.newton import aitken
    prev, raw = (np.array([1.0, 0.0]), np.array([3e3, 1e3])), (np.array([0.5, 0.1]), np.array([-1e3, 2e3]))
    omega, _ = aitken((1.0, 1.0), prev, raw)
    block = aitken(1.0, np.concatenate(prev), np.concatenate(raw))[0]
    assert omega[0] == omega[1] and abs(omega[0] - block) < 1e-12 and 0.2 < block < 5.0
    alone = _loop(_Linear(stiff=(2.0,), scales=(1.0,)), rtol=1e-10, utol=1e-10).step().iterations
    pair = _Linear(stiff=(2.0, 2.0), scales=(1.0, 1e6))
    assert _loop(pair, rtol=1e-10, utol=1e-10).step().iterations == alone <= 3
    for d, e in zip(pair.du, pair.exact()):
        assert np.allclose(d, e, rtol=1e-9)


def test_a_cut_u_p_step_integrates_its_own_share_of_time():
    """Terzaghi's column (the u-p solver, elastic double) with every load step of dt failing at full size and
    cut into two halves, against the uncut run of dt / 2: the same pore pressures (1e-9 of the initial excess)
    and times at the same steps.  (Before: each half integrated dt, 16 % of p0 apart.)"""
    out = run_py(ROOT / "tests" / "porous_cuts_check.py", 0.01, 4, timeout=300)
    r = json.loads([line for line in out.splitlines() if line.startswith("RESULT ")][-1][7:])
    uncut, cut = r["uncut"], r["cut"]
    assert cut["cuts"] == [1] * 4 and uncut["cuts"] == [0] * 8
    assert np.allclose(cut["times"], uncut["times"][1::2], rtol=1e-12)
    assert np.allclose(cut["times"], r["cut"]["dt"] * np.arange(1, 5), rtol=1e-12)
    p_uncut, p_cut = np.array(uncut["pressures"])[1::2], np.array(cut["pressures"])
    assert np.abs(p_cut - p_uncut).max() < 1e-9 * r["uncut"]["p0"]
    assert p_cut[-1].min() < 0.9 * r["uncut"]["p0"]  # the flow has drained part of the column


def test_the_secant_scale_is_how_much_softer_the_answer_was():
    """coupling.voigt.secant_scale against closed forms: an answer at 0.3 x the tangent's prediction gives 0.3,
    a stiffer one 1 (never stiffer than the RVE's tangent), one against the prediction the floor, a change too
    small to judge keeps the previous scale; the strain of a displacement gradient has engineering shears."""
    from coupling import voigt
    C = np.array([[3.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 0.5]]) * 1e8
    tangent = np.repeat(C[None], 4, axis=0)
    d_strain = np.array([[1e-4, -2e-4, 3e-4]] * 3 + [[1e-12, 0.0, 0.0]])
    pred = d_strain @ C.T
    d_stress = np.stack([0.3 * pred[0], 2.0 * pred[1], -0.5 * pred[2], 0.3 * pred[3]])
    stress = np.full((4, 3), -1e5)
    scale = voigt.secant_scale(d_strain, d_stress, tangent, stress, 0.05, np.array([1.0, 1.0, 1.0, 0.4]))
    assert np.allclose(scale, [0.3, 1.0, 0.05, 0.4], rtol=1e-12)
    dH = np.array([[[1.0, 2.0], [3.0, 4.0]]])
    assert np.allclose(voigt.gradient_strain(dH), [[1.0, 4.0, 5.0]])
    dH3 = np.arange(9.0).reshape(1, 3, 3)
    assert np.allclose(voigt.gradient_strain(dH3), [[0.0, 4.0, 8.0, 12.0, 8.0, 4.0]])  # xx yy zz yz xz xy
