"""Down a warehouse aisle between shelves and round the corner at its end.

Run it (the same options as `slung-drake run`; edit warehouse.toml beside this file to change it):

    python scenarios/warehouse.py [--controller NAME ...] [--duration S]
                              [--out DIR] [--meshcat]
"""

import sys
from pathlib import Path

from slung_drake.cli import scenario_script_main

if __name__ == "__main__":
    sys.exit(scenario_script_main(Path(__file__).with_suffix(".toml")))
