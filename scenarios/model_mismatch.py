"""A wrong load model identified in flight: the vehicle carries 1.8 kg on 1.2 m, the controllers
believe 1.5 kg on 1.5 m; the EKF identifies both from the vehicle's motion and NMPC and LQR
adapt to what it finds (issue 20, docs/estimation.md#wrong-models).

Run it (the same options as `slung-drake run`; edit model_mismatch.toml beside this file to
change it):

    python scenarios/model_mismatch.py [--controller NAME ...]
        [--feedback estimated|perfect] [--duration S] [--out DIR] [--meshcat]
"""

import sys
from pathlib import Path

from slung_drake.cli import scenario_script_main

if __name__ == "__main__":
    sys.exit(scenario_script_main(Path(__file__).with_suffix(".toml")))
