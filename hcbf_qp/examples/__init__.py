"""Runnable examples beyond the paper's single integrator (docs/beyond.md).

Each module has a ``run(...)`` returning a :class:`~hcbf_qp.examples._loop.Trace` (the
closed loop, and every step's QP data for an independent check) and a ``main()``
(``python -m hcbf_qp.examples.<name>`` prints a summary):

* :mod:`hcbf_qp.examples.acc` -- adaptive cruise control, the CLF-CBF-QP of Ames et al.
  (2014) with the CBF-CLF-Helper demo's parameters;
* :mod:`hcbf_qp.examples.double_integrator` -- a 2-D double integrator around a moving,
  resizing obstacle through a high-order CBF;
* :mod:`hcbf_qp.examples.unicycle` -- a unicycle (state-dependent :math:`g(x)`) past two
  moving obstacles;
* :mod:`hcbf_qp.examples.rov` -- the paper's human-centred region on a BlueROV2 Heavy
  (mass, added mass, drag, thrust limits) through a high-order construction, under a
  pilot-like scenario and stress episodes.
"""
