"""The certificate's row inputs (G, h) and (A, b): one check for both pairs, the same words as before."""

from __future__ import annotations

import numpy as np
import pytest

from hcbf_qp.certificate import certify
from hcbf_qp.errors import InvalidInputError, ShapeError

P = np.eye(2)
q = np.array([-1.0, 0.0])


def test_a_matrix_without_its_vector_names_the_missing_one():
    for kw, missing in (({"G": [[1.0, 0.0]]}, "h"), ({"h": [1.0]}, "G"), ({"A": [[1.0, 0.0]]}, "b"),
                        ({"b": [1.0]}, "A")):
        with pytest.raises(InvalidInputError) as e:
            certify(P, q, x=[1.0, 0.0], tol=1e-9, **kw)
        assert e.value.argument == missing
        pair = "G and h" if missing in "Gh" else "A and b"
        assert f"expected {pair} given together" in str(e.value)


@pytest.mark.parametrize(("name", "vec", "count"), [("G", "h", "r"), ("A", "b", "e")])
def test_row_shapes_are_checked_with_the_pairs_own_names(name, vec, count):
    words = rf"{name} of shape \({count}, 2\) and {vec} of shape \({count},\)"
    for M, v in (([[1.0, 0.0, 0.0]], [1.0]), ([[1.0, 0.0]], [1.0, 2.0])):
        with pytest.raises(ShapeError, match=words):
            certify(P, q, x=[1.0, 0.0], tol=1e-9, **{name: M, vec: v})


def test_rows_given_as_a_pair_are_certified_and_empty_rows_are_none():
    # min 1/2|x|^2 - x0  s.t.  x0 <= 0.5 (active: z = 0.5), x1 = 0 (y free: 0)
    c = certify(P, q, G=[[1.0, 0.0]], h=[0.5], A=[[0.0, 1.0]], b=[0.0], x=[0.5, 0.0], tol=1e-9)
    assert c.ok and c.z == pytest.approx((0.5,)) and c.active == (0,)
    wrong = certify(P, q, G=[[1.0, 0.0]], h=[0.5], A=[[0.0, 1.0]], b=[0.0], x=[0.6, 0.0], tol=1e-9)
    assert not wrong.ok  # infeasible answer: the check can fail
    empty = certify(P, q, G=np.zeros((0, 2)), h=np.zeros(0), A=np.zeros((0, 2)), b=np.zeros(0),
                    x=[1.0, 0.0], tol=1e-9)
    plain = certify(P, q, x=[1.0, 0.0], tol=1e-9)
    assert empty.ok and plain.ok and empty.z == plain.z == ()
