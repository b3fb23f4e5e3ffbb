"""Finite differences that control their own error (hcbf_qp.formulation.checks._difference):
sound next to every region's centre, where B ~ s^3 ~ |x_a - x_h|^6 made a fixed step of 1e-6 fail
(every region formulation, near-centre contexts; 1-6 of 40 random seeds of 60 contexts), and still
catching a derivative wrong by ten times the tolerance near the centre and far from it."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from hcbf_qp.formulation import builtin_formulations, check_derivatives, make_formulation, random_contexts
from hcbf_qp.formulation import checks as C

REGIONS = ("circle", "ellipse", "superellipse", "per_axis", "sphere3d", "obstacle")


def fixed_step(f, v0, step, scale, tol, tries=C.DIFF_STEPS):
    """The difference as it was: one central difference of the first step."""
    return (f(v0 + step) - f(v0 - step)) / (2 * step)


def near_centre(form, count, seed, lo=-5.0, hi=-2.0):
    """Contexts with x_a at 10**U(lo, hi) from the centre (an obstacle kept 2 m away)."""
    rng = np.random.default_rng(seed)
    out = []
    for _, c in random_contexts(form, count, seed):
        c = copy.deepcopy(c)
        d = rng.normal(size=form.n)
        c.x_a = (np.asarray(c.x_h) + 10.0 ** rng.uniform(lo, hi) * d / np.linalg.norm(d)).tolist()
        if c.obstacle is not None:
            c.obstacle = (np.asarray(c.x_a) + 2.0).tolist()
        out.append(("near", c))
    return out


# -- the difference itself -----------------------------------------------------------------------


@pytest.mark.parametrize("v0", [1e-6, 1e-4, 1e-3, 0.3])
def test_power_law_next_to_its_zero_is_resolved(v0):
    f = lambda v: v**6  # noqa: E731
    got = C._difference(f, v0, 1e-6, 0.0, 1e-5)
    assert got == pytest.approx(6 * v0**5, rel=1e-9)
    if v0 <= 1e-4:  # the fixed step is off by about 3.3 (1e-6 / v0)^2 relative
        assert abs(fixed_step(f, v0, 1e-6, 0.0, 1e-5) / (6 * v0**5) - 1) > 1e-4


def test_a_kink_or_a_jump_inside_every_step_is_unresolved():
    assert C._difference(abs, 1e-13, 1e-6, 0.0, 1e-5) is None
    assert C._difference(lambda v: float(v > 0), 1e-13, 1e-6, 0.0, 1e-5) is None
    assert C._difference(abs, 1e-3, 1e-6, 0.0, 1e-5) == pytest.approx(1.0, rel=1e-12)  # away from it


def test_noise_above_the_tolerance_is_unresolved():
    rng = np.random.default_rng(0)
    noisy = lambda v: v + 1e-9 * rng.normal()  # noqa: E731 - differences of 1e-6 carry noise 1e-3
    assert C._difference(noisy, 0.5, 1e-6, 0.0, 1e-5) is None


def test_the_steps_are_the_ones_the_points_differ_by():
    # at v0 = 1e8 a step of 1e-6 is not representable (ulp 1.5e-8): the difference uses the real one
    got = C._difference(lambda v: 3.0 * v, 1e8, 1e-6 * 1e8, 0.0, 1e-5)
    assert got == pytest.approx(3.0, rel=1e-12)


# -- every built-in formulation, near its centre and at random -----------------------------------


@pytest.mark.parametrize("name", builtin_formulations())
def test_every_formulation_next_to_its_centre(name, monkeypatch):
    form = make_formulation(name)
    ctxs = near_centre(form, 24, 5)
    got = check_derivatives(form, ctxs)
    assert got, "no derivative checked"
    for d in got:
        assert d.ok and d.unresolved == 0, d
    if name in REGIONS:  # the old fixed step fails there
        monkeypatch.setattr(C, "_difference", fixed_step)
        assert not all(d.ok for d in check_derivatives(form, ctxs))


@pytest.mark.parametrize(("name", "seed"),
                         [("per_axis", 3), ("ellipse", 5), ("superellipse", 3), ("circle", 3)])
def test_random_seeds_that_failed(name, seed, monkeypatch):
    """Seeds of 60 random contexts whose fixed-step differences failed (per_axis 6 of 40 seeds,
    ellipse 4, superellipse 2, circle and the rest 1)."""
    form = make_formulation(name)
    ctxs = random_contexts(form, 60, seed)
    assert all(d.ok for d in check_derivatives(form, ctxs))
    monkeypatch.setattr(C, "_difference", fixed_step)
    assert not all(d.ok for d in check_derivatives(form, ctxs))


def test_a_sampled_margin_row_is_checked_too():
    form = make_formulation("zeroing_sampled")  # was: no derivative checked at all (vacuously ok)
    kinds = {d.quantity.split(": ", 1)[1] for d in check_derivatives(form, random_contexts(form, 12, 0))}
    assert kinds == {"dh/dx", "dh/dx_h", "dh/dalpha", "B' along the motion"}


# -- an injected wrong derivative is caught, near the centre and far from it ---------------------


def _wrong_region(monkeypatch, field, k, factor=1.0 + 1e-4):
    from hcbf_qp.region import Region

    real = Region.barrier

    def barrier(self, *a, **kw):
        bv = real(self, *a, **kw)
        val = getattr(bv, field)
        if isinstance(val, dict):  # dB_dtheta: the first parameter's component k
            key = next(iter(val))
            arr = np.array(val[key], dtype=float)
            arr[k] *= factor
            return dataclasses.replace(bv, dB_dtheta={**val, key: arr})
        if np.ndim(val):
            arr = np.array(val, dtype=float)
            arr[k] *= factor
            return dataclasses.replace(bv, **{field: arr})
        return dataclasses.replace(bv, **{field: val * factor})

    monkeypatch.setattr(Region, "barrier", barrier)


@pytest.mark.parametrize(("name", "field", "quantity"), [
    ("circle", "dB_dx_a", "circle: dB/dx_a"),
    ("circle", "dB_dx_h", "circle: dB/dx_h"),
    ("circle", "dB_dalpha", "circle: dB/dalpha"),
    ("ellipse", "dB_dtheta", "ellipse: dB/daxes"),
    ("per_axis", "dB_dx_a", "axis_x: dB/dx_a"),
])
@pytest.mark.parametrize("where", ["near", "far"])
def test_a_derivative_wrong_by_ten_times_the_tolerance_is_caught(name, field, quantity, where, monkeypatch):
    form = make_formulation(name)
    ctxs = near_centre(form, 8, 11, -4.0, -3.0) if where == "near" else random_contexts(form, 12, 11)
    k = 0
    before = {d.quantity: d for d in check_derivatives(form, ctxs)}
    assert before[quantity].ok and before[quantity].cases > 0
    _wrong_region(monkeypatch, field, k)
    after = {d.quantity: d for d in check_derivatives(form, ctxs)}
    assert not after[quantity].ok, after[quantity]
    assert 5e-5 <= after[quantity].max_rel_error <= 1.05e-4  # the injected 1e-4 (floored by the scale)


@pytest.mark.parametrize("where", ["near", "far"])
def test_a_wrong_zeroing_gradient_and_a_wrong_rate_are_caught(where, monkeypatch):
    from hcbf_qp.barrier import SymbolicBarrier

    form = make_formulation("obstacle")
    ctxs = near_centre(form, 8, 13, -4.0, -3.0) if where == "near" else random_contexts(form, 12, 13)
    real = SymbolicBarrier.evaluate

    def evaluate(self, *a, **kw):
        ev = real(self, *a, **kw)
        return dataclasses.replace(ev, dB_dx=np.asarray(ev.dB_dx) * (1.0 + 1e-4))

    monkeypatch.setattr(SymbolicBarrier, "evaluate", evaluate)
    got = {d.quantity: d for d in check_derivatives(form, ctxs)}
    assert not got["obstacle: dh/dx"].ok and got["region: dB/dx_a"].ok
    monkeypatch.undo()
    real_rate = C._predicted_rate

    def wrong_rate(*a):
        v = real_rate(*a)
        return None if v is None else v * (1 + 1e-4) + 1e-3

    monkeypatch.setattr(C, "_predicted_rate", wrong_rate)
    got = {d.quantity: d for d in check_derivatives(form, ctxs)}
    assert not got["region: B' along the motion"].ok and not got["obstacle: B' along the motion"].ok
