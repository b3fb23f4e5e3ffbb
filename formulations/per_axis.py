r"""Per-axis authority: one barrier row per axis, :math:`|e_x| \le \alpha_x`, :math:`|e_y| \le \alpha_y`.

For each bounded axis :math:`k \in \{x, y\}` the paper's construction on the one-axis region
function

.. math::

    s_k = (x_{h,k} - x_{a,k})^2,\qquad \text{region } s_k < \alpha_k^2,\qquad
    \alpha_k = a_k\,\alpha\ \ (\text{or driven}),

gives its own row :math:`w_k^\top u_b \le q_k - i_k - j_k[\text{active}_k]` (eqs. 8-10 with
:math:`\alpha_{max,k} = a_k\alpha_{max}`, so each axis has the circle's authority
:math:`\alpha/\alpha_{max}`). The shield solves :math:`\min\|u_b\|^2` over both rows: a QP
(for :math:`g = I` the rows are orthogonal and the QP separates into two 1-D laws). An axis with
``a_k = None`` (or ``inf``) is unbounded and its row is dropped; with one row left the shield is
the 1-D law (closed form).

Parameters: ``K``, ``C``, ``alpha_max``; options ``axes = (a_x, a_y)`` (default (1, 1)),
``driven`` (the operator drives :math:`(\alpha_x, \alpha_y)`, context ``alpha_axes``).

When it helps: the per-axis authority the paper names as its next step ("LoHA adjusted
separately for each axis"): the operator may leave one axis to the automation and take the
other. Needs the QP with two rows.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from hcbf_qp.errors import OutOfRangeError
from hcbf_qp.formulation import Context, Formulation, Renamed, box_excursion, option_bool, option_pair
from hcbf_qp.region import Region

_LABELS = ("x", "y")


class PerAxis(Formulation):
    """A box of half-widths alpha_x, alpha_y: the paper's law once per axis, as QP rows."""

    name = "per_axis"
    n = 2
    defaults: ClassVar[dict[str, Any]] = {"axes": (1.0, 1.0), "driven": False}

    def validate(self, options: dict[str, Any]) -> dict[str, Any]:
        """``axes`` positive (``None``/``inf`` for an unbounded axis, at least one bounded)."""
        options["axes"] = option_pair("axes", options["axes"], allow_inf=True)
        options["driven"] = option_bool("driven", options["driven"])
        if all(a == math.inf for a in options["axes"]):
            raise OutOfRangeError("axes", options["axes"], "at least one bounded axis")
        return options

    @property
    def bounded(self) -> tuple[int, ...]:
        """Indices of the bounded axes."""
        return tuple(k for k, a in enumerate(self.options["axes"]) if a < math.inf)

    @property
    def row_count(self) -> int:
        """One row per bounded axis."""
        return len(self.bounded)

    @property
    def needs(self) -> tuple[str, ...]:
        """``alpha_axes`` when driven."""
        return ("alpha_axes",) if self.options["driven"] else ()

    @property
    def boundary_gain(self) -> float:
        r"""The corner's reach :math:`\\|(a_x, a_y)\\|` over the bounded axes (1 when driven)."""
        if self.options["driven"]:
            return 1.0
        return math.hypot(*(self.options["axes"][k] for k in self.bounded))

    def barriers(self) -> list[Any]:
        """One :class:`~hcbf_qp.region.RegionLaw` per bounded axis, its radius renamed ``alpha_<axis>``."""
        rows = []
        for k in self.bounded:
            lab = _LABELS[k]
            reg = Region(lambda x_a, x_h, k=k: (x_h[k] - x_a[k]) ** 2, self.dynamics, name=f"axis_{lab}")
            am = self.alpha_max * (1.0 if self.options["driven"] else self.options["axes"][k])
            rows.append(Renamed(self.region_law(reg, alpha_max=am), {"alpha": f"alpha_{lab}"}))
        return rows

    def params(self, ctx: Context) -> tuple[dict[str, Any], dict[str, Any]]:
        """The centre and one radius per bounded axis, with their rates."""
        p: dict[str, Any] = {"x_h": ctx.x_h}
        r: dict[str, Any] = {"x_h": ctx.xh_dot}
        for k in self.bounded:
            lab = _LABELS[k]
            if self.options["driven"]:
                p[f"alpha_{lab}"] = float(ctx.alpha_axes[k])  # type: ignore[index]
                r[f"alpha_{lab}"] = float(ctx.alpha_axes_dot[k])  # type: ignore[index]
            else:
                a = self.options["axes"][k]
                p[f"alpha_{lab}"] = a * ctx.alpha
                r[f"alpha_{lab}"] = a * ctx.alpha_dot
        return p, r

    def feature_size(self, alpha: Any, **fields: Any) -> np.ndarray:
        """The box's smallest half-width (m) over the bounded axes."""
        if self.options["driven"]:
            radii = np.asarray(fields["alpha_axes"], dtype=float)
            return radii[:, list(self.bounded)].min(axis=1)
        a = min(self.options["axes"][k] for k in self.bounded)
        return a * np.asarray(alpha, dtype=float)

    def excursion(self, x_a: Any, x_h: Any, alpha: Any, **fields: Any) -> np.ndarray:
        """Distance outside the box (m); inside, minus the smallest margin."""
        e = np.asarray(x_a, dtype=float) - np.asarray(x_h, dtype=float)
        if self.options["driven"]:
            radii = np.asarray(fields["alpha_axes"], dtype=float).copy()
            for k in range(2):
                if k not in self.bounded:
                    radii[:, k] = math.inf
        else:
            radii = np.asarray(alpha, dtype=float)[:, None] * np.asarray(self.options["axes"])[None, :]
        return box_excursion(e, radii)


FORMULATION = PerAxis
