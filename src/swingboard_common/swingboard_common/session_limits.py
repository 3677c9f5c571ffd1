"""Safety-relevant limits are fixed while a therapy session runs: narrowing is allowed, widening
is refused with the reason (the rule the safety monitor has applied since its start, here for
every node that holds such a value). No rclpy: a node feeds it the session state it receives and
asks it before accepting a parameter change.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Mapping

# swingboard_msgs/SessionStatus states in which the bed moves under a session.
SESSION_ACTIVE_STATES = frozenset({1, 2, 3, 4, 5})   # WARMUP, RUNNING, PAUSING, PAUSED, RETURNING
STATE_NAMES = {0: "IDLE", 1: "WARMUP", 2: "RUNNING", 3: "PAUSING", 4: "PAUSED", 5: "RETURNING", 6: "FAULTED"}


@dataclass(frozen=True)
class FixedLimit:
    """One limit fixed during a session.

    Parameters
    ----------
    name : str
        Parameter name.
    wider : str
        ``"larger"`` if a larger value is less safe (timeouts, gains, torque and rate limits),
        ``"smaller"`` if a smaller one is; for bools ``"true"`` / ``"false"`` name the wider value.
    zero_is_widest : bool
        0 means "no own bound" (e.g. a torque limit of 0 = the motor's peak): wider than any value.
    """

    name: str
    wider: str = "larger"
    zero_is_widest: bool = False

    def widens(self, old, new) -> bool:
        """True if ``new`` is wider than ``old``."""
        if isinstance(old, bool) or isinstance(new, bool):
            return bool(new) != bool(old) and bool(new) == (self.wider == "true")
        old_value, new_value = float(old), float(new)
        if self.zero_is_widest:
            old_value = math.inf if old_value == 0.0 else old_value
            new_value = math.inf if new_value == 0.0 else new_value
        if self.wider == "smaller":
            return new_value < old_value
        return new_value > old_value


class SessionLimits:
    """The fixed limits of one node and the session state it last received."""

    def __init__(self, limits: Iterable[FixedLimit]):
        self.limits = {limit.name: limit for limit in limits}
        self.session_state: int | None = None        # None: no SessionStatus yet = no session

    @property
    def session_running(self) -> bool:
        return self.session_state in SESSION_ACTIVE_STATES

    def observe_session(self, state: int) -> None:
        self.session_state = int(state)

    def refusal(self, current: Mapping[str, object], changes: Mapping[str, object]) -> str | None:
        """The reason to refuse ``changes`` (all of them: one widening refuses the whole set), or None."""
        if not self.session_running:
            return None
        widened = [f"{name} {current[name]!r} -> {value!r}" for name, value in changes.items()
                   if name in self.limits and name in current and self.limits[name].widens(current[name], value)]
        if not widened:
            return None
        state = STATE_NAMES.get(self.session_state, str(self.session_state))
        return f"refused: widening {', '.join(widened)} while a session runs ({state}); narrowing is allowed"
