"""Print the lock (constraints) file for the current venv: every dist-info distribution, pinned.

The ros-* wheels also ship egg-info stubs (rclpy==7.1.5, std_msgs==5.3.6, ...) that are not PyPI
distributions: pinning them would make the lock uninstallable, so only dist-info entries are kept, plus
EmPy, which installs from an sdist with egg-info.
"""

import importlib.metadata as md

SKIP = {"pip", "setuptools"}


def main() -> None:
    rows = {}
    for dist in md.distributions():
        name = dist.metadata["Name"]
        path = str(getattr(dist, "_path", ""))
        if name.lower() in SKIP:
            continue
        if path.endswith(".dist-info") or name.lower() == "empy":
            rows[name.lower()] = f"{name}=={dist.version}"
    print("# Lock file: exact versions of every distribution in the project venv. Regenerate: make lock")
    for key in sorted(rows):
        print(rows[key])


if __name__ == "__main__":
    main()
