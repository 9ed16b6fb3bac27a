"""Scenario 2: hold hover through a MIL-F-8785C discrete gust in +x.

Run it (the same options as `slung-drake run`; edit wind_gust.toml beside this file to change it):

    python scenarios/wind_gust.py [--controller NAME ...] [--solver rti|sqp|ipopt|snopt]
                             [--duration S] [--out DIR] [--meshcat]
"""

import sys
from pathlib import Path

from slung_drake.cli import scenario_script_main

if __name__ == "__main__":
    sys.exit(scenario_script_main(Path(__file__).with_suffix(".toml")))
