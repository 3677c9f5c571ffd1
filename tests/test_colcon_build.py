"""src/ is also a colcon workspace: it builds with colcon against a ROS Jazzy prefix (here the venv)."""
import os
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
EXECUTABLES = {
    "swingboard_controller": ["trajectory_generator", "controller", "safety_monitor"],
    "swingboard_driver": ["driver"],
    "swingboard_recorder": ["recorder", "swingboard-replay", "swingboard-report"],
    "swingboard_dynamics": ["swingboard-analyze"],
    "swingboard_bringup": ["swingboard", "swingboard-session"],
    "swingboard_view": ["linkage_state_publisher", "foxglove_bridge", "swingboard-description"],
}


@pytest.mark.slow
def test_colcon_builds_every_package_with_executables_where_ros2_run_looks(tmp_path):
    venv = pathlib.Path(sys.prefix)
    colcon = venv / "bin" / "colcon"
    assert colcon.exists(), "colcon is pinned in requirements.lock"
    shutil.copytree(ROOT / "src", tmp_path / "src",
                    ignore=shutil.ignore_patterns("__pycache__", "build", "*.egg-info", "test"))
    env = dict(os.environ, AMENT_PREFIX_PATH=str(venv), CMAKE_PREFIX_PATH=str(venv),
               PATH=f"{venv / 'bin'}:{os.environ['PATH']}")
    result = subprocess.run([str(colcon), "build", "--cmake-args", "-DBUILD_TESTING=OFF",
                             f"-DPython3_EXECUTABLE={sys.executable}"],
                            cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    install = tmp_path / "install"
    assert (install / "swingboard_msgs" / "share" / "swingboard_msgs" / "msg" / "BoardState.msg").exists()
    for package, executables in EXECUTABLES.items():
        assert (install / package / "share" / package / "package.xml").exists()
        for executable in executables:
            assert (install / package / "lib" / package / executable).exists(), (package, executable)
