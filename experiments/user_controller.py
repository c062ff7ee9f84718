"""A controller of your own, judged beside the thesis's: the worked example of
the protocol (lyapmj.Controller, docs/controllers.md).

``Attraction`` is the thesis's attraction alone, u = -alpha v - A(q)^T grad F,
with no avoidance at all: the CBF-QP's nominal controller without its
filter. Judged on V = 1/2 |v|^2 + F (the protocol's default), V never rises
along it; whether it stays clear of the walls is what the verdicts say.

    lyapmj run arm-rectangle --controller experiments/user_controller.py:Attraction
    lyapmj compare arm-rectangle --controllers lbcs,cbf-qp,experiments/user_controller.py:Attraction
    python experiments/user_controller.py [SCENARIO]

(``experiments.user_controller:Attraction`` names it as a module from the
repository's root.) The script prints the verdicts of the thesis's
controller and of this one, side by side.
"""

import sys

from lyapmj import Controller


class Attraction(Controller):
    """u = -alpha v - A(q)^T grad F: the attraction to the targets, damped."""

    def u(self, t, q, v):
        _, dF = self.potential.attraction(q[None])        # F (1,), grad F (1, nq)
        A = self.robot.A(q[None])[0]                      # (nq, nv)
        return -self.alpha * v - A.T @ dF[0]


def main(name="arm-rectangle"):
    from lyapmj.studies import compare
    res = compare.run(name, ["lbcs", f"{__file__}:Attraction"], search=False)
    print(compare.table(res))


if __name__ == "__main__":
    main(*sys.argv[1:2])
