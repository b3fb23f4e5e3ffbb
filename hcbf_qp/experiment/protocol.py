r"""The experiment's protocol: participant, conditions, counterbalanced order, practice, trials, files.

A **participant** is an id and nothing else (letters, digits, ``-`` and ``_``, up to 32
characters: no names, no personal data). A **condition** is a controller, written

* ``proposed`` (the paper's method: circle, closed form), ``simple_hsc`` (the paper's
  baseline), ``automation`` (F-AC alone), or
* ``proposed/FORMULATION[/BACKEND]`` for any region formulation and backend of hcbf-qp
  (``proposed/ellipse``, ``proposed/circle/casadi_daqp``; ``hcbf-qp compare-formulations``
  lists them), or a user's formulation as ``proposed/module:ClassName`` (a shape written in a
  notebook: ``parse_condition(MyShape)`` writes it so).

The **order** of the conditions is counterbalanced across participants by a balanced Latin
square (Williams design: every condition precedes every other equally often, for an even
number of conditions; for two conditions AB, BA): participant number :math:`i` (0, 1, 2, ...,
by default the number of participants already in the data folder) gets row :math:`i \bmod n`
(for an odd number :math:`n` of conditions the square has :math:`2n` rows, the second half
mirrored). Conditions are run in blocks: ``practice`` practice trials, then ``trials``
measured trials, then the next condition. A pause screen comes before every trial.

Files, in ``DIR/participant-ID/``: ``session.json`` (the plan, written first and rewritten
after every trial) and one file per trial, ``trial-NNN-CONDITION.npz`` (``-practice`` for
practice trials), each written atomically when the trial ends (:mod:`hcbf_qp.experiment.trial`).
A session started again with the same participant resumes at the first trial without a
complete file; the trials already written are never touched.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from .. import __version__
from .._validate import check_choice
from ..atomic import write_json
from ..errors import InvalidInputError, UnknownNameError
from ..formulation import Formulation, formulation_reference, make_formulation
from ..sim.controllers import CONTROLLERS, Automation, Proposed, SimpleHSC, make_controller

__all__ = [
    "Condition",
    "Protocol",
    "TrialPlan",
    "balanced_latin_square",
    "check_participant",
    "parse_condition",
    "plan_session",
]

_ID = re.compile(r"^[A-Za-z0-9_-]{1,32}$")


def check_participant(pid: Any) -> str:
    """Validate a participant id (module docstring); return it.

    Parameters
    ----------
    pid : str

    Raises
    ------
    InvalidInputError
        Not 1-32 letters, digits, ``-`` or ``_``.
    """
    if not isinstance(pid, str) or not _ID.match(pid):
        raise InvalidInputError(
            "participant", pid, "an id of 1-32 letters, digits, '-' or '_' (no names or other personal data)"
        )
    return pid


@dataclass(frozen=True)
class Condition:
    """A controller configuration.

    Attributes
    ----------
    name : str
        As written (module docstring); also the file-name tag (``/`` becomes ``+``).
    controller : str
        ``proposed``, ``simple_hsc`` or ``automation``.
    formulation, backend : str
        The proposed controller's formulation (a name, file or ``module:ClassName`` reference,
        as :class:`~hcbf_qp.sim.controllers.Proposed` takes it) and backend.
    rate_limit : str
        Contraction-limit rule of the proposed controller.
    """

    name: str
    controller: str
    formulation: str = "circle"
    backend: str = "closed_form"
    rate_limit: str = "derived"

    @property
    def tag(self) -> str:
        """The name as it appears in file names (``/`` and ``:`` become ``+``)."""
        return self.name.replace("/", "+").replace(":", "+")

    def make(self) -> Proposed | SimpleHSC | Automation:
        """A fresh controller (compiled once, before the trial's loop)."""
        if self.controller == "proposed":
            return make_controller(
                "proposed", formulation=self.formulation, backend=self.backend, rate_limit=self.rate_limit
            )
        return make_controller(self.controller)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)


def parse_condition(text: Any, *, rate_limit: str = "derived") -> Condition:
    """A :class:`Condition` from its written form (module docstring).

    Parameters
    ----------
    text : str or Formulation subclass
        The written form; a :class:`~hcbf_qp.formulation.Formulation` subclass stands for
        ``proposed/module:ClassName`` (:func:`~hcbf_qp.formulation.formulation_reference`).
    rate_limit : {"derived", "as_printed"}
        The proposed controller's contraction-limit rule.

    Raises
    ------
    UnknownNameError
        Unknown controller, formulation or backend.
    """
    if isinstance(text, type) and issubclass(text, Formulation):
        text = "proposed/" + formulation_reference(text)
    if not isinstance(text, str) or not text:
        raise InvalidInputError("condition", text, "a condition such as 'proposed' or 'proposed/ellipse'")
    parts = text.split("/")
    ctrl = parts[0]
    check_choice("condition", ctrl, CONTROLLERS)
    if ctrl != "proposed":
        if len(parts) > 1:
            raise InvalidInputError("condition", text, f"{ctrl!r} alone (it has no region law)")
        return Condition(text, ctrl)
    if len(parts) > 3:
        raise InvalidInputError("condition", text, "proposed[/FORMULATION[/BACKEND]]")
    form = parts[1] if len(parts) > 1 else "circle"
    try:
        backends = make_formulation(form).backends()
    except UnknownNameError as exc:
        raise UnknownNameError(
            "condition", text, "proposed/FORMULATION[/BACKEND] with a formulation: " + exc.expected
        ) from None
    if len(parts) > 2:
        backend = parts[2]
    elif "closed_form" in backends:
        backend = "closed_form"
    else:
        backend = "casadi_daqp" if "casadi_daqp" in backends else backends[0]
    if backend not in backends:
        raise UnknownNameError(
            "condition",
            text,
            f"a backend of formulation {form!r}: " + ", ".join(repr(b) for b in backends),
        )
    return Condition(text, "proposed", form, backend, rate_limit)


def balanced_latin_square(n: int) -> list[list[int]]:
    """Rows of a balanced Latin square of ``n`` conditions (``2n`` rows for odd ``n``).

    Parameters
    ----------
    n : int
        Number of conditions, ``>= 1``.
    """
    if n < 1:
        raise InvalidInputError("n", n, "at least one condition")
    first = [0]
    lo, hi = 1, n - 1
    for j in range(1, n):
        if j % 2:
            first.append(lo)
            lo += 1
        else:
            first.append(hi)
            hi -= 1
    rows = [[(c + r) % n for c in first] for r in range(n)]
    if n % 2:
        rows += [list(reversed(r)) for r in rows]
    return rows


@dataclass(frozen=True)
class TrialPlan:
    """One planned trial.

    Attributes
    ----------
    number : int
        1-based position in the session.
    condition : Condition
    practice : bool
    seed : int
        Seed of anything random in the trial (the scripted operator's noise).
    """

    number: int
    condition: Condition
    practice: bool
    seed: int

    @property
    def filename(self) -> str:
        """``trial-NNN-CONDITION[-practice].npz``."""
        return f"trial-{self.number:03d}-{self.condition.tag}{'-practice' if self.practice else ''}.npz"


@dataclass(frozen=True)
class Protocol:
    """What a session runs.

    Attributes
    ----------
    conditions : tuple of Condition
        At least one, no duplicates.
    trials : int
        Measured trials per condition, ``>= 1``.
    practice : int
        Practice trials per condition before its measured ones, ``>= 0``.
    t_max : float
        Cap on a trial's time (s).
    seed : int
        Base seed (trial seeds are ``seed + 1000 * participant_number + trial number``).
    """

    conditions: tuple[Condition, ...]
    trials: int = 3
    practice: int = 1
    t_max: float = 150.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.conditions:
            raise InvalidInputError("conditions", self.conditions, "at least one condition")
        names = [c.name for c in self.conditions]
        if len(set(names)) != len(names):
            raise InvalidInputError("conditions", names, "no condition twice")
        if isinstance(self.trials, bool) or not isinstance(self.trials, int) or self.trials < 1:
            raise InvalidInputError("trials", self.trials, "an int >= 1")
        if isinstance(self.practice, bool) or not isinstance(self.practice, int) or self.practice < 0:
            raise InvalidInputError("practice", self.practice, "an int >= 0")
        if not (isinstance(self.t_max, (int, float)) and self.t_max > 0):
            raise InvalidInputError("t_max", self.t_max, "a time > 0 (s)")


def plan_session(protocol: Protocol, participant_number: int) -> tuple[list[int], list[TrialPlan]]:
    """The order of the conditions and every trial for participant number ``participant_number``.

    Parameters
    ----------
    protocol : Protocol
    participant_number : int
        0-based; selects the row of the balanced Latin square.

    Returns
    -------
    (list of int, list of TrialPlan)
        The condition order (indices into ``protocol.conditions``) and the trials.
    """
    if (
        isinstance(participant_number, bool)
        or not isinstance(participant_number, int)
        or participant_number < 0
    ):
        raise InvalidInputError("participant_number", participant_number, "an int >= 0")
    rows = balanced_latin_square(len(protocol.conditions))
    order = rows[participant_number % len(rows)]
    plan: list[TrialPlan] = []
    num = 0
    for ci in order:
        cond = protocol.conditions[ci]
        for j in range(protocol.practice + protocol.trials):
            num += 1
            plan.append(
                TrialPlan(num, cond, j < protocol.practice, protocol.seed + 1000 * participant_number + num)
            )
    return order, plan


def participant_dir(root: str | Path, participant: str) -> Path:
    """``root/participant-ID``.

    Parameters
    ----------
    root : str or Path
        The data folder.
    participant : str
    """
    return Path(root) / f"participant-{check_participant(participant)}"


def count_participants(root: str | Path) -> int:
    """Participants already in the data folder (``participant-*`` folders with a ``session.json``).

    Parameters
    ----------
    root : str or Path
    """
    r = Path(root)
    if not r.is_dir():
        return 0
    return sum(1 for p in r.glob("participant-*") if (p / "session.json").is_file())


def write_session(
    folder: Path,
    participant: str,
    number: int,
    protocol: Protocol,
    order: list[int],
    plan: list[TrialPlan],
    done: list[dict[str, Any]],
    extra: dict[str, Any],
) -> Path:
    """Write ``session.json`` atomically (the plan and what has been done).

    Parameters
    ----------
    folder : Path
        The participant's folder.
    participant : str
    number : int
        Participant number (the Latin-square row).
    protocol : Protocol
    order : list of int
    plan : list of TrialPlan
    done : list of dict
        One entry per trial written (file, outcome, message).
    extra : dict
        Input device, scenario, hcbf-qp options.
    """
    doc = {
        "hcbf_qp_version": __version__,
        "participant": participant,
        "participant_number": number,
        "conditions": [c.to_dict() for c in protocol.conditions],
        "order": [protocol.conditions[i].name for i in order],
        "trials_per_condition": protocol.trials,
        "practice_per_condition": protocol.practice,
        "t_max": protocol.t_max,
        "seed": protocol.seed,
        "plan": [
            {
                "number": p.number,
                "condition": p.condition.name,
                "practice": p.practice,
                "file": p.filename,
                "seed": p.seed,
            }
            for p in plan
        ],
        "done": done,
        **extra,
    }
    return write_json(folder / "session.json", doc)
