"""Message authentication of SafetyStatus / SessionStatus (swingboard_common.safety_auth)."""
import os
import stat
from types import SimpleNamespace

import pytest

from swingboard_common import safety_auth
from swingboard_common.safety_auth import SafetyKeyError, StatusAuthenticator, create_key_file, load_key


def _status(sequence, sec, level=0, category=255, latched=False, auth=""):
    return SimpleNamespace(sequence=sequence, header=SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=0)),
                           level=level, stop_category=category, latched=latched, auth=auth)


def _signed(key, *args, **kwargs):
    message = _status(*args, **kwargs)
    safety_auth.sign_safety(key, message)
    return message


def test_the_key_file_is_private_and_never_overwritten(tmp_path):
    path = create_key_file(tmp_path)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert len(load_key(path)) == safety_auth.KEY_BYTES
    with pytest.raises(FileExistsError):
        create_key_file(tmp_path)
    os.chmod(path, 0o644)
    with pytest.raises(SafetyKeyError, match="must be 0600"):
        load_key(path)


def test_only_authentic_new_messages_are_accepted(tmp_path):
    key = load_key(create_key_file(tmp_path))
    other = bytes(32)
    receiver = StatusAuthenticator(key)
    assert receiver.accept_safety(_signed(key, 10, 100, level=2, category=0, latched=True))
    assert not receiver.accept_safety(_status(11, 100, level=0))                 # no MAC: a spoof
    assert not receiver.accept_safety(_signed(other, 12, 101, level=0))          # another bed's key
    forged = _signed(key, 13, 101, level=2, category=0, latched=True)
    forged.level = 0                                                              # STOP edited into OK
    assert not receiver.accept_safety(forged)
    ok = _signed(key, 14, 102, level=0)
    assert receiver.accept_safety(ok)
    assert not receiver.accept_safety(ok)                                         # replayed
    assert not receiver.accept_safety(_signed(key, 9, 102, level=0))              # older sequence, same stamp
    assert receiver.accept_safety(_signed(key, 1, 200, level=2, category=0))     # monitor restarted: later stamp
    assert receiver.rejected == 5


def test_session_status_is_authenticated_like_the_heartbeat(tmp_path):
    key = load_key(create_key_file(tmp_path))
    receiver = StatusAuthenticator(key)
    message = SimpleNamespace(sequence=1, header=SimpleNamespace(stamp=SimpleNamespace(sec=5, nanosec=7)),
                              state=2, auth="")
    assert not receiver.accept_session(message)
    safety_auth.sign_session(key, message)
    assert receiver.accept_session(message)
    message.state, message.sequence = 0, 2                                        # IDLE, re-using the MAC
    assert not receiver.accept_session(message)


def test_without_a_key_authentication_is_off():
    receiver = StatusAuthenticator(None)
    assert not receiver.enabled and receiver.accept_safety(_status(1, 1))
