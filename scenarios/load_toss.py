"""Beyond the paper: the load tossed over the top of a hovering quad; bring it back under it.

Run it (the same options as `slung-drake run`; edit load_toss.toml beside this file to
change it):

    python scenarios/load_toss.py [--controller NAME ...]
        [--solver rti|sqp|ipopt|snopt]
                             [--duration S] [--out DIR] [--meshcat]
"""

import sys
from pathlib import Path

from slung_drake.cli import scenario_script_main

if __name__ == "__main__":
    sys.exit(scenario_script_main(Path(__file__).with_suffix(".toml")))
