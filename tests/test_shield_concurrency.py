"""One shield stepped from several threads gives the sequential answers (issue 10, item 4).

Without the shield's lock, two threads interleave writes into the same barrier buffers, kernel
arrays and fused Function buffers: answers mix silently (and CasADi's DAQP with limits was seen
to crash). The switch interval is made tiny so that the threads really do interleave.
"""

from __future__ import annotations

import sys
import threading

import numpy as np
import pytest

from hcbf_qp import solvers
from hcbf_qp.crosscheck import random_cases
from hcbf_qp.region import circle
from hcbf_qp.shield import InputLimits, Shield

LAW = circle().law(K=1.0, C=1.0, alpha_max=2.0)
AVAILABLE = solvers.available_backends()
CASES = [
    (list(c.x_a), list(c.u_c), {"x_h": list(c.x_h), "alpha": c.alpha},
     {"x_h": list(c.xh_dot), "alpha": c.alpha_dot})
    for c in random_cases(300, seed=3)
]
CONFIGS = [
    ("closed_form", None),
    ("casadi_daqp", None),
    ("casadi_daqp", InputLimits.symmetric(1.5, 2)),
    ("daqp_native", None),
    ("daqp_native", InputLimits.symmetric(1.5, 2)),
]


@pytest.mark.parametrize(("backend", "limits"), [c for c in CONFIGS if c[0] in AVAILABLE],
                         ids=[f"{b}-{'limits' if lim else 'free'}" for b, lim in CONFIGS if b in AVAILABLE])
def test_concurrent_steps_equal_sequential(backend, limits):
    sh = Shield(LAW, backend=backend, input_limits=limits, infeasible="relax")
    seq = [sh.step(*a).u_b.copy() for a in CASES]
    n_threads, rounds = 3, 2
    out: list[list[np.ndarray | None]] = [[None] * len(CASES) for _ in range(n_threads)]
    errors: list[BaseException] = []
    start = threading.Barrier(n_threads)

    def work(t: int) -> None:
        try:
            start.wait()
            order = range(len(CASES)) if t % 2 == 0 else reversed(range(len(CASES)))
            for _ in range(rounds):
                for k in order:
                    out[t][k] = sh.step(*CASES[k]).u_b.copy()
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    saved = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        threads = [threading.Thread(target=work, args=(t,)) for t in range(n_threads)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    finally:
        sys.setswitchinterval(saved)
    assert not errors, errors
    tol = 10 * sh.tolerance
    bad = [(t, k) for t in range(n_threads) for k in range(len(CASES))
           if not np.allclose(out[t][k], seq[k], rtol=tol, atol=tol * max(1.0, float(np.abs(seq[k]).max())))]
    total = n_threads * len(CASES)
    assert not bad, f"{len(bad)} of {total} concurrent answers differ from the sequential ones"


def test_the_lock_is_reentrant_and_per_shield():
    a = Shield(LAW, backend="closed_form")
    b = Shield(LAW, backend="closed_form")
    assert a._lock is not b._lock
    with a._lock:  # a caller holding the shield's lock may still step it (RLock)
        assert a.step(*CASES[0]).status.name == "OPTIMAL"
