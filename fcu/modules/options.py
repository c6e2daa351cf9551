"""The firmware's command-line option groups that ``gcs sitl`` passes through, defined once so
``fcu`` and ``gcs sitl`` parse the same values the same way (fcu.platform.argtypes)."""

from __future__ import annotations

import argparse

from fcu.modules.core import GCS_LOSS_ACTIONS
from fcu.platform.argtypes import bounded

PLANT_TIMEOUT_S = 0.5  # default --plant-timeout: no state for this long [s wall] = link lost


def add_failsafe_options(ap: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--plant-timeout --gcs-timeout --gcs-loss-action``."""
    ap.add_argument("--plant-timeout", type=bounded("--plant-timeout", 0.0, 3600.0, lo_open=True,
                                                    unit="s"),
                    default=PLANT_TIMEOUT_S, metavar="S",
                    help="no state for S wall seconds = plant link lost (health; failsafe in "
                         f"real time; default {PLANT_TIMEOUT_S:g})")
    ap.add_argument("--gcs-timeout", type=bounded("--gcs-timeout", 0.0, 3600.0, unit="s"),
                    default=0.0, metavar="S",
                    help="no ground-station message for S seconds (simulated in lockstep) = "
                         "link lost (default 0 = off)")
    ap.add_argument("--gcs-loss-action", choices=GCS_LOSS_ACTIONS, default="hold",
                    help="what a lost ground-station link does to a running maneuver "
                         "(default hold)")
