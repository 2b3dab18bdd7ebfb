"""Butcher tableaus of the explicit Runge-Kutta methods the process model integrates with.

Each is the fixed-step solution of its method (no error estimate); ``tests/test_dynamics.py``
checks every one against Butcher's order conditions up to its order and by its convergence rate on
the biped, and ``t2biped bench integrators`` measures each against DOP853
(:mod:`t2biped.dynamics.integration`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RungeKuttaTableau", "TABLEAUS"]


@dataclass(frozen=True)
class RungeKuttaTableau:
    """Butcher tableau of an explicit Runge-Kutta method: ``a`` strictly lower (s, s), ``b`` (s,)."""

    name: str
    a: np.ndarray
    b: np.ndarray
    order: int

    @property
    def stages(self) -> int:
        return int(self.b.shape[0])


def _tableau(name: str, rows: list[list[float]], b: list[float], order: int) -> RungeKuttaTableau:
    s = len(b)
    a = np.zeros((s, s))
    for i, row in enumerate(rows):
        a[i, :len(row)] = row
    a.setflags(write=False)
    bb = np.array(b, dtype=float)
    bb.setflags(write=False)
    return RungeKuttaTableau(name, a, bb, order)


#: Available integrators: forward Euler (order 1), explicit midpoint (2),
#: classic RK4 (4), Dormand-Prince 5 (the 5th-order solution of
#: DOPRI5(4), Dormand and Prince 1980; 6 stages, no error estimate: fixed step)
#: Butcher's 7-stage 6th-order method (rk6) and Tsitouras' 5th-order solution (tsit5).
TABLEAUS: dict[str, RungeKuttaTableau] = {
    "euler": _tableau("euler", [[]], [1.0], 1),
    "rk2": _tableau("rk2", [[], [0.5]], [0.0, 1.0], 2),
    "rk4": _tableau("rk4", [[], [0.5], [0.0, 0.5], [0.0, 0.0, 1.0]],
                    [1 / 6, 1 / 3, 1 / 3, 1 / 6], 4),
    "dp5": _tableau("dp5", [
        [],
        [1 / 5],
        [3 / 40, 9 / 40],
        [44 / 45, -56 / 15, 32 / 9],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
    ], [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84], 5),
    # Butcher (1964): 7 stages, order 6; one ABA evaluation more than DP5 per step, one order
    # more. A candidate for the filters' bar (t2biped.dynamics.integration), measured not to pass it at x 1.
    "rk6": _tableau("rk6", [
        [],
        [1 / 3],
        [0.0, 2 / 3],
        [1 / 12, 1 / 3, -1 / 12],
        [-1 / 16, 9 / 8, -3 / 16, -3 / 8],
        [0.0, 9 / 8, -3 / 8, -3 / 4, 1 / 2],
        [9 / 44, -9 / 11, 63 / 44, 18 / 11, 0.0, -16 / 11],
    ], [11 / 120, 0.0, 27 / 40, 27 / 40, -4 / 15, -4 / 15, 11 / 120], 6),
    # Tsitouras (2011), "Runge-Kutta pairs of order 5(4) satisfying only the first column simplifying
    # assumption", Comput. Math. Appl. 62: the 5th-order solution of his pair, 6 stages like DP5's,
    # with a smaller error constant. A candidate for the filters' bar (t2biped.dynamics.integration):
    # within it at x 1, but not with the margin the default keeps.
    "tsit5": _tableau("tsit5", [
        [],
        [0.161],
        [-0.008480655492356988544427, 0.3354806554923569885444269],
        [2.897153057105493432130433, -6.359448489975074843148160, 4.362295432869581411017727],
        [5.325864828439256604428878, -11.74888356406282787774717, 7.495539342889836208304605,
         -0.09249506636175524925650208],
        [5.861455442946420028659251, -12.92096931784710929170612, 8.159367898576158643180401,
         -0.07158497328140099722453054, -0.02826905039406838290900306],
    ], [0.09646076681806522951816731, 0.01, 0.4798896504144995747752495, 1.379008574103741893192275,
        -3.290069515436080679901048, 2.324710524099773982415356], 5),
}
