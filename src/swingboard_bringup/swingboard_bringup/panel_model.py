"""What the therapist panel shows, from the bed's latest messages: plain Python, no rclpy, no clock.

The ROS side (:mod:`swingboard_bringup.panel`) feeds :class:`PanelModel` with plain values and the
receive time ``now`` (s, monotonic); :meth:`PanelModel.snapshot` gives the JSON-ready picture the
page draws. The bed counts as lost when the safety monitor's heartbeat (SafetyStatus, 100 Hz) has
not arrived for ``stale_after`` seconds: the panel then says so at once instead of showing old
values as if they were live.

SafetyStatus is authenticated (docs/safety.md, "Authenticated heartbeat"): with the bed's key the
panel shows and counts as the heartbeat only statuses whose MAC verifies (``auth="verified"``); a
status that fails (:meth:`PanelModel.reject_safety`: forged, edited, replayed or unsigned) is not
shown as the bed's, and the page says how many were ignored and what they claimed. Without the key
(``auth="no key"``) the panel cannot tell: it shows the status marked "not verified", never as a
plain OK.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "STOP"}
CATEGORY_WORDS = {0: "Category 0: torque off at once, holding brake on",
                  1: "Category 1: controlled stop, then torque off",
                  2: "Category 2: controlled stop, power kept",
                  255: ""}
AUTH_WORDS = {"verified": "verified with the bed's key",
              "no key": "not verified: the panel has no safety key (--safety-key-file)"}
SESSION_ACTIONS = ("start", "pause", "resume", "stop")
ACTIONS = SESSION_ACTIONS + ("estop", "reset")
# The therapy settings the panel offers (trajectory_generator parameters).
THERAPY_SETTINGS = ("board_speed_deg_s", "flexion_deg", "extension_deg", "cycles")


@dataclass
class Cause:
    """One active safety fault in words."""

    name: str
    text: str
    level: str


@dataclass
class PanelModel:
    """The bed as the panel knows it.

    Parameters
    ----------
    stale_after : float
        s without a SafetyStatus after which the bed counts as lost.
    """

    stale_after: float = 0.5
    session: dict | None = None
    safety: dict | None = None
    board: dict | None = None
    setpoint_deg: float | None = None
    report_url: str | None = None
    _safety_at: float | None = None
    _session_at: float | None = None
    _rejected: int = 0
    _rejected_at: float | None = None
    _rejected_claim: str = ""
    _started_at: float = field(default=0.0)

    def start(self, now: float) -> None:
        """The panel started at ``now`` (the bed is lost if nothing arrives from then on)."""
        self._started_at = now

    def update_session(self, now: float, *, state_name: str, profile: str, cycle: int, cycles_total: int,
                       elapsed: float, remaining: float, range_flexion: float, range_extension: float,
                       last_event: str) -> None:
        """A SessionStatus (angles rad, times s)."""
        self._session_at = now
        self.session = {"state": state_name, "profile": profile, "cycle": cycle, "cycles_total": cycles_total,
                        "elapsed": elapsed, "remaining": remaining if remaining >= 0 else None,
                        "range_flexion_deg": math.degrees(range_flexion),
                        "range_extension_deg": math.degrees(range_extension), "last_event": last_event}

    def update_safety(self, now: float, *, level: int, stop_category: int, latched: bool,
                      causes: list[Cause], auth: str = "no key") -> None:
        """A SafetyStatus taken as the bed's: ``auth`` "verified" (its MAC checked with the bed's
        key) or "no key" (the panel cannot check it; shown as not verified)."""
        if auth not in AUTH_WORDS:
            raise ValueError(f"auth {auth!r} is not one of {', '.join(AUTH_WORDS)}")
        self._safety_at = now
        self.safety = {"level": LEVEL_NAMES.get(level, str(level)), "latched": latched,
                       "stop_category": CATEGORY_WORDS.get(stop_category, str(stop_category)),
                       "causes": [{"name": c.name, "text": c.text or c.name, "level": c.level} for c in causes],
                       "verified": auth == "verified", "auth": AUTH_WORDS[auth]}

    def reject_safety(self, now: float, *, level: int) -> None:
        """A SafetyStatus whose MAC did not verify (or a replay): not the bed's, not its heartbeat."""
        self._rejected += 1
        self._rejected_at = now
        self._rejected_claim = LEVEL_NAMES.get(level, str(level))

    def update_board(self, stamp: float, board_angle: float, board_point_velocity: tuple[float, float],
                     simulated: bool) -> None:
        """A BoardState (stamp s of the bed's clock, angle rad, E velocity m/s)."""
        self.board = {"t": stamp, "angle_deg": math.degrees(board_angle),
                      "speed": math.hypot(*board_point_velocity), "simulated": simulated}

    def update_setpoint(self, board_angle: float) -> None:
        """A TherapySetpoint's board angle (rad)."""
        self.setpoint_deg = math.degrees(board_angle)

    def connection(self, now: float) -> tuple[bool, str]:
        """(bed reachable, why not) from the heartbeat's age."""
        if self._safety_at is None:
            waited = now - self._started_at
            return False, f"no safety status from the bed yet ({waited:.1f} s)" + self._ignored_words(now)
        age = now - self._safety_at
        if age > self.stale_after:
            return False, f"bed lost: no safety status for {age:.1f} s" + self._ignored_words(now)
        return True, ""

    def _ignored_words(self, now: float) -> str:
        if self._rejected_at is None or now - self._rejected_at > self.stale_after:
            return ""
        return f" ({self._rejected} unauthenticated ignored)"

    def ignored(self, now: float) -> dict | None:
        """Unauthenticated statuses lately (within ``stale_after``): how many so far, what they claimed."""
        if self._rejected_at is None or now - self._rejected_at > self.stale_after:
            return None
        return {"count": self._rejected, "claimed": self._rejected_claim,
                "text": f"{self._rejected} unauthenticated safety status(es) ignored, the last claiming "
                        f"{self._rejected_claim}: another process publishes on the bed's safety topic"}

    def snapshot(self, now: float) -> dict:
        """The JSON-ready picture of the bed at ``now``."""
        connected, reason = self.connection(now)
        sample = None
        if self.board is not None:
            sample = dict(self.board, setpoint_deg=self.setpoint_deg)
        return {"connected": connected, "reason": reason, "session": self.session, "safety": self.safety,
                "sample": sample if connected else None, "report": self.report_url,
                "ignored": self.ignored(now)}


def command_result(success: bool, message: str, action: str) -> dict:
    """The answer to a control: what the node said, shown on the page as it is."""
    return {"ok": bool(success), "message": message or (f"{action}: done" if success else f"{action}: refused")}
