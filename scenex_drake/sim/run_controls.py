"""Live controls and honest progress for the touch phase of a run.

* :class:`MeshcatControls`: Meshcat buttons to pause / resume and to stop the
  run, and a slider for the simulator's target real-time rate, polled from
  the simulator's monitor (issue 13, item 5).
* :func:`cells_left`: the reachable unknown cells still to measure, which the
  progress bar counts against instead of the budget (issue 13, item 6).
"""

from __future__ import annotations

import time

import numpy as np

PAUSE_BUTTON = "Pause / resume"
STOP_BUTTON = "Stop run"
RATE_SLIDER = "Real-time rate (0 = max)"
#: slider range of the target real-time rate; 0 = as fast as possible
MAX_RATE = 4.0
RATE_STEP = 0.1
#: wall seconds between two looks at the controls (the monitor runs every step)
POLL_PERIOD = 0.05


class MeshcatControls:
    """Pause / stop buttons and a real-time-rate slider for one Simulator.

    Args:
        meshcat: the live Meshcat (on localhost).
        simulator: the Simulator whose target real-time rate the slider sets.
        rate: initial target real-time rate (0 = as fast as possible).
    """

    def __init__(self, meshcat, simulator, rate: float = 0.0):
        self._meshcat, self._simulator = meshcat, simulator
        self._rate = float(np.clip(rate, 0.0, MAX_RATE))
        self._clicks = {PAUSE_BUTTON: 0, STOP_BUTTON: 0}
        self._next_poll = 0.0
        self.paused = False
        self.stopped = False
        meshcat.AddButton(PAUSE_BUTTON, "Space")
        meshcat.AddButton(STOP_BUTTON, "Escape")
        meshcat.AddSlider(RATE_SLIDER, 0.0, MAX_RATE, RATE_STEP, self._rate)
        simulator.set_target_realtime_rate(self._rate)

    def _new_clicks(self, name: str) -> int:
        n = self._meshcat.GetButtonClicks(name)
        new, self._clicks[name] = n - self._clicks[name], n
        return new

    def poll(self, force: bool = False) -> bool:
        """Reads the controls; True when the run should stop.

        While paused this blocks (the Meshcat server keeps serving on its own
        thread) until resume or stop is clicked.
        """
        now = time.perf_counter()
        if not force and now < self._next_poll:
            return self.stopped
        self._next_poll = now + POLL_PERIOD
        while True:
            if self._new_clicks(STOP_BUTTON):
                self.stopped = True
            was_paused = self.paused
            if self._new_clicks(PAUSE_BUTTON) % 2:
                self.paused = not self.paused
            rate = float(self._meshcat.GetSliderValue(RATE_SLIDER))
            if rate != self._rate:
                self._rate = rate
                self._simulator.set_target_realtime_rate(rate)
                self._simulator.ResetStatistics()
            if was_paused and not self.paused:
                # the real-time pacing restarts here, so the paused time is not caught up at full speed
                self._simulator.ResetStatistics()
            if self.stopped or not self.paused:
                return self.stopped
            time.sleep(POLL_PERIOD)

    def close(self) -> None:
        """Removes the buttons and the slider from the page."""
        self._meshcat.DeleteButton(PAUSE_BUTTON, strict=False)
        self._meshcat.DeleteButton(STOP_BUTTON, strict=False)
        self._meshcat.DeleteSlider(RATE_SLIDER, strict=False)


def cells_left(known, unreachable) -> int:
    """Cells the exploration may still measure: unknown and not found unreachable.

    Args:
        known: (rows, cols) or flat bool mask of cells the planning grid knows.
        unreachable: same-shaped bool mask of cells outside the arm's reach or
            given up as unreachable (``ExplorationSession.unreachable``).
    """
    known = np.asarray(known, bool).ravel()
    unreachable = np.asarray(unreachable, bool).ravel()
    return int(np.count_nonzero(~known & ~unreachable))


def expected_total(measured: int, left: int, budget: int) -> int:
    """Measurements the run is expected to make: those made plus cells left, within the budget."""
    return int(min(int(budget), int(measured) + int(left)))
