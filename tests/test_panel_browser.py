"""The therapist panel in a real browser (Debian's chromium + chromedriver, selenium, headless)
against the running simulated bed: start a session, see the angle move, a speed accepted, a range
refused with the node's reason, the e-stop's STOP, and the bed lost. Screenshots go to build/screenshots/panel/
(or $SWINGBOARD_SCREENSHOTS) for people to look at."""
from __future__ import annotations

import os
import pathlib
import re
import shutil
import socket
import sys
import time
import urllib.request

import pytest

pytestmark = [pytest.mark.node, pytest.mark.slow]

REPO = pathlib.Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture
def browser():
    if not (CHROMIUM and CHROMEDRIVER):
        message = "chromium and chromedriver are not installed (scripts/setup.sh installs them as root)"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu",
                 "--window-size=1500,1000", "--no-first-run", "--disable-extensions",
                 "--disable-background-networking", "--disable-component-update"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    yield driver
    driver.quit()


@pytest.fixture
def screenshots():
    directory = pathlib.Path(os.environ.get("SWINGBOARD_SCREENSHOTS", REPO / "build" / "screenshots" / "panel"))
    directory.mkdir(parents=True, exist_ok=True)
    return directory


def _wait(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


def _wait_http(url: str, timeout: float) -> None:
    def up():
        try:
            with urllib.request.urlopen(url, timeout=2.0) as response:
                return response.status == 200
        except OSError:
            return False
    _wait(up, timeout, f"{url} to answer")


def _angle(driver) -> float | None:
    match = re.match(r"(-?[0-9.]+) deg", driver.find_element("id", "angle-value").text)
    return float(match.group(1)) if match else None


def test_panel_runs_a_session_accepts_a_speed_refuses_a_range_and_stops(bed, processes, browser, screenshots):
    from selenium.webdriver.common.by import By

    session = bed()
    port = _free_port()
    panel = processes.start([str(pathlib.Path(sys.prefix) / "bin" / "swingboard"), "panel", "--port", str(port),
                             "--safety-key-file", str(session.run_dir / "safety.key")],   # it verifies the MAC
                            name="panel")
    url = f"http://127.0.0.1:{port}/"
    _wait_http(url, 30.0)
    driver = browser
    driver.get(url)
    text = lambda element_id: driver.find_element(By.ID, element_id).text  # noqa: E731
    _wait(lambda: text("connection") == "bed connected (simulated bed)", 30.0, "the bed connected")
    _wait(lambda: text("safety-level").startswith(("OK", "WARN")), 10.0, "safety OK")
    assert "not verified" not in text("safety-level") and "verified with the bed's key" in text("safety-auth")
    _wait(lambda: driver.find_element(By.ID, "input-board_speed_deg_s").get_attribute("value"), 10.0,
          "the settings loaded")
    driver.save_screenshot(str(screenshots / "1-connected.png"))

    driver.find_element(By.ID, "btn-start").click()
    _wait(lambda: "done" in driver.find_element(By.ID, "answer").get_attribute("class"), 15.0,
          "the start confirmed by the node")
    _wait(lambda: text("session-state") not in ("IDLE", "-"), 10.0, "the session to leave IDLE")
    first = _wait(lambda: _angle(driver), 10.0, "a board angle")
    _wait(lambda: (a := _angle(driver)) is not None and abs(a - first) > 0.5, 30.0, "the live angle to change")
    assert text("session-cycle") != "-"
    driver.save_screenshot(str(screenshots / "2-running.png"))

    speed = driver.find_element(By.ID, "input-board_speed_deg_s")
    speed.clear()
    speed.send_keys("4.5")
    driver.find_element(By.ID, "set-board_speed_deg_s").click()
    _wait(lambda: "board_speed_deg_s" in text("answer"), 15.0, "the speed answer")
    assert "done" in driver.find_element(By.ID, "answer").get_attribute("class"), text("answer")

    flexion = driver.find_element(By.ID, "input-flexion_deg")
    flexion.clear()
    flexion.send_keys("80")
    driver.find_element(By.ID, "set-flexion_deg").click()
    _wait(lambda: "flexion_deg" in text("answer") and "refused" in text("answer"), 15.0, "the range refusal")
    answer = driver.find_element(By.ID, "answer")
    assert "refused" in answer.get_attribute("class")
    reason = answer.text.split("refused:", 1)[1].strip()
    assert reason and reason != "refused without a reason", answer.text
    assert "wrong parameter type" not in reason.lower(), answer.text     # the node's range reason
    driver.save_screenshot(str(screenshots / "3-range-refused.png"))

    driver.find_element(By.ID, "estop").click()
    _wait(lambda: text("safety-level").startswith("STOP"), 10.0, "the STOP after the e-stop")
    _wait(lambda: driver.find_elements(By.CSS_SELECTOR, "#safety-causes li"), 5.0, "the stop's cause")
    causes = text("safety-causes")
    assert "emergency" in causes.lower() or "e-stop" in causes.lower(), causes
    driver.save_screenshot(str(screenshots / "4-estop.png"))

    # The bed goes away (its safety monitor, the heartbeat, ends): the page says so at once and
    # offers no control but the e-stop.
    from swingboard_common import names

    session.processes.stop(session.processes.get(names.SAFETY_MONITOR))
    _wait(lambda: text("connection").startswith("BED NOT CONNECTED"), 5.0, "the panel to say the bed is lost")
    assert "no safety status" in text("connection")
    assert not driver.find_element(By.ID, "btn-start").is_enabled()
    assert driver.find_element(By.ID, "estop").is_enabled()
    driver.save_screenshot(str(screenshots / "5-bed-lost.png"))
    assert panel.poll() is None, "the panel server died"
