"""Experiment subcommands (registered by :mod:`rampc.cli.main`)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    return None
