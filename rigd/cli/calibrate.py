"""`rigd calibrate --config F`: the guided two-point calibration of the level sensors and the
pumps against F's driver (rigd/calibrate/); its body is imported when the command runs."""

from __future__ import annotations


def register(sub) -> None:
    from . import _config_args

    p = sub.add_parser("calibrate", help="two-point calibration of each level sensor and pump "
                       "against the driver: prints the [[driver.levels]] / [[driver.pumps]] "
                       "tables, --write puts them into the config", allow_abbrev=False)
    _config_args(p)
    p.add_argument("--samples", default="40", metavar="N", help="raw readings averaged at "
                   "each level mark, 20 a second (default 40)")
    p.add_argument("--pump-v", default="2,4", metavar="A,B", help="the two voltages each "
                   "pump runs at, by the config's present calibration (default 2,4)")
    p.add_argument("--yes", action="store_true", help="run the pumps without asking first")
    p.add_argument("--write", action="store_true", help="write the fitted tables into the "
                   "--config file (a text edit: the rest of the file and its comments kept)")
    p.set_defaults(func=cmd_calibrate)


def cmd_calibrate(args) -> int:
    from ..calibrate.command import main

    return main(args)
