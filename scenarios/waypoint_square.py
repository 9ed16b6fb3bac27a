"""Scenario 3: fly the inclined 5 m square circuit, keeping the load from swinging.

Run it (the same options as `slung-drake run`; edit waypoint_square.toml beside this file to
change it):

    python scenarios/waypoint_square.py [--controller NAME ...]
        [--solver rti|sqp|ipopt|snopt]
                             [--duration S] [--out DIR] [--meshcat]
"""

import sys
from pathlib import Path

from slung_drake.cli import scenario_script_main

if __name__ == "__main__":
    sys.exit(scenario_script_main(Path(__file__).with_suffix(".toml")))
