r"""The paper's law for a 3-D vehicle: the circle becomes a sphere, depth included.

.. math::

    s = \|x_h - x_a\|^2,\quad x_a, x_h \in \mathbb{R}^3,\qquad
    \dot x_a = u_c + u_b\ \ (f = 0,\ g = I_3),

with eqs. 6-10 unchanged (the construction never uses the dimension). Restricted to a plane
(zero depth offsets and rates) it equals the circle.

Parameters and options: as ``circle``. Context vectors have three components (east, north,
depth; m and m/s). In the planar pilot task the simulator embeds the vehicle at zero depth, so
the sphere acts exactly like the circle there: a live check of the restriction.

When it helps: an underwater vehicle whose operator also sets depth; one row, closed form.
"""

from __future__ import annotations

from hcbf_qp.formulations.circle import Circle


class Sphere3D(Circle):
    """A sphere of radius alpha around x_h for a 3-D single integrator (the paper's law in 3-D)."""

    name = "sphere3d"
    n = 3


FORMULATION = Sphere3D
