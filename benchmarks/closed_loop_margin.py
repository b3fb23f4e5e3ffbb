"""Measure the sampled-data margin of the reference law in closed loop (docs/paper-notes.md).

f = 0, g = I, explicit Euler at the paper's 2 ms step, random F-AC input, joystick motion and
gripper commands every 0.5 s, beta' = (alpha - beta)/eps with the contraction-rate limit.

    python benchmarks/closed_loop_margin.py --episodes 40 --rule derived
"""

from __future__ import annotations

import argparse

import numpy as np

from hcbf_qp import paper


def episode(seed: int, *, steps: int, dt: float, rule: str, v_max: float = 2.0) -> np.ndarray:
    """Rows (excursion beyond the boundary, beta, one step of travel) for each step that started inside."""
    rng = np.random.default_rng(seed)
    x_h = rng.normal(size=2)
    alpha_max, beta = 1.0, 0.8
    x_a = x_h + rng.uniform(0, 0.7) * beta * np.array([1.0, 0.0])
    rows = []
    u_c = xhd = np.zeros(2)
    alpha_cmd = 0.8
    every = max(1, round(0.5 / dt))
    for k in range(steps):
        if k % every == 0:
            u_c = rng.uniform(-2, 2, size=2)
            xhd = rng.uniform(-1, 1, size=2)
            alpha_cmd = float(rng.choice([0.0, 0.05, 0.3, 0.8, 1.0]))
        beta_dot = paper.limited_beta_rate(alpha_cmd, beta, 0.05, x_a, x_h, xhd, v_max=v_max, rule=rule)
        r = paper.proposed_law(x_a=x_a.tolist(), x_h=x_h.tolist(), alpha=beta, alpha_dot=beta_dot,
                               xh_dot=xhd.tolist(), u_c=u_c.tolist(), K=1.0, C=1.0, alpha_max=alpha_max)
        inside = r.inside
        travel = dt * (float(np.linalg.norm(r.u_a)) + float(np.linalg.norm(xhd)) + abs(beta_dot))
        x_a = x_a + dt * r.u_a
        x_h = x_h + dt * xhd
        beta = min(alpha_max, max(0.0, beta + dt * beta_dot))
        if inside and beta > 0:
            rows.append((float(np.linalg.norm(x_h - x_a)) - beta, beta, travel))
    return np.array(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--dt", type=float, default=0.002)
    ap.add_argument("--rule", choices=paper.CONTRACTION_RULES, default="derived")
    args = ap.parse_args()
    steps = round(args.seconds / args.dt)
    data = np.concatenate([episode(s, steps=steps, dt=args.dt, rule=args.rule) for s in range(args.episodes)])
    ex, beta, travel = data.T
    print(f"{args.episodes} episodes x {steps} steps at dt = {args.dt} s, rule = {args.rule}")
    print("| beta >= | worst excursion (m) | worst excursion / one step of travel |")
    print("|---|---|---|")
    for thr in (0.0, 1e-3, 5e-3, 1e-2, 5e-2):
        m = beta >= thr
        print(f"| {thr:g} m | {ex[m].max():.3g} | {np.max(ex[m] / travel[m]):.3f} |")


if __name__ == "__main__":
    main()
