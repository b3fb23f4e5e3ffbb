"""Regenerate the README's pictures: ``python docs/make_readme_figures.py`` (about 10 s).

* ``docs/img/trajectories.png``: the pilot experiment's Fig. 4 for operator 0 (seed 0);
* ``docs/img/ub_field.png``: the paper's law over the plane, the field of ``u_a = u_c + u_b``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from hcbf_qp import paper
from hcbf_qp.plots import plot_trajectories, save_figure
from hcbf_qp.sim import CohortConfig, run_cohort

OUT = Path(__file__).resolve().parent / "img"


def ub_field() -> Figure:
    """Streamlines of u_a over the plane for the circle, coloured by |u_b|."""
    n = 161
    xs = np.linspace(-2.0, 2.0, n)
    X, Y = np.meshgrid(xs, xs)
    x_a = np.column_stack([X.ravel(), Y.ravel()])
    u_c = np.array([1.0, 0.3])  # the automation drives right and up
    res = paper.proposed_law_batch(
        x_a=x_a, x_h=np.zeros(2), alpha=1.0, alpha_dot=-0.2, xh_dot=np.array([0.0, 0.0]), u_c=u_c,
        K=2.0, C=1.0, alpha_max=1.5,
    )
    ua = res.u_a
    mag = np.linalg.norm(res.u_b, axis=1).reshape(n, n)
    fig = Figure(figsize=(6.4, 5.4), layout="constrained")
    ax = fig.subplots()
    strm = ax.streamplot(xs, xs, ua[:, 0].reshape(n, n), ua[:, 1].reshape(n, n),
                         color=np.log10(mag + 1e-3), cmap="viridis", density=1.4, linewidth=0.9)
    cb = fig.colorbar(strm.lines, ax=ax)
    cb.set_label(r"$\log_{10}(|u_b| + 10^{-3})$  [m/s]")
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(t), np.sin(t), "r-", lw=2, label=r"region boundary $|x_a - x_h| = \alpha$")
    ax.plot(0, 0, "r+", ms=12, mew=2, label=r"centre $x_h$")
    ax.annotate("", xy=(1.6, 1.75), xytext=(0.8, 1.5),
                arrowprops=dict(arrowstyle="->", color="k", lw=1.5))
    ax.text(0.75, 1.62, r"$u_c$", fontsize=11)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ax.set_title(r"The paper's law: $u_a = u_c + u_b$ ($\alpha = 1$ m shrinking at 0.2 m/s)")
    ax.legend(loc="lower left", fontsize=8)
    return fig


def main() -> None:
    """Write both pictures into ``docs/img``."""
    OUT.mkdir(parents=True, exist_ok=True)
    save_figure(ub_field(), OUT / "ub_field.png", dpi=90)
    res = run_cohort(CohortConfig(operators=1, seed=0))
    save_figure(plot_trajectories(res.logs, title="Trajectories, simulated operator 0"),
                OUT / "trajectories.png", dpi=80)
    print("wrote", OUT / "ub_field.png", OUT / "trajectories.png")


if __name__ == "__main__":
    main()
