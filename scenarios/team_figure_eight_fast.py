"""Three vehicles fly a 1.4 kg plate through a 4 m figure-eight at 2 m/s peak speed.

Run it (the same options as `slung-drake run`; edit team_figure_eight_fast.toml beside this file to
change it):

    python scenarios/team_figure_eight_fast.py [--controller NAME ...] [--duration S]
                              [--out DIR] [--meshcat]
"""

import sys
from pathlib import Path

from slung_drake.cli import scenario_script_main

if __name__ == "__main__":
    sys.exit(scenario_script_main(Path(__file__).with_suffix(".toml")))
