"""The report and the course page as a browser shows and prints them (Debian's chromium, headless).

Each page is opened from disk (file://, no server, no network) and rendered to a PNG and to an
A4 PDF. The PNGs are kept for people to look at in ``build/report-screenshots/`` of the repo
(or ``$SWINGBOARD_SCREENSHOT_DIR``). scripts/setup.sh installs chromium and chromium-driver; where
they are missing (setup not run as root) these tests skip, saying so.
"""
from __future__ import annotations

import os
import pathlib
import shutil
import subprocess

import numpy as np
import pytest

from swingboard_recorder import report
from swingboard_recorder.course import build_course

REPO = pathlib.Path(__file__).resolve().parents[3]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
WIDTH, HEIGHT = 1280, 2600
STOP_RED = (0xb3, 0x26, 0x1e)       # the outcome bar of a stopped session (report_html.STYLE --stop)

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (scripts/setup.sh installs "
                                                         "the Debian packages chromium and chromium-driver)")


def screenshot_dir() -> pathlib.Path:
    path = pathlib.Path(os.environ.get("SWINGBOARD_SCREENSHOT_DIR", REPO / "build" / "report-screenshots"))
    path.mkdir(parents=True, exist_ok=True)
    return path


def chromium(page: pathlib.Path, profile: pathlib.Path, *options: str) -> subprocess.CompletedProcess:
    """Run headless chromium on ``page`` with its own profile directory (parallel runs never share one)."""
    command = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
               "--no-first-run", "--disable-extensions", "--disable-dev-shm-usage",
               f"--user-data-dir={profile}", *options, page.resolve().as_uri()]
    return subprocess.run(command, capture_output=True, text=True, timeout=180)


def render(page: pathlib.Path, png: pathlib.Path, pdf: pathlib.Path, tmp_path) -> np.ndarray:
    """Screenshot and print ``page``; returns the screenshot's RGB pixels."""
    from PIL import Image

    result = chromium(page, tmp_path / "profile-png", f"--window-size={WIDTH},{HEIGHT}", f"--screenshot={png}")
    assert png.is_file(), result.stderr[-2000:]
    result = chromium(page, tmp_path / "profile-pdf", "--no-pdf-header-footer", f"--print-to-pdf={pdf}")
    assert pdf.is_file(), result.stderr[-2000:]
    data = pdf.read_bytes()
    assert data.startswith(b"%PDF") and data.count(b"/Type /Page") + data.count(b"/Type/Page") >= 2
    with Image.open(png) as image:
        assert image.size == (WIDTH, HEIGHT)
        return np.asarray(image.convert("RGB"))


def assert_rendered(pixels: np.ndarray, reaches: float) -> None:
    """Not a blank page: text (dark pixels) down to ``reaches`` of the height, and colour (plots, outcome)."""
    dark = (pixels.sum(axis=2) < 200)
    rows_with_text = np.flatnonzero(dark.any(axis=1))
    assert len(rows_with_text) > 300 and rows_with_text.max() > reaches * HEIGHT
    spread = pixels.max(axis=2).astype(int) - pixels.min(axis=2).astype(int)
    assert np.count_nonzero(spread > 60) > 2000     # coloured pixels: plots, the outcome bar


def test_the_report_and_the_course_page_render_in_chromium(therapy_bag, tmp_path):
    shots = screenshot_dir()
    day = 86_400 * 10 ** 9
    bags = [therapy_bag("runs/s1", flexion_deg=10.0, extension_deg=12.0),
            therapy_bag("runs/s2", flexion_deg=12.0, extension_deg=14.0, start_ns=1_765_000_000_000_000_000 + day,
                        stop="estop", stop_at=8.0),
            therapy_bag("runs/s3", flexion_deg=14.0, extension_deg=15.0, start_ns=1_765_000_000_000_000_000 + 2 * day,
                        reversal_at=9.0),
            therapy_bag("runs/s4", flexion_deg=14.0, extension_deg=16.0, start_ns=1_765_000_000_000_000_000 + 3 * day,
                        stop="fault", stop_at=15.0)]
    for bag in bags:
        report.build_report(bag["directory"])
    _, course_out = build_course(tmp_path / "runs")

    stopped = render(bags[1]["directory"] / "report" / "index.html", shots / "report-estop.png",
                     tmp_path / "report.pdf", tmp_path)
    assert_rendered(stopped, 0.9)      # the report is longer than the window
    # the red outcome bar of a stopped session is drawn near the top of the page
    red = np.all(np.abs(stopped[:400].astype(int) - STOP_RED) < 8, axis=2)
    assert np.count_nonzero(red) > 500

    completed = render(bags[0]["directory"] / "report" / "index.html", shots / "report-completed.png",
                       tmp_path / "completed.pdf", tmp_path)
    assert_rendered(completed, 0.9)
    assert np.count_nonzero(np.all(np.abs(completed[:400].astype(int) - STOP_RED) < 8, axis=2)) == 0

    course = render(course_out / "index.html", shots / "course.png", tmp_path / "course.pdf", tmp_path)
    assert_rendered(course, 0.3)       # the table and the trend plot of one course
    # the DOM as the browser built it holds the four sessions' outcome lines
    dom = chromium(course_out / "index.html", tmp_path / "profile-dom", "--dump-dom").stdout
    assert dom.count("<tr") >= 5 and "Stopped at cycle 2 of 3" in dom and "Completed 3 of 3 cycles" in dom

    print_layout([(bags[3]["directory"] / "report" / "index.html", shots / "report-fault-print.png"),
                  (course_out / "index.html", shots / "course-print.png")], tmp_path)


def print_layout(pages, tmp_path) -> None:
    """Each page with the print style at A4 width (chromedriver): nothing wider than the paper.

    The screenshots (``*-print.png``) show the pages as they print, collapsed sections open.
    """
    selenium = pytest.importorskip("selenium", reason="selenium drives chromium for the print layout")
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    driver_path = shutil.which("chromedriver")
    if driver_path is None:
        pytest.skip("chromedriver not installed (Debian package chromium-driver)")
    options = Options()
    options.binary_location = CHROMIUM
    a4 = 794   # CSS px of A4's 210 mm
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                     "--disable-dev-shm-usage", f"--window-size={a4},2800", f"--user-data-dir={tmp_path / 'profile-print'}"):
        options.add_argument(argument)
    driver = webdriver.Chrome(options=options, service=Service(driver_path))
    try:
        for page, png in pages:
            driver.get(page.resolve().as_uri())
            driver.execute_cdp_cmd("Emulation.setEmulatedMedia", {"media": "print"})
            driver.execute_script("window.dispatchEvent(new Event('beforeprint'))")
            closed = driver.execute_script("return document.querySelectorAll('details:not([open])').length")
            width = driver.execute_script("return [document.documentElement.scrollWidth, window.innerWidth]")
            driver.save_screenshot(str(png))
            assert closed == 0, f"{page}: collapsed sections would print closed"
            assert width[0] <= width[1], f"{page}: wider than A4 in print ({width[0]} > {width[1]} px)"
    finally:
        driver.quit()
    del selenium
