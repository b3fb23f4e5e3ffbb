"""Fingerprints of the pilot figures (Figs. 4-6), recorded before :mod:`hcbf_qp.plots` moved below sim/.

``hcbf_qp.plots`` took the simulator's ``SimLog``; it now takes any object with the attributes
it draws (issue 15 item 3). ``python tests/_figure_golden.py`` recorded
``tests/data/figures_golden.json`` on main *before* that change (commit 6cf1c48), from synthetic
logs (deterministic arrays on the default scenario: no simulation, so a change to the
simulator's numbers elsewhere does not move them). ``tests/test_plots.py`` redraws them and
compares.

A fingerprint is everything a figure is made of, per axes: title, labels, limits, aspect, every
line (label, colour, width, style, alpha and a SHA-256 of its data), every collection and patch
(kind, label, colours and a SHA-256 of its vertices), every text and legend entry; per figure:
its size, suptitle and figure legends. It does not depend on fonts or the renderer.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

GOLDEN = Path(__file__).parent / "data" / "figures_golden.json"


def synthetic_log(controller: str, phase: float, trigger: bool = True) -> Any:
    """A deterministic SimLog on the default scenario: the vehicle weaves about the path."""
    from hcbf_qp.sim.loop import SimLog
    from hcbf_qp.sim.scenario import default_scenario

    sc = default_scenario()
    dt = 0.01
    pts = sc.path.sample(0.05)
    n = pts.shape[0]
    t = np.arange(n) * dt * 4.0
    s = np.linspace(0.0, sc.path.length, n)
    w = np.sin(0.3 * t + phase)
    x_a = pts + 0.2 * np.stack([w, np.cos(0.7 * t + phase)], axis=1)
    x_h = pts + 0.1 * np.stack([np.cos(0.2 * t), w], axis=1)
    u_c = np.gradient(pts, t, axis=0)
    u_h = 0.3 * np.stack([np.sin(1.3 * t + phase), np.cos(0.9 * t)], axis=1)
    u_a = u_c + u_h + 0.05 * np.stack([np.sign(np.sin(5 * t)), np.sin(11 * t)], axis=1)
    beta = 0.5 + 0.3 * np.sin(0.1 * t + phase) ** 2
    ob = sc.obstacle
    t_trig = float(t[n // 2]) if trigger else None
    obstacle_y = ob.path_y - ob.start_below + ob.speed * np.clip(t - (t_trig or 1e9), 0.0, None)
    zeros = np.zeros(n)
    return SimLog(
        t=t, x_a=x_a, x_h=x_h, u_c=u_c, u_h=u_h, u_a=u_a, u_b=u_a - u_c - u_h, alpha=beta, beta=beta,
        beta_dot=np.gradient(beta, t), intervenes=w > 0.5, phi=u_h, phi_h=zeros[:, None] + zeros[:, None],
        activation=zeros, theta=zeros, progress=s, obstacle_y=obstacle_y, controller=controller,
        dt=dt * 4.0, finished=True, t_trigger=t_trig, scenario=sc,
    )


def logs() -> dict[str, Any]:
    """The logs the golden figures are drawn from (three methods, one without an obstacle run)."""
    return {
        "simple_hsc": synthetic_log("simple_hsc", 0.0),
        "proposed": synthetic_log("proposed", 1.0),
        "automation": synthetic_log("automation", 2.0, trigger=False),
    }


def figures(source: dict[str, Any]) -> dict[str, Any]:
    """Figs. 4-6 drawn from ``source`` (a dict like :func:`logs`)."""
    from hcbf_qp import plots

    return {
        "fig4": plots.plot_trajectories(source, "Trajectories"),
        "fig4_one": plots.plot_trajectories({"proposed": source["proposed"]}),
        "fig5": plots.plot_region(source["proposed"], "Region"),
        "fig5_no_obstacle": plots.plot_region(source["automation"]),
        "fig6": plots.plot_inputs(source["proposed"], "Inputs"),
    }


def _sha(a: Any) -> str:
    arr = np.ascontiguousarray(np.asarray(a, dtype=float))
    return hashlib.sha256(arr.tobytes() + str(arr.shape).encode()).hexdigest()[:16]


def _num(v: Any) -> Any:
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_num(x) for x in np.asarray(v, dtype=float).ravel()]
    f = float(v)
    return f if not math.isfinite(f) else float(f"{f:.12g}")


def _colour(c: Any) -> Any:
    from matplotlib.colors import to_rgba_array

    return _num(to_rgba_array(c)) if c is not None and len(np.atleast_1d(c)) else None


def fingerprint(fig: Any) -> dict[str, Any]:
    """What ``fig`` is made of (see the module docstring), JSON-ready."""
    axes = []
    for ax in fig.axes:
        axes.append({
            "title": ax.get_title(),
            "xlabel": ax.get_xlabel(),
            "ylabel": ax.get_ylabel(),
            "xlim": _num(ax.get_xlim()),
            "ylim": _num(ax.get_ylim()),
            "aspect": str(ax.get_aspect()),
            "lines": [
                {"label": ln.get_label(), "colour": _colour(ln.get_color()), "lw": _num(ln.get_linewidth()),
                 "ls": ln.get_linestyle(), "alpha": ln.get_alpha(), "data": _sha(ln.get_xydata())}
                for ln in ax.get_lines()
            ],
            "collections": [
                {"kind": type(c).__name__, "label": c.get_label(), "face": _colour(c.get_facecolor()),
                 "alpha": c.get_alpha(), "data": [_sha(p.vertices) for p in c.get_paths()]}
                for c in ax.collections
            ],
            "patches": [
                {"kind": type(p).__name__, "label": p.get_label(), "face": _colour(p.get_facecolor()),
                 "data": _sha(p.get_path().vertices) if hasattr(p, "get_path") else None}
                for p in ax.patches
            ],
            "texts": [{"text": t.get_text(), "xy": _num(t.get_position())} for t in ax.texts],
            "legend": None if (lg := ax.get_legend()) is None else [t.get_text() for t in lg.get_texts()],
        })
    return {
        "size": _num(fig.get_size_inches()),
        "suptitle": fig._suptitle.get_text() if fig._suptitle is not None else None,
        "legends": [[t.get_text() for t in lg.get_texts()] for lg in fig.legends],
        "axes": axes,
    }


def current() -> dict[str, Any]:
    """Fingerprints of the figures the current code draws from :func:`logs`."""
    return {name: fingerprint(fig) for name, fig in figures(logs()).items()}


def record() -> None:
    """Write the golden file (run on the code whose figures are the reference)."""
    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    GOLDEN.write_text(json.dumps(current(), indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    record()
