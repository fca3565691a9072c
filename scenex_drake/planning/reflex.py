"""Which contacts are new to a move: the reflex's bookkeeping, in plain tuples.

A move keeps what the two contact sensors (the pads' detector and the arm's
collision detector on the joint torques) said when it was planned, as
``(pad count, pad live, arm count, arm live)``: the confirmed contacts so far
and whether one is on now. A detector reports a contact live on the frame that
confirms it and latches its count at its next update, a tick later. A move
planned while a contact is live (the planner's next target arrives during the
hold after a stop, with the pads still on the object) therefore sees that same
contact's count rise, and a flicker of the pressure as the finger leaves
confirms it again. Neither is new: a sensor live at planning starts counting
again only once it has let go.
"""

from __future__ import annotations

#: (pad count, pad live, arm count, arm live) before any contact
NO_CONTACT = (0, False, 0, False)


def contact_counts(readings) -> tuple:
    """``(pad count, pad live, arm count, arm live)`` from the (pads, arm) HapticReadings
    (None where a sensor is not connected)."""
    out = []
    for h in readings:
        out += [0, False] if h is None else [h.last_touch.count, bool(h.contact)]
    return tuple(out)


def began_since(at_plan: tuple, now: tuple) -> bool:
    """Did a contact begin on either sensor since ``at_plan`` (a count rose, or one is on that
    was off)?"""
    return any(now[i] > at_plan[i] or (now[i + 1] and not at_plan[i + 1]) for i in (0, 2))


def new_to_move(at_plan: tuple, now: tuple) -> bool:
    """The reflex's test: a contact that began after the move was planned, on a sensor that
    was free then (a sensor live at planning has nothing new until ``rebased``)."""
    return any(not at_plan[i + 1] and (now[i] > at_plan[i] or now[i + 1]) for i in (0, 2))


def rebased(at_plan: tuple, now: tuple) -> tuple:
    """``at_plan`` with every sensor that was live then and is free now taken as it is now:
    the contact that lasted from before the move is over, and the next one is new."""
    out = list(at_plan)
    for i in (0, 2):
        if at_plan[i + 1] and not now[i + 1]:
            out[i], out[i + 1] = now[i], False
    return tuple(out)
