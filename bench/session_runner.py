"""What the whole-bed benchmarks share: the project's environment, the load average, a process's
CPU time, and one session run with the bring-up's own pieces (``swingboard_bringup.bringup.Session``).

Used by ``bench_drive_modes.py`` and ``bench_lockstep.py`` (each adds its own measurements through
the hooks of :func:`run_session`). Not a benchmark itself.
"""
from __future__ import annotations

import contextlib
import os
import pathlib
import shutil
import signal
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]


def reexec_under_env_sh(script: str, marker: str, argv: list[str]) -> None:
    """Run ``script`` again under ``source scripts/env.sh`` (loopback DDS, the venv's ROS prefix), once:
    the environment variable ``marker`` says it already runs there."""
    if os.environ.get(marker):
        return
    command = f'source "{ROOT}/scripts/env.sh" && exec "{sys.executable}" "$@"'
    env = dict(os.environ, **{marker: "1"})
    os.execvpe("bash", ["bash", "-c", command, pathlib.Path(script).stem, str(pathlib.Path(script).resolve()), *argv],
               env)


@contextlib.contextmanager
def bench_domain(domain_ids, name: str):
    """A ROS domain of the bench's own, reserved from ``domain_ids`` and set for this process and
    the beds it starts, and a folder for their runs (removed after a run that ended normally):
    yields ``(domain_id, runs_dir)``."""
    from swingboard_common.domains import reserve_domain_id

    with reserve_domain_id(domain_ids) as domain_id:
        os.environ["ROS_DOMAIN_ID"] = str(domain_id)
        runs_dir = pathlib.Path(tempfile.mkdtemp(prefix=f"{name}-"))
        yield domain_id, runs_dir
        shutil.rmtree(runs_dir, ignore_errors=True)


def load() -> str:
    """The load average as ``uptime`` prints it (1, 5, 15 min)."""
    return ", ".join(f"{value:.2f}" for value in os.getloadavg())


def cpu_seconds(pid: int) -> float | None:
    """user + sys CPU time of a process (all its threads), s; None once it is gone."""
    try:
        fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_session(cli: list[str], run_dir: pathlib.Path, on_up=None, on_start=None, on_tick=None,
                on_end=None) -> str:
    """Bring the bed up (``swingboard-session`` arguments ``cli``), follow one session to its end, close.

    Parameters
    ----------
    cli : list of str
        Arguments as ``run.sh`` takes them (``--cycles``, ``--set``, ...).
    run_dir : pathlib.Path
        The run's directory (bag, logs).
    on_up : callable, optional
        ``on_up(session)`` once the bed is up (subscribe, start the session).
    on_start : callable, optional
        ``on_start(session)`` when the session first leaves IDLE.
    on_tick : callable, optional
        ``on_tick(session, status)`` after each 50 ms spin with a SessionStatus; a string it returns
        ends the run with that outcome.
    on_end : callable, optional
        ``on_end(session, outcome)`` when the session ended ("completed", "faulted" or ``on_tick``'s),
        before the bed is closed.

    Returns
    -------
    str
        The outcome: "completed", "faulted", ``on_tick``'s, "failed: ..." or "not started".
    """
    from swingboard_bringup.bringup import BringupError, Session, parse_args
    from swingboard_bringup.ros_client import ServiceError
    from swingboard_msgs.msg import SessionStatus

    session = Session(parse_args(cli), run_dir)
    signal.signal(signal.SIGINT, lambda *_: setattr(session, "interrupted", True))
    outcome = "not started"
    try:
        session.bring_up(ROOT / "config")
        if on_up:
            on_up(session)
        left_idle = False
        while not session.interrupted:
            session._check_alive()
            session.client.spin_for(0.05)
            status = session.latest.get("session")
            if status is None:
                continue
            if status.state != SessionStatus.STATE_IDLE and not left_idle:
                left_idle = True
                if on_start:
                    on_start(session)
            ended = on_tick(session, status) if on_tick else None
            if ended is None and status.state == SessionStatus.STATE_FAULTED:
                ended = "faulted"
            if ended is None and left_idle and status.state == SessionStatus.STATE_IDLE:
                ended = "completed"
            if ended is not None:
                outcome = ended
                if on_end:
                    on_end(session, outcome)
                break
    except (BringupError, ServiceError) as error:
        outcome = f"failed: {error}"
    finally:
        session.close()
    return outcome
