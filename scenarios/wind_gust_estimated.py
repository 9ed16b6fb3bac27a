"""Scenario 2 with sensors, an EKF and offset-free control (docs/estimation.md).

Run it (the same options as `slung-drake run`; edit wind_gust_estimated.toml beside this
file to change it):

    python scenarios/wind_gust_estimated.py [--controller NAME ...]
        [--solver rti|sqp|ipopt|snopt] [--duration S] [--feedback perfect|estimated]
        [--out DIR] [--meshcat]
"""

import sys
from pathlib import Path

from slung_drake.cli import scenario_script_main

if __name__ == "__main__":
    sys.exit(scenario_script_main(Path(__file__).with_suffix(".toml")))
