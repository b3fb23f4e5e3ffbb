r"""The built-in formulations, one file each (installed as :mod:`hcbf_qp.formulations`).

Each module defines a :class:`hcbf_qp.formulation.Formulation` subclass and names it
``FORMULATION``; :func:`hcbf_qp.formulation.load_formulation` finds it by the file's name.
Copy a file to define a new shape (``docs/formulations.md``).

=================  ===========================================================================
``circle``         the paper: :math:`s = \|x_h - x_a\|^2`, eqs. 6-10 (equal to ``paper.proposed_law``)
``circle_no_j``    the paper's law without the Sontag-type term :math:`J` (eq. 10)
``zeroing``        the standard zeroing CBF :math:`h = \alpha^2 - s`, :math:`\dot h \ge -\gamma h`
``ellipse``        per-axis radii, optionally rotated to the path tangent
``superellipse``   a p-norm region: p = 2 the circle (or ellipse), large p close to a box
``per_axis``       one row per axis, :math:`|e_k| \le \alpha_k` (needs the QP)
``sphere3d``       the paper's law for a 3-D vehicle (depth included)
``input_limited``  the paper's law with asymmetric per-axis limits on the applied input
``obstacle``       a hard moving-obstacle row composed with the relaxable human-centred row
=================  ===========================================================================
"""
