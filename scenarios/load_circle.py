"""Scenario 4: hold hover while the load follows a 1 m circle with a 3 s period.

Run it (the same options as `slung-drake run`; edit load_circle.toml beside this file to change it):

    python scenarios/load_circle.py [--controller NAME ...] [--solver rti|sqp|ipopt|snopt]
                             [--duration S] [--out DIR] [--meshcat]
"""

import sys
from pathlib import Path

from slung_drake.cli import scenario_script_main

if __name__ == "__main__":
    sys.exit(scenario_script_main(Path(__file__).with_suffix(".toml")))
