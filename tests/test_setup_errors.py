"""scripts/setup.sh says clearly what to install when the machine lacks Python 3.12/3.11 or a compiler."""
import os
import pathlib
import shutil
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
# The few tools setup.sh runs before it checks what is missing.
_BASE_TOOLS = ["bash", "dirname", "mkdir", "flock", "rm", "cat"]


def _restricted_path(tmp_path, extra_tools):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for tool in _BASE_TOOLS:
        (bin_dir / tool).symlink_to(shutil.which(tool))
    for name, target in extra_tools.items():
        (bin_dir / name).symlink_to(target)
    return str(bin_dir)


def _run_setup(tmp_path, path):
    env = {"PATH": path, "HOME": str(tmp_path), "PYENV_ROOT": str(tmp_path / "no-pyenv"),
           "SWINGBOARD_VENV": str(tmp_path / "venv")}
    return subprocess.run([shutil.which("bash"), str(ROOT / "scripts" / "setup.sh")], env=env,
                          capture_output=True, text=True, timeout=120)


def test_missing_python_names_what_to_install(tmp_path):
    result = _run_setup(tmp_path, _restricted_path(tmp_path, {}))
    assert result.returncode != 0
    assert "Python 3.12 (or 3.11)" in result.stderr and "install" in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "venv").exists()


def test_missing_compiler_names_what_to_install(tmp_path):
    python = shutil.which("python3.12") or shutil.which("python3.11")
    if python is None:
        pytest.skip("no Python 3.12/3.11 on PATH to get past the interpreter check")
    real_python = os.path.realpath(subprocess.check_output(
        [python, "-c", "import sys; print(sys.executable)"], text=True).strip())
    result = _run_setup(tmp_path, _restricted_path(tmp_path, {"python3.12": real_python}))
    assert result.returncode != 0
    assert "no C compiler found" in result.stderr and "apt-get install" in result.stderr
    assert "Traceback" not in result.stderr
