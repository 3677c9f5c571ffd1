"""``swingboard-session --panel`` (what ``run.sh --panel`` runs): the bed waits for the therapist's
start on the panel, shuts down once that session has ended, and the panel links the report."""
from __future__ import annotations

import json
import os
import pathlib
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import pytest

# The short session of tests/conftest.py (FAST_SESSION), about 7 s per cycle.
FAST_SESSION = ["--set", "trajectory_generator:board_speed_deg_s:=6.0",
                "--set", "trajectory_generator:flexion_deg:=10.0",
                "--set", "trajectory_generator:extension_deg:=10.0",
                "--set", "trajectory_generator:hold_flexion:=0.3",
                "--set", "trajectory_generator:hold_extension:=0.3",
                "--set", "trajectory_generator:warmup_start_fraction:=0.8"]

pytestmark = [pytest.mark.node, pytest.mark.slow]


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _post(url: str, body: dict) -> dict:
    request = urllib.request.Request(url, data=json.dumps(body).encode(), method="POST",
                                     headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(request, timeout=15.0) as response:
        return json.loads(response.read())


def test_session_started_on_the_panel_ends_the_bed_and_the_report_is_linked(tmp_path, unheld_domain_id):
    port = _free_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    argv = [str(pathlib.Path(sys.prefix) / "bin" / "swingboard-session"), "--panel", "--panel-port", str(port),
            "--runs-dir", str(tmp_path), "--cycles", "1", "--domain", str(unheld_domain_id), *FAST_SESSION]
    log = open(tmp_path / "session.log", "wb")
    process = subprocess.Popen(argv, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        base = f"http://127.0.0.1:{port}"
        log_path = tmp_path / "session.log"
        # The panel answers once the bed is up; the start is accepted when the bed is ready.
        deadline = time.monotonic() + 90.0
        answer = None
        while time.monotonic() < deadline and process.poll() is None:
            try:
                answer = _post(base + "/api/command", {"action": "start"})
                if answer["ok"]:
                    break
            except OSError:
                pass
            time.sleep(1.0)
        assert answer and answer["ok"], (answer, log_path.read_text()[-2000:])
        time.sleep(1.5)                      # past the progress lines from before the start
        seen = len(log_path.read_text())
        # Simulated time in lockstep: a busy host slows the session, it never faults it.
        deadline = time.monotonic() + 180.0
        while time.monotonic() < deadline:
            assert process.poll() is None, log_path.read_text()[-3000:]
            new_text = log_path.read_text()[seen:]
            assert "session: FAULTED" not in new_text, new_text[-3000:]
            if "links the report" in new_text:
                break
            time.sleep(1.0)
        text = log_path.read_text()
        assert "session completed" in text, text[-3000:]
        run_dir = next(path for path in tmp_path.iterdir() if path.is_dir() and (path / "logs").is_dir())
        assert (run_dir / "report" / "index.html").is_file()
        with urllib.request.urlopen(base + "/report/index.html", timeout=10.0) as response:
            assert response.status == 200
        os.kill(process.pid, signal.SIGINT)
        assert process.wait(timeout=30.0) == 0, (tmp_path / "session.log").read_text()[-2000:]
    finally:
        if process.poll() is None:   # its ordered shutdown ends the nodes and the panel it started
            os.kill(process.pid, signal.SIGINT)
            try:
                process.wait(timeout=60.0)
            except subprocess.TimeoutExpired:
                os.kill(process.pid, signal.SIGKILL)
                process.wait()
        log.close()
