"""Expose a package's console scripts where `ros2 run` and launch look: <prefix>/lib/<package>/.

pip puts console scripts in <venv>/bin only; colcon (through setup.cfg) puts them in
lib/<package>. Linking them lets both layouts work from the one venv.
"""
import pathlib
import sys
from importlib import metadata


def main(package: str, prefix: str) -> None:
    lib_dir = pathlib.Path(prefix) / "lib" / package
    lib_dir.mkdir(parents=True, exist_ok=True)
    for entry in metadata.distribution(package).entry_points:
        if entry.group != "console_scripts":
            continue
        link = lib_dir / entry.name
        link.unlink(missing_ok=True)
        # Relative, so the venv keeps working when the repo is moved.
        link.symlink_to(pathlib.Path('..', '..', 'bin', entry.name))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
