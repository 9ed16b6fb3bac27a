"""Carry the load 12 m through a forest of eleven trunks, nothing touched.

Run it (the same options as `slung-drake run`; edit forest.toml beside this file to change it):

    python scenarios/forest.py [--controller NAME ...] [--duration S]
                              [--out DIR] [--meshcat]
"""

import sys
from pathlib import Path

from slung_drake.cli import scenario_script_main

if __name__ == "__main__":
    sys.exit(scenario_script_main(Path(__file__).with_suffix(".toml")))
