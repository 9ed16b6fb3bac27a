"""Scenario 1: hover at 2 m with the load displaced 1 m; NMPC and LQR damp the swing.

Run it (the same options as `slung-drake run`; edit load_displacement.toml beside this file to
change it):

    python scenarios/load_displacement.py [--controller NAME ...]
        [--solver rti|sqp|ipopt|snopt]
                             [--duration S] [--out DIR] [--meshcat]
"""

import sys
from pathlib import Path

from slung_drake.cli import scenario_script_main

if __name__ == "__main__":
    sys.exit(scenario_script_main(Path(__file__).with_suffix(".toml")))
