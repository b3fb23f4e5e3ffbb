"""The RegionLaw seam: the circle's closed form equals the paper's law; the factory and registry."""

from __future__ import annotations

import numpy as np
import pytest

from hcbf_qp import paper
from hcbf_qp.errors import UnknownNameError
from hcbf_qp.sim import region_law as rl
from hcbf_qp.sim.controllers import Proposed, make_controller
from hcbf_qp.sim.loop import simulate
from hcbf_qp.sim.operator import ScriptedOperator


def test_circle_closed_form_is_the_papers_law_bit_for_bit():
    law = rl.make_region_law("circle", "closed_form", K=2.0, C=1.0, alpha_max=1.0)
    assert isinstance(law, rl.RegionLaw)
    rng = np.random.default_rng(11)
    n_active = 0
    for _ in range(2000):
        xa = rng.normal(0, 1, 2).tolist()
        xh = (np.array(xa) + rng.normal(0, 0.6, 2)).tolist()
        xhd = rng.normal(0, 1, 2).tolist()
        uc = rng.normal(0, 1, 2).tolist()
        alpha = float(rng.uniform(0, 1))
        ad = float(rng.normal(0, 1))
        ub, active = law(xa, xh, xhd, alpha, ad, uc)
        ref = paper.proposed_law(
            x_a=xa, x_h=xh, alpha=alpha, alpha_dot=ad, xh_dot=xhd, u_c=uc, K=2.0, C=1.0, alpha_max=1.0
        )
        assert ub == tuple(ref.u_b.tolist()) and active == ref.intervenes
        n_active += active
    assert 100 < n_active < 1900  # both branches exercised


def test_excursion_is_distance_outside_the_circle():
    law = rl.make_region_law()
    xa = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 3.0]])
    xh = np.zeros((3, 2))
    np.testing.assert_allclose(law.excursion(xa, xh, np.array([0.5, 0.5, 1.0])), [-0.5, 0.5, 2.0])


def test_factory_errors_list_what_exists():
    with pytest.raises(
        UnknownNameError, match=r"formulation='hexagon': expected one of 'circle', 'circle_no_j', .*'ellipse'"
    ):
        rl.make_region_law("hexagon")
    with pytest.raises(
        UnknownNameError,
        match=r"backend='cplex': expected one of 'auto', 'closed_form'.*for formulation 'circle'",
    ):
        rl.make_region_law("circle", "cplex")
    with pytest.raises(UnknownNameError, match=r"params='k'.*K, C, alpha_max"):
        rl.make_region_law("circle", "closed_form", k=2.0)
    with pytest.raises(UnknownNameError, match=r"name='hsc'.*'proposed', 'simple_hsc', 'automation'"):
        make_controller("hsc")
    with pytest.raises(ValueError, match=r"K=-1\.0"):
        rl.make_region_law(K=-1.0)


class _Brake:
    """A toy region law: always brakes u_c to zero (a stand-in for a plugged-in QP shield)."""

    formulation = "test_brake"
    backend = "toy"

    def __init__(self, *, alpha_max: float = 1.0) -> None:
        self.alpha_max = alpha_max

    def __call__(self, x_a, x_h, xh_dot, alpha, alpha_dot, u_c):
        return (-u_c[0], -u_c[1]), True

    def excursion(self, x_a, x_h, alpha):
        return np.hypot(*(np.asarray(x_a) - np.asarray(x_h)).T) - np.asarray(alpha)


def test_a_registered_law_plugs_into_the_controller():
    rl.register_region_law("test_brake", "toy", _Brake)
    try:
        assert ("test_brake", "toy") in rl.available_region_laws()
        ctrl = make_controller("proposed", formulation="test_brake", backend="toy", alpha_max=0.5)
        assert isinstance(ctrl.law, _Brake) and ctrl.alpha_max == 0.5
        log = simulate(ScriptedOperator(), ctrl, seed=0, t_max=1.0)
        assert np.all(log.u_a == 0.0) and np.all(log.x_a == log.x_a[0])
        with pytest.raises(UnknownNameError, match="params='K'"):
            make_controller("proposed", formulation="test_brake", backend="toy", K=1.0)
    finally:
        rl._REGISTRY.pop(("test_brake", "toy"))
    assert ("test_brake", "toy") not in rl.available_region_laws()
    assert ("circle", "closed_form") in rl.available_region_laws()
    assert isinstance(Proposed().law, rl.CircleClosedForm)
