"""What a wheel of walker-rig contains: pyproject's package list is written by hand, so a
new package folder that is not in it works in the editable install and is missing from
every other one."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_folder_is_in_the_wheel():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = set(config["tool"]["setuptools"]["packages"])
    found = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for top in ("sim_model", "drivers", "rig")
        for init in (ROOT / top).rglob("__init__.py")
    }
    assert found == listed
