"""The human-in-the-loop bench: the paper's experiment with a real joystick and real people.

``hcbf-qp experiment run`` runs participants on SDL2 (PySDL2 with the ``pysdl2-dll`` wheel:
``pip install "hcbf-qp[bench]"``); ``hcbf-qp experiment analyze DIR`` gives Table 1, paired
comparisons across participants, Figs. 4-6 and the loop timing. See ``docs/bench.md``.

Modules: :mod:`~hcbf_qp.experiment.trial` (a trial on disk: the simulator's log),
:mod:`~hcbf_qp.experiment.protocol` (participants, conditions, counterbalancing),
:mod:`~hcbf_qp.experiment.analysis` (no SDL needed); :mod:`~hcbf_qp.experiment.devices`
(joystick, game controller, keyboard, mouse, virtual joystick; the mapping file),
:mod:`~hcbf_qp.experiment.haptics` (constant force, rumble, recorder),
:mod:`~hcbf_qp.experiment.window` (drawing) and :mod:`~hcbf_qp.experiment.bench` (the
real-time loop), which need PySDL2. Importing this package imports none of them.
"""
