"""Figs. 4-6: unchanged since they moved below the simulator, drawn from any run log, bad logs refused.

``tests/_figure_golden.py`` says how the golden fingerprints were recorded (on main, before the
figures stopped importing the simulator's ``SimLog``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from _figure_golden import GOLDEN, figures, fingerprint, logs, synthetic_log
from matplotlib.backends.backend_agg import FigureCanvasAgg

from hcbf_qp import plots
from hcbf_qp._layers import import_graph, layer_of
from hcbf_qp.errors import InvalidInputError, ShapeError

ROOT = Path(__file__).resolve().parents[1]


def _plain(log):
    """The same run as plain attributes: no SimLog, Scenario, Path or Area in sight."""

    class PlainPath:
        def __init__(self, path):
            self.length = float(path.length)
            self._pts = {0.05: np.array(path.sample(0.05))}

        def sample(self, ds=0.05):
            return self._pts[ds]

    sc = log.scenario
    scenario = SimpleNamespace(
        path=PlainPath(sc.path),
        areas=[SimpleNamespace(name=a.name, s_start=a.s_start, s_end=a.s_end) for a in sc.areas],
        obstacle=SimpleNamespace(**{k: getattr(sc.obstacle, k)
                                    for k in ("track_x", "path_y", "start_below", "speed", "radius")}),
    )
    arrays = {k: np.array(getattr(log, k)) for k in plots._SERIES}
    return SimpleNamespace(**arrays, dt=float(log.dt), t_trigger=log.t_trigger, scenario=scenario)


def _pixels(fig) -> np.ndarray:
    canvas = FigureCanvasAgg(fig)
    fig.set_dpi(40)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba()).copy()


def test_figures_are_unchanged_since_main():
    golden = json.loads(GOLDEN.read_text(encoding="utf-8"))
    got = {name: fingerprint(fig) for name, fig in figures(logs()).items()}
    assert set(got) == set(golden)
    for name in golden:
        assert got[name] == golden[name], name


def test_the_fingerprint_sees_a_changed_figure():
    golden = json.loads(GOLDEN.read_text(encoding="utf-8"))
    src = logs()
    src["proposed"].beta = src["proposed"].beta * (1 + 1e-12)  # one ulp-scale change of the band
    assert fingerprint(plots.plot_region(src["proposed"], "Region")) != golden["fig5"]
    fig = plots.plot_inputs(logs()["proposed"], "Inputs")
    fig.axes[0].get_lines()[0].set_color("tab:olive")
    assert fingerprint(fig) != golden["fig6"]


def test_a_plain_log_draws_the_same_figures_as_a_simlog():
    src = logs()
    plain = {k: _plain(v) for k, v in src.items()}
    a, b = figures(src), figures(plain)
    for name in a:
        assert fingerprint(a[name]) == fingerprint(b[name]), name
        assert np.array_equal(_pixels(a[name]), _pixels(b[name])), name


def test_plots_sits_below_the_simulator_and_imports_none_of_it():
    deps = import_graph(ROOT)["hcbf_qp.plots"]
    assert {layer_of(d).name for d in deps if d != "hcbf_qp"} <= {"base"}, deps
    assert layer_of("hcbf_qp.plots").rank < layer_of("hcbf_qp.sim.loop").rank
    code = "import sys, hcbf_qp.plots; print(sorted(m for m in sys.modules if m.startswith('hcbf_qp.sim')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_bad_logs_are_refused_before_drawing():
    good = _plain(synthetic_log("proposed", 0.0))
    with pytest.raises(InvalidInputError, match="mapping"):
        plots.plot_trajectories([good])
    with pytest.raises(InvalidInputError, match="at least one"):
        plots.plot_trajectories({})
    no_beta = SimpleNamespace(**{k: v for k, v in vars(good).items() if k != "beta"})
    with pytest.raises(InvalidInputError, match="missing: beta") as e:
        plots.plot_region(no_beta)
    assert e.value.argument == "log"
    with pytest.raises(InvalidInputError, match=r"logs\['p'\]") as e:
        plots.plot_trajectories({"p": SimpleNamespace(t=good.t)})
    assert "x_a" in str(e.value) and "scenario" in str(e.value)
    for attr, plot in (("t_trigger", lambda lg: plots.plot_trajectories({"p": lg})),
                       ("dt", plots.plot_inputs), ("scenario", plots.plot_region)):
        lacking = SimpleNamespace(**{k: v for k, v in vars(good).items() if k != attr})
        with pytest.raises(InvalidInputError, match=f"missing: {attr}"):
            plot(lacking)
    short = SimpleNamespace(**{**vars(good), "x_h": good.x_h[:-1]})
    with pytest.raises(ShapeError, match=r"log\.x_h"):
        plots.plot_region(short)
    flat = SimpleNamespace(**{**vars(good), "u_a": good.u_a[:, 0]})
    with pytest.raises(ShapeError, match=r"log\.u_a"):
        plots.plot_inputs(flat)
    empty = SimpleNamespace(**{**vars(good), "t": np.zeros(0)})
    with pytest.raises(ShapeError, match="N >= 1"):
        plots.plot_region(empty)
    for dt in (0.0, -1.0, float("nan"), float("inf"), True, "0.01"):
        with pytest.raises(InvalidInputError, match=r"log\.dt"):
            plots.plot_inputs(SimpleNamespace(**{**vars(good), "dt": dt}))


def test_save_figure_is_atomic(tmp_path, monkeypatch):
    fig = plots.plot_region(synthetic_log("proposed", 0.0))
    target = plots.save_figure(fig, tmp_path / "fig5.png")
    before = target.read_bytes()
    assert before[:8] == b"\x89PNG\r\n\x1a\n"

    def dies_halfway(path, **kw):
        Path(path).write_bytes(b"\x89PNG half")
        raise KeyboardInterrupt

    monkeypatch.setattr(fig, "savefig", dies_halfway)
    with pytest.raises(KeyboardInterrupt):
        plots.save_figure(fig, target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig5.png"]  # no temporary left behind
