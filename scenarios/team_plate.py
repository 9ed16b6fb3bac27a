"""Three vehicles fly a triangular plate through a figure-eight, yawing it 90 deg.

Run it (the same options as `slung-drake run`; edit team_plate.toml beside this file to change it):

    python scenarios/team_plate.py [--controller NAME ...] [--duration S]
                              [--out DIR] [--meshcat]
"""

import sys
from pathlib import Path

from slung_drake.cli import scenario_script_main

if __name__ == "__main__":
    sys.exit(scenario_script_main(Path(__file__).with_suffix(".toml")))
