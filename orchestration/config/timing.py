"""Where a scenario's timed events land on the communication grid t_n = start + n h."""
from __future__ import annotations

import logging
import math
from typing import Any

log = logging.getLogger("rijke_cosim.events")


def _rounding(n: float) -> float:
    """What summing or scaling steps leaves of a whole step count n: 1e-9 of it."""
    return 1e-9 * max(1.0, abs(n))


def on_grid(t: float, start_time: float, step: float) -> bool:
    """True if t is a communication point start_time + n step (to rounding)."""
    n = (t - start_time) / step
    return abs(n - round(n)) <= _rounding(n)


def event_step(time: float, start_time: float, step: float) -> int:
    """The communication step from which an event at ``time`` acts: the first
    communication point at or after it (to the rounding on_grid allows, so that an event
    on the grid acts at its point, and one off it at the next)."""
    n = (time - start_time) / step
    return math.ceil(n - _rounding(n))


def event_timing(events, start_time: float, step: float | None) -> list[dict[str, Any]]:
    """Per event (``time``, ``until``, ``target``, ``value``), the times it was asked for
    and the communication points at which it acts (``acts_at``, ``ends_at``): they
    differ when the step does not divide them, and each such event is logged as a
    warning once (the run's JSON summary lists them all). With no ``step`` (an adaptive
    run, whose steps end at the events) every event acts at its asked times."""
    timing = []
    for ev in events:
        if step is None:
            acts_at, ends_at = ev.time, ev.until
        else:
            acts_at = start_time + event_step(ev.time, start_time, step) * step
            ends_at = None if ev.until is None else start_time + event_step(ev.until, start_time, step) * step
        timing.append({"set": ev.target, "value": _json_safe(ev.value), "time": ev.time, "acts_at": acts_at,
                       "until": ev.until, "ends_at": ends_at})
        if step is not None and (not on_grid(ev.time, start_time, step)
                                 or (ev.until is not None and not on_grid(ev.until, start_time, step))):
            asked = f"[{ev.time:g}, {ev.until:g})" if ev.until is not None else f"at t = {ev.time:g}"
            actual = f"[{acts_at:g}, {ends_at:g})" if ends_at is not None else f"at t = {acts_at:g}"
            log.warning("event on %s asked for %s acts %s, at communication points of step = %g "
                        "(event_alignment = \"exact\" refuses such a step)", ev.target, asked, actual, step)
    return timing


def _json_safe(value: Any) -> Any:
    """A value for the JSON summary: a non-finite float as its text ("nan", "inf")."""
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    return repr(value) if isinstance(value, float) and not math.isfinite(value) else value
