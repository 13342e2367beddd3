"""Argument parsing shared by the commands: one-line errors with exit status 2, typed bounds."""

from __future__ import annotations

import argparse
import math

__all__ = ["OneLineParser", "int_at_least", "number_at_least"]


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def int_at_least(minimum: int):
    """argparse type: an integer >= ``minimum``, with a message that names the bound."""
    def convert(text):
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text!r}")
        return value
    convert.__name__ = f"integer >= {minimum}"
    return convert


def number_at_least(minimum: float):
    """argparse type: a finite number >= ``minimum``."""
    def convert(text):
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value >= minimum):
            raise argparse.ArgumentTypeError(f"must be a number >= {minimum:g}, got {text}")
        return value
    convert.__name__ = f"number >= {minimum:g}"
    return convert
