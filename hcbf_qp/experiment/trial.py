r"""A bench trial on disk: the simulator's :class:`~hcbf_qp.sim.loop.SimLog` and the bench's own record.

One trial is one ``.npz`` file (numpy's zip of arrays, no pickling), written atomically
through :func:`hcbf_qp.atomic.write_bytes`, so a crash loses at most the trial in progress
and a reader never sees half a file. It holds

* every array of :data:`~hcbf_qp.sim.loop.LOG_FIELDS`, exactly as the simulator's log
  (``x_a``, ``phi``, ``theta``, ...; one row per 2 ms control step); the law's switch is
  stored twice, as ``intervenes`` and under its old name ``active`` (for readers of the
  previous release; ``docs/names.md``), and a file with ``active`` alone (written before the
  rename) still loads;
* ``periods``: the measured wall-clock period of every control step (s), for the jitter;
* ``haptic_t``, ``haptic_tau``: the HSC guidance torque the bench asked the device to render
  (the haptic recorder), one row per render update (``render_period``, 100 Hz);
* ``meta``: one JSON document (a 0-d string array): hcbf-qp's version, the participant,
  condition, trial number and practice flag, the controller's configuration, the device
  parameters, the scenario's arguments, the input device and the haptic class, the timing
  summary and the trial's outcome (``"complete"``, ``"finished"`` or why it ended).

:func:`load_trial` rebuilds the :class:`SimLog` (its scenario from the stored arguments), so
the analysis, :func:`~hcbf_qp.sim.metrics.compute_metrics`, the figures and
:func:`~hcbf_qp.sim.loop.replay` read a bench trial exactly as a simulated run.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..atomic import write_bytes
from ..errors import HcbfError, InvalidInputError
from ..sim.loop import LOG_FIELDS, SimLog
from ..sim.scenario import default_scenario

__all__ = [
    "FORMAT",
    "BenchError",
    "DeviceLostError",
    "TrialRecord",
    "load_trial",
    "save_trial",
    "timing_summary",
]

FORMAT = "hcbf-qp bench trial 1"
"""The ``meta["format"]`` of a trial file."""


class BenchError(HcbfError, RuntimeError):
    """The bench could not run or finish a trial (device, display or disk); the message says why."""


class DeviceLostError(BenchError):
    """The input device went away (unplugged) during a trial."""


def timing_summary(periods: np.ndarray, dt: float) -> dict[str, float | int]:
    r"""Median, 99th percentile and worst control period (ms) and the late steps.

    Parameters
    ----------
    periods : ndarray (M,)
        Measured periods between successive control steps (s).
    dt : float
        The nominal period (s).

    Returns
    -------
    dict
        ``steps``, ``median_ms``, ``p99_ms``, ``worst_ms``, ``jitter_p99_ms``
        (:math:`p_{99} - \Delta t`), ``late`` (periods over :math:`1.5\,\Delta t`).
    """
    p = np.asarray(periods, dtype=float)
    if p.size == 0:
        return {"steps": 0, "median_ms": 0.0, "p99_ms": 0.0, "worst_ms": 0.0, "jitter_p99_ms": 0.0, "late": 0}
    med = float(np.median(p))
    p99 = float(np.percentile(p, 99))
    return {
        "steps": int(p.size),
        "median_ms": 1e3 * med,
        "p99_ms": 1e3 * p99,
        "worst_ms": 1e3 * float(p.max()),
        "jitter_p99_ms": 1e3 * (p99 - dt),
        "late": int(np.count_nonzero(p > 1.5 * dt)),
    }


@dataclass
class TrialRecord:
    """One trial: the simulator's log and what only the bench knows.

    Attributes
    ----------
    log : SimLog
    periods : ndarray (M,)
        Wall-clock control periods (s).
    haptic_t : ndarray (H,)
        Times of the render updates (s, task time).
    haptic_tau : ndarray (H, 2)
        HSC torque asked of the device (N m), (left/right, fore/aft).
    meta : dict
        The trial's description (module docstring); JSON-ready.
    """

    log: SimLog
    periods: np.ndarray
    haptic_t: np.ndarray
    haptic_tau: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def participant(self) -> str:
        """The participant id."""
        return str(self.meta.get("participant", ""))

    @property
    def condition(self) -> str:
        """The condition's name."""
        return str(self.meta.get("condition", ""))

    @property
    def complete(self) -> bool:
        """The trial ran to the end of the task or its time cap (not aborted, not a device loss)."""
        return self.meta.get("outcome") in ("finished", "time_cap")


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def save_trial(path: str | Path, record: TrialRecord) -> Path:
    """Write ``record`` to ``path`` (``.npz``) atomically.

    Parameters
    ----------
    path : str or Path
        The trial file.
    record : TrialRecord

    Returns
    -------
    Path

    Raises
    ------
    OSError
        The file could not be written (the target is left as it was: absent or the old file).
    """
    log = record.log
    meta = dict(record.meta)
    meta.update(
        format=FORMAT,
        hcbf_qp_version=__version__,
        controller=log.controller,
        dt=log.dt,
        finished=bool(log.finished),
        t_trigger=log.t_trigger,
        log_meta=log.meta,
    )
    arrays = {name: getattr(log, name) for name in LOG_FIELDS}
    arrays["active"] = log.intervenes  # the old name of the column, kept for one release (docs/names.md)
    arrays["periods"] = np.asarray(record.periods, dtype=float)
    arrays["haptic_t"] = np.asarray(record.haptic_t, dtype=float)
    arrays["haptic_tau"] = np.asarray(record.haptic_tau, dtype=float).reshape(-1, 2)
    arrays["meta"] = np.array(json.dumps(_jsonable(meta), allow_nan=False, sort_keys=True))
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    return write_bytes(path, buf.getvalue())


def load_trial(path: str | Path) -> TrialRecord:
    """Read a trial file written by :func:`save_trial`.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    TrialRecord

    Raises
    ------
    InvalidInputError
        Not a readable bench trial file (the message says what is missing).
    """
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as exc:
        raise InvalidInputError("path", str(p), "a bench trial file (.npz)", str(exc)) from exc
    if "intervenes" not in data and "active" in data:  # written before the rename (docs/names.md)
        data["intervenes"] = data["active"]
    missing = [n for n in (*LOG_FIELDS, "meta", "periods", "haptic_t", "haptic_tau") if n not in data]
    if missing:
        raise InvalidInputError("path", str(p), "a bench trial file", f"missing arrays {missing}")
    meta = json.loads(str(data["meta"]))
    if meta.get("format") != FORMAT:
        raise InvalidInputError("path", str(p), f"format {FORMAT!r}", f"found {meta.get('format')!r}")
    sargs = dict(meta.get("scenario") or {})
    if "origin" in sargs:
        sargs["origin"] = tuple(sargs["origin"])
    scenario = default_scenario(**sargs)
    log = SimLog(
        **{name: data[name] for name in LOG_FIELDS},
        controller=str(meta["controller"]),
        dt=float(meta["dt"]),
        finished=bool(meta["finished"]),
        t_trigger=None if meta.get("t_trigger") is None else float(meta["t_trigger"]),
        scenario=scenario,
        meta=dict(meta.get("log_meta") or {}),
    )
    return TrialRecord(
        log=log, periods=data["periods"], haptic_t=data["haptic_t"], haptic_tau=data["haptic_tau"], meta=meta
    )
