# SPDX-License-Identifier: Apache-2.0
"""Say at the end of every run whether the Blender tests ran, and with which npt: a skip with
`pytest -q` is otherwise one letter."""

import shutil

from test_blender_addon import find_npt


def pytest_terminal_summary(terminalreporter):
    blender = shutil.which("blender")
    npt = find_npt()
    if blender is None:
        line = (
            "blender add-on tests SKIPPED: blender is not on PATH "
            "(apt-get install blender python3-numpy)"
        )
    elif npt is None:
        line = f"blender add-on tests ran with {blender}; those running npt SKIPPED: no npt"
    else:
        line = f"blender add-on tests ran with {blender} and {npt}"
    terminalreporter.write_line(line)
