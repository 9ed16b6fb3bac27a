"""The 2 m/s team figure-eight on cables rated for 6 N.

Run it (the same options as `slung-drake run`; edit team_rated_cables.toml beside this file to
change it):

    python scenarios/team_rated_cables.py [--controller NAME ...] [--duration S]
                              [--out DIR] [--meshcat]
"""

import sys
from pathlib import Path

from slung_drake.cli import scenario_script_main

if __name__ == "__main__":
    sys.exit(scenario_script_main(Path(__file__).with_suffix(".toml")))
