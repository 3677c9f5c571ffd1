"""Message authentication of the safety heartbeat (SafetyStatus) and of SessionStatus.

The Fast DDS 2.14.5 inside the PyPI wheels is built without DDS Security (no PKI-DH,
AES-GCM-GMAC or access-control plugin in ``libfastrtps.so``, which logs "Received
PID_IDENTITY_TOKEN but security is disabled"), so SROS2 access control is not available from
the wheels: any process on the bed's domain can publish any topic. The safety heartbeat is
therefore authenticated by the application (docs/safety.md, "Authenticated heartbeat"):

* a per-bed key, 32 random bytes, created at bring-up in the run directory, file mode 0600
  (readable by the bed's user only), its path given to the nodes (``safety_key_file``);
* the sender (safety monitor, trajectory generator) puts an HMAC-SHA256 over the fields that
  decide (sequence, stamp, level, stop category, latch; for SessionStatus sequence, stamp,
  state) in the message's ``auth`` field (hex);
* a receiver (:class:`StatusAuthenticator`) accepts a message only if its MAC verifies and it is
  newer than the last accepted one (a higher sequence, or a later stamp after a sender restart),
  so neither a forged nor a replayed message is taken.

No rclpy here: plain values in, a bool out.
"""
from __future__ import annotations

import hashlib
import hmac
import os
import pathlib
import secrets
import stat

KEY_BYTES = 32
KEY_FILE_NAME = "safety.key"


class SafetyKeyError(ValueError):
    """The key file is missing, unreadable, not private, or malformed (one-line reason)."""


def create_key_file(directory: str | pathlib.Path) -> pathlib.Path:
    """Write a new random key to ``directory/safety.key`` (mode 0600, never overwritten); its path."""
    path = pathlib.Path(directory) / KEY_FILE_NAME
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o600)
    try:
        os.write(fd, secrets.token_hex(KEY_BYTES).encode("ascii") + b"\n")
    finally:
        os.close(fd)
    return path


def load_key(path: str | pathlib.Path) -> bytes:
    """The key of a key file; refused unless it is a regular file readable by its owner only."""
    path = pathlib.Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as error:
        raise SafetyKeyError(f"safety_key_file {path}: {error.strerror}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise SafetyKeyError(f"safety_key_file {path}: not a regular file")
        if info.st_mode & 0o077:
            raise SafetyKeyError(f"safety_key_file {path}: mode {stat.S_IMODE(info.st_mode):04o}, must be 0600 "
                            "(readable by the bed's user only)")
        data = os.read(fd, 4 * KEY_BYTES)
    finally:
        os.close(fd)
    try:
        key = bytes.fromhex(data.decode("ascii").strip())
    except (UnicodeDecodeError, ValueError):
        raise SafetyKeyError(f"safety_key_file {path}: not a hex key") from None
    if len(key) < 16:
        raise SafetyKeyError(f"safety_key_file {path}: key too short ({len(key)} bytes)")
    return key


def _mac(key: bytes, kind: str, fields: tuple) -> str:
    text = kind + "|" + "|".join(str(int(value)) for value in fields)
    return hmac.new(key, text.encode("ascii"), hashlib.sha256).hexdigest()


def safety_mac(key: bytes, sequence: int, sec: int, nanosec: int, level: int, stop_category: int,
               latched: bool) -> str:
    """The ``auth`` of a SafetyStatus (hex HMAC-SHA256)."""
    return _mac(key, "SafetyStatus", (sequence, sec, nanosec, level, stop_category, latched))


def session_mac(key: bytes, sequence: int, sec: int, nanosec: int, state: int) -> str:
    """The ``auth`` of a SessionStatus (hex HMAC-SHA256)."""
    return _mac(key, "SessionStatus", (sequence, sec, nanosec, state))


class StatusAuthenticator:
    """Receiver side: accept only authentic messages newer than the last accepted one.

    Parameters
    ----------
    key : bytes or None
        The bed's key; None = authentication off (a node started without ``safety_key_file``,
        development only: every message is accepted and :attr:`enabled` is False).
    """

    def __init__(self, key: bytes | None):
        self.key = key
        self.last: tuple[int, int] | None = None      # (sequence, stamp ns) of the last accepted
        self.rejected = 0

    @property
    def enabled(self) -> bool:
        return self.key is not None

    def _accept(self, expected: str, auth: str, sequence: int, stamp_ns: int) -> bool:
        if self.key is None:
            return True
        if not (isinstance(auth, str) and hmac.compare_digest(expected, auth)):
            self.rejected += 1
            return False
        if self.last is not None and not (sequence > self.last[0] or stamp_ns > self.last[1]):
            self.rejected += 1                          # a replay of an older message
            return False
        self.last = (int(sequence), int(stamp_ns))
        return True

    def accept_safety(self, message) -> bool:
        """True if a swingboard_msgs/SafetyStatus is authentic and new."""
        stamp = message.header.stamp
        if self.key is None:
            return True
        expected = safety_mac(self.key, message.sequence, stamp.sec, stamp.nanosec, message.level,
                              message.stop_category, message.latched)
        return self._accept(expected, message.auth, message.sequence, stamp.sec * 1_000_000_000 + stamp.nanosec)

    def accept_session(self, message) -> bool:
        """True if a swingboard_msgs/SessionStatus is authentic and new."""
        stamp = message.header.stamp
        if self.key is None:
            return True
        expected = session_mac(self.key, message.sequence, stamp.sec, stamp.nanosec, message.state)
        return self._accept(expected, message.auth, message.sequence, stamp.sec * 1_000_000_000 + stamp.nanosec)


def sign_safety(key: bytes | None, message) -> None:
    """Fill ``message.auth`` of a SafetyStatus (no key: left empty)."""
    if key is not None:
        stamp = message.header.stamp
        message.auth = safety_mac(key, message.sequence, stamp.sec, stamp.nanosec, message.level,
                                  message.stop_category, message.latched)


def sign_session(key: bytes | None, message) -> None:
    """Fill ``message.auth`` of a SessionStatus (no key: left empty)."""
    if key is not None:
        stamp = message.header.stamp
        message.auth = session_mac(key, message.sequence, stamp.sec, stamp.nanosec, message.state)


def key_from_parameter(path: str) -> bytes | None:
    """The key named by a node's ``safety_key_file`` parameter; None when it is empty."""
    return load_key(path) if path else None
