"""Steps a system's periodic events with its inputs fixed (unrestricted updates included)."""

from pydrake.systems.analysis import Simulator


class Ticker:
    """``tick(k)`` runs k periodic events of period ``period`` on ``context``;
    ``before_each`` (if given) is called with the context before every event,
    to re-fix inputs that depend on the outputs."""

    def __init__(self, system, context, period: float, before_each=None):
        self.sim = Simulator(system, context)
        self.context, self.period, self.before_each = context, period, before_each
        self.k = 0

    def tick(self, k: int = 1):
        for _ in range(k):
            if self.before_each is not None:
                self.before_each(self.context)
            # events at t are handled at the start of the step from t
            self.k += 1
            self.sim.AdvanceTo(self.k * self.period - 1e-9 if self.k > 1 else 1e-9)
