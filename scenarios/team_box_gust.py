"""Four vehicles hold a box in hover through a gust from the side.

Run it (the same options as `slung-drake run`; edit team_box_gust.toml beside this file to change
it):

    python scenarios/team_box_gust.py [--controller NAME ...] [--duration S]
                              [--out DIR] [--meshcat]
"""

import sys
from pathlib import Path

from slung_drake.cli import scenario_script_main

if __name__ == "__main__":
    sys.exit(scenario_script_main(Path(__file__).with_suffix(".toml")))
