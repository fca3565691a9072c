"""A planner alone, closed by a perfect finger: walk each plan until a contact, re-plan."""

import numpy as np


def explore_by_touch(planner, truth, start=(0, 0), max_plans=10_000, max_steps=20_000, seed=0):
    """Runs ``planner`` on a map whose occupied cells are ``truth`` (bool).

    Every cell on a path is measured; an occupied one becomes blocked and ends
    the path (the finger stays where it was). The variance given to the
    utilities is 1 on unknown cells and 0.01 elsewhere.

    Returns:
        (unknown, blocked, here, steps) when no plan is left or a limit is hit.
    """
    unknown = np.ones_like(truth, dtype=bool)
    blocked = np.zeros_like(truth, dtype=bool)
    here = tuple(start)
    unknown[here] = False
    rng = np.random.default_rng(seed)
    steps = 0
    for _ in range(max_plans):
        if steps >= max_steps:
            break
        var = np.where(unknown, 1.0, 0.01) if planner.needs_variance else None
        path = planner.plan(here, unknown, blocked, var, rng)
        if len(path) == 0:
            break
        for cell in map(tuple, path):
            steps += 1
            unknown[cell] = False
            if truth[cell]:
                blocked[cell] = True
                break
            here = cell
    return unknown, blocked, here, steps
