"""This host's pip configuration, for a container: its merged configuration (its files and PIP_*
variables) written as one pip.conf to the path given, and the podman volumes (one per line) that
show the container that file as /etc/pip.conf and every local path the configuration names (a
wheel folder, a file:// index, a CA bundle, a constraints file) at its own path, read-only.

    python3 scripts/host_pip.py OUT/pip.conf     (scripts/image.sh --host-pip; tests/test_image.py)
"""

import configparser
import os
import subprocess
import sys


def main(conf_path: str) -> None:
    merged, paths = configparser.ConfigParser(), set()
    listing = subprocess.run([sys.executable, "-m", "pip", "config", "list"], capture_output=True, text=True, check=True).stdout
    for line in listing.splitlines():
        key, _, value = line.partition("=")
        section, _, name = key.removeprefix(":env:").rpartition(".")
        section, value = section or "global", value.strip("'\"")
        if section not in merged:
            merged[section] = {}
        merged[section][name] = value
        for token in value.split():  # a file:// index links its files beside it, in the folder above
            path = os.path.dirname(token.removeprefix("file://").rstrip("/")) if token.startswith("file://") else token
            if path.startswith("/") and os.path.exists(path):
                paths.add(path)
    with open(conf_path, "w") as f:
        merged.write(f)
    print(f"{conf_path}:/etc/pip.conf:ro")
    print("\n".join(f"{p}:{p}:ro" for p in sorted(paths)))


if __name__ == "__main__":
    main(sys.argv[1])
