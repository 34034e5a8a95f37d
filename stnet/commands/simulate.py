"""`stnet simulate`: synthetic scenes on a calibrated rig, stored in the AV16.3 layout.

The options and the run live with the simulator (`stnet.sim.cli`); this module registers them.
"""

from __future__ import annotations

import argparse

from ..sim.cli import add_simulate_parser, run_simulate


def add_parser(sub: argparse._SubParsersAction) -> None:
    add_simulate_parser(sub).set_defaults(run=run_simulate)
