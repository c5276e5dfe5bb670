"""Integrators that advance the compiled model over one control period with the motor torques held.

Why per period: the motors' controllers run at 1 kHz (the real loop-rate order) and their torques
are a zero-order hold, so every integrator stops exactly at each period boundary. Choices:

- "rk45": scipy's solve_ivp RK45, as the paper, on the compiled RHS (a thin numpy wrapper).
- "dopri5": the same Dormand-Prince 5(4) pair with the same error norm, but the whole adaptive
  loop (and the motor loop, see scenarios.simulate) in C; its step carries over between periods.
- "radau": scipy's Radau (implicit, stiff) with a finite-difference Jacobian computed in C in one
  call.
- "implicit_euler": fixed step, linearly implicit with the analytic Jacobian of every
  velocity-dependent force (contact damping, friction, joint damping) and of the S-structure springs;
  stable on the stiff regularised friction (wheel-spin eigenvalues near 1e5 1/s) far above the
  explicit step limit. First order. Default step 5e-5 s; at 1e-4 s the fastest (0.6 mm on the drop).
- "rosenbrock2": the two-stage Rosenbrock-W method ROS2 (second order, L-stable on the stiff
  parts its partial Jacobian holds) with error control and a PI step controller, in C, on the same
  analytic Jacobian and iteration matrix as "implicit_euler". It takes big steps in free flight and
  at rest and small ones at touchdown and across the preload's kinks.
- "ros34pw2": the four-stage Rosenbrock-W method ROS34PW2 (Rang and Angermann), third order for
  any Jacobian approximation, L-stable, on the same iteration matrix and controller. Twice ROS2's
  cost per step, but 2-3 x fewer steps where the legs ring against their preload stops (impacts,
  the obstacle), and at its default tolerances (rtol 1e-3, atol 3e-4) robustly within 0.5 mm of a
  tight reference on the drops (docs/sim-model.md). Where the control period rather than the error
  bounds the step (free flight, rest, rolling on flat ground) it advances the period by one
  error-controlled ROS2 step instead, at half the cost (redone by ROS34PW2 if that misses the
  tolerance). The default of the runners, the command line and the sweeps.
- "rosenbrock4": van Veldhuizen's four-stage Rosenbrock method of order 4 (Hairer and Wanner's
  ros4 table), on the same iteration matrix, controller and period shortcut as "ros34pw2"; its last
  two stages share one evaluation (three a step). Not a W-method: with the partial Jacobian its
  order falls to about 2 at tight tolerances, but at loose ones, where the legs ring against their
  preload stops in the authors' configuration, it lands within 0.5 mm in half ROS34PW2's evaluations
  (scenarios.AUTHORS_TOLERANCES, docs/sim-model.md). With friction on it is the slower choice (the
  2 m/s obstacle: 2.5 x ROS34PW2's steps).
- "rk4": fixed-step classic RK4 in C (explicit: the friction's stiffness needs 1e-5 s steps).

Each is a row of TABLE: its C entry (or scipy's method), its default tolerances (rtol 1e-3, atol
1e-6, the paper's, unless the row says otherwise; tolerances left as None take them) and, for the
fixed-step ones, its default step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

PAPER_TOLERANCES = (1e-3, 1e-6)  # (rtol, atol)


@dataclass(frozen=True)
class Integrator:
    """One row of the integrator table: where it runs and what it does when not told otherwise."""

    name: str
    entry: str | None  # its period entry in the compiled runtime (native/integrators.c); None: scipy
    tolerances: tuple[float, float] = PAPER_TOLERANCES  # default (rtol, atol)
    step: float | None = None  # fixed-step methods: the default step [s]; None: error-controlled
    scipy: str | None = None  # solve_ivp's method, for the ones that run in Python

    @property
    def compiled(self) -> bool:
        """The whole motor loop runs in C (am_run) with it."""
        return self.entry is not None


# The one table: the command line's choices, the runners' defaults and am_run's entries come from it.
TABLE = {i.name: i for i in (
    Integrator("rk45", None, scipy="RK45"),
    Integrator("dopri5", "am_period_dopri5"),
    Integrator("radau", None, scipy="Radau"),
    Integrator("implicit_euler", "am_period_implicit_euler", step=5e-5),
    Integrator("rosenbrock2", "am_period_rosenbrock2", (1e-3, 1e-4)),
    Integrator("ros34pw2", "am_period_ros34pw2", (1e-3, 3e-4)),
    Integrator("rosenbrock4", "am_period_rosenbrock4", (1e-3, 3e-4)),
    Integrator("rk4", "am_period_rk4", step=1e-5),
)}
INTEGRATORS = tuple(TABLE)
DEFAULT_INTEGRATOR = "ros34pw2"
DEFAULT_TOLERANCES = {name: i.tolerances for name, i in TABLE.items()}
COMPILED_LOOP = tuple(name for name, i in TABLE.items() if i.compiled)  # whole motor loop in C


def tolerances(name: str, rtol: float | None, atol: float | None) -> tuple[float, float]:
    """The (rtol, atol) a run uses: the given ones, else the integrator's defaults."""
    default_rtol, default_atol = TABLE[name].tolerances
    return (default_rtol if rtol is None else float(rtol), default_atol if atol is None else float(atol))


class Stepper:
    """Advances a model's state in place from t0 to t1 (one control period)."""

    def __init__(self, model, name: str, rtol: float | None = None, atol: float | None = None,
                 step: float | None = None):
        if name not in TABLE:
            raise ValueError(f"integrator: must be one of {list(INTEGRATORS)}, got {name!r}")
        rtol, atol = tolerances(name, rtol, atol)
        if not (rtol > 0 and atol > 0):
            raise ValueError(f"rtol and atol must be positive, got rtol={rtol}, atol={atol}")
        self.spec = TABLE[name]
        self.model, self.name, self.rtol, self.atol = model, name, rtol, atol
        self.step = step if step is not None else self.spec.step
        self._h = np.array([1e-4, 1.0])  # step; previous error (PI control)
        self.stats = np.zeros(3, dtype=np.int64)  # accepted, rejected, ros34pw2 periods taken by ROS2
        self._solver = model.solver(rtol, atol, self._h, self.stats) if self.spec.compiled else None
        self._first_step = None

    def substeps(self, period: float) -> int:
        return max(1, int(math.ceil(period / self.step - 1e-9)))

    @property
    def h(self) -> np.ndarray:
        return self._h

    def advance(self, x: np.ndarray, t0: float, t1: float) -> None:
        m = self.model
        if self.spec.compiled:
            if self.step:
                n = self.substeps(t1 - t0)
                self._solver.sub, self._solver.step = n, (t1 - t0) / n
            m.advance(self.name, x, t0, t1, self._solver)
            return
        method = self.spec.scipy
        kwargs = {"jac": m.jacobian} if method == "Radau" else {}
        first = None if self._first_step is None else min(self._first_step, 0.999 * (t1 - t0))
        sol = solve_ivp(m.rhs, (t0, t1), x, method=method, rtol=self.rtol, atol=self.atol,
                        first_step=first, **kwargs)
        if not sol.success:
            raise FloatingPointError(f"{method} failed between t={t0} and {t1}: {sol.message}")
        x[:] = sol.y[:, -1]
        # Restart the next period from about the last step size (solve_ivp forgets it).
        if sol.t.size >= 2:
            self._first_step = float(sol.t[-1] - sol.t[-2])
