"""``thermo-casadi configs list | copy NAME DIR``: the configs shipped with the package."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``configs`` command."""
    p = sub.add_parser(
        "configs",
        help="list the shipped configs, or copy one to start from",
        description="The programs, models, plants, faults, experiments, identification jobs and tuning "
        "configs that ship with thermo_casadi. Every command takes one by name where it takes a file "
        "(thermo-casadi run standard_3step; --plant chip_network) when no file of that name exists.",
    )
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    actions.required = True
    ls = actions.add_parser("list", help="every shipped config, by kind, with its description")
    ls.add_argument("--paths", action="store_true", help="print the file paths instead of descriptions")
    ls.set_defaults(func=run_list)
    cp = actions.add_parser("copy", help="copy a shipped config into a folder to edit it")
    cp.add_argument("name", help="its name (standard_3step) or kind/name (plants/paper_model4)")
    cp.add_argument("folder", type=Path, help="folder to copy it into (created if missing)")
    cp.add_argument("--force", action="store_true", help="overwrite a file of that name in the folder")
    cp.set_defaults(func=run_copy)


def run_list(args: argparse.Namespace) -> int:
    """Print the shipped configs grouped by kind."""
    from itertools import groupby

    from ..packaged import config_root, shipped_configs

    configs = shipped_configs()
    print(f"shipped configs in {config_root()} (use a name wherever a file is expected):")
    for kind, group in groupby(configs, key=lambda c: c.kind):
        print(f"{kind}:")
        for c in group:
            print(f"  {c.name:28s} {c.path if args.paths else c.summary()}")
    return 0


def run_copy(args: argparse.Namespace) -> int:
    """Copy one config into a folder."""
    from ..packaged import copy_config

    target = copy_config(args.name, args.folder, overwrite=args.force)
    print(f"wrote {target}")
    return 0
