"""Drawing of a solution: the rover, its wheels at their steer angles, velocities and the ICR.

Uses matplotlib's object API (no pyplot) so it works headless and never touches a GUI backend.
"""

from __future__ import annotations

import math
import textwrap

from matplotlib.figure import Figure
from matplotlib.patches import Polygon, Rectangle, Wedge

from archimede_kinematics.ik import Solution
from archimede_kinematics.model import KinematicModel


def _wheel_outline(x, y, steer, length, width):
    c, s = math.cos(steer), math.sin(steer)
    hl, hw = length / 2, width / 2
    corners = [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]
    return [(x + c * px - s * py, y + s * px + c * py) for px, py in corners]


def draw(ax, model: KinematicModel, sol: Solution, wheel_width: float) -> None:
    a, h = model.half_wheelbase, model.half_track
    ax.add_patch(Rectangle((-a, -h), 2 * a, 2 * h, fill=False, ec="0.4", lw=1.5))
    ax.annotate("", xy=(a * 0.6, 0), xytext=(0, 0), arrowprops={"arrowstyle": "->", "color": "0.6"})
    t = sol.realised
    speed = max(math.hypot(*model.wheel_velocity(i, t.vx, t.vy, t.wz)) for i in range(4))
    arrow = (0.5 * a / speed) if speed > 0 else 0.0
    for i, w in enumerate(model.wheels):
        x, y = model.positions[i]
        # The admissible steering sector (and its pi-turned twin, driven backwards).
        for base in (0.0, 180.0):
            ax.add_patch(Wedge((x, y), 2.2 * model.radius, base + math.degrees(model.lower[i]),
                               base + math.degrees(model.upper[i]), color="tab:green", alpha=0.12, lw=0))
        limited = sol.limiting_wheel == w
        ax.add_patch(Polygon(_wheel_outline(x, y, sol.steer[i], 2 * model.radius, wheel_width),
                             closed=True, fc="tab:red" if limited else "0.2", ec="k"))
        ux, uy = model.wheel_velocity(i, t.vx, t.vy, t.wz)
        if arrow > 0 and math.hypot(ux, uy) > 0:
            ax.annotate("", xy=(x + ux * arrow, y + uy * arrow), xytext=(x, y),
                        arrowprops={"arrowstyle": "-|>", "color": "tab:blue", "lw": 1.5})
        label = f"{w}\n{math.degrees(sol.steer[i]):.1f}° {sol.rate[i]:+.2f}"
        ax.text(x, y + (0.09 if y > 0 else -0.13), label, ha="center", fontsize=7)
        if sol.icr is not None:
            ax.plot([sol.icr[0], x], [sol.icr[1], y], ls=":", color="0.5", lw=0.8)
    if sol.icr is not None:
        ax.plot(*sol.icr, marker="x", color="tab:purple", ms=10, mew=2)
        ax.text(sol.icr[0], sol.icr[1], "  ICR", color="tab:purple", va="center")
    span = 2.5 * max(a, h)
    if sol.icr is not None and math.hypot(*sol.icr) < 3 * span:
        span = max(span, 1.2 * max(abs(sol.icr[0]), abs(sol.icr[1])))
    ax.set_xlim(-span, span)
    ax.set_ylim(-span, span)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel("x [m] (forward)")
    ax.set_ylabel("y [m] (left)")
    c, r = sol.command, sol.realised
    title = (f"{sol.mode.name}\ncmd ({c.vx:.2f}, {c.vy:.2f}, {c.wz:.2f}) -> "
             f"({r.vx:.2f}, {r.vy:.2f}, {r.wz:.2f})")
    ax.set_title(title, fontsize=9)
    if sol.reason:
        ax.text(0.02, 0.02, "\n".join(textwrap.wrap(sol.reason, 60)), transform=ax.transAxes,
                fontsize=6, va="bottom", color="tab:red" if sol.modified else "0.3")


def save_figure(path, model: KinematicModel, solutions: list[Solution], wheel_width: float,
                dpi: int = 80) -> None:
    cols = min(4, len(solutions))
    rows = math.ceil(len(solutions) / cols)
    fig = Figure(figsize=(4.2 * cols, 4.4 * rows), dpi=dpi)  # not-rover-data: inches
    for k, sol in enumerate(solutions):
        draw(fig.add_subplot(rows, cols, k + 1), model, sol, wheel_width)
    fig.tight_layout()
    fig.savefig(path)
