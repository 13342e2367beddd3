"""The level of each channel of the stored designs (issue 14): ``data/design/channel_levels.csv``.

For every stored design, input group (v, n, thrust, roll/pitch torque, yaw torque, sensor
attack, r) and output group (tracking, state estimation, attack estimation): the level proven
with the design's certificate P (:func:`qsec.certify.channels.channel_levels`) beside the
rigorous lower bound of that channel. The paper's scalar rho is all inputs to all outputs; the
channels say what the certificate promises for the signals the scenario excites.

``python -m qsec.report.channels --force`` regenerates the table (minutes); the notebook loads
it and re-proves a sample.
"""

from __future__ import annotations

from pathlib import Path

from qsec import certify
from qsec.certify.channels import channel_levels
from qsec.gains import load_certificate, load_design
from qsec.model.params import Setup, paper_setup
from qsec.report.sweeps import (_design_hashes, _regenerate_cli, _regeneration_parser,
                                load_sweep_table, refuse_existing, save_sweep_table)

__all__ = ["CHANNEL_TABLE", "CHANNEL_DESIGNS", "design_channel_levels", "channel_level_table",
           "regenerate_channel_levels", "load_channel_levels", "main"]

CHANNEL_TABLE = Path("data/design/channel_levels.csv")
CHANNEL_DESIGNS = ("ours_security", "conventional", "ours_lmi", "conventional_pdc")
"""The stored designs tabulated (those present in the gains folder)."""


def design_channel_levels(setup: Setup, name: str, gains_dir="data/gains", n_freq: int = 60,
                          precision: str = "extended") -> list:
    """The channel rows of one stored design (:func:`qsec.certify.channels.channel_levels`).

    Parameters
    ----------
    setup : Setup
    name : str
        Stored design in ``gains_dir``.
    gains_dir : str or Path
    n_freq : int
        Frequency grid of the lower bounds (any grid gives a valid bound).
    precision : {'extended', 'double'}
        Of the proof (the Kalman design's P, cond 1.5e10, is proven in extended only).

    Returns
    -------
    list of dict
    """
    stem = Path(gains_dir) / name
    design = load_design(stem, setup)
    P, _ = load_certificate(stem)
    plant_rules, ctl_rules = certify.certificate_vertices(design, 32)
    full = certify.lifted_loop(setup, design, vertices=plant_rules, controller_rules=ctl_rules)
    first, _ = certify.distinct_rules(full)
    loop = certify.select_vertices(full, first)
    return channel_levels(loop, P, n_freq=n_freq, design=name, precision=precision)


def channel_level_table(setup: Setup | None = None, gains_dir="data/gains", designs=None,
                        progress=None):
    """The channel levels of the stored designs, one row per (design, input, output).

    Returns
    -------
    pandas.DataFrame
        Columns ``design, input, output, level, lower_bound, certified``.
    """
    import pandas as pd
    setup = paper_setup() if setup is None else setup
    designs = [d for d in (designs or CHANNEL_DESIGNS)
               if (Path(gains_dir) / f"{d}.json").exists()]
    rows = []
    for name in designs:
        if progress is not None:
            progress(f"channels: {name}")
        rows += design_channel_levels(setup, name, gains_dir)
    return pd.DataFrame(rows, columns=["design", "input", "output", "level", "lower_bound",
                                       "certified"])


def _manifest(setup, gains_dir, designs):
    return {"setup_hash": setup.hash(), "designs": list(designs),
            "design_npz_sha256": _design_hashes(designs, gains_dir),
            "method": "level with the design's certificate P (Schur complement of the restricted "
                      "MS-BRL), proven by verify_certificate; lower bound: H-infinity norm of "
                      "the channel's delay-mean system"}


def regenerate_channel_levels(path=CHANNEL_TABLE, gains_dir="data/gains", force: bool = False,
                              progress=None) -> Path:
    """Recompute the stored channel table and its manifest (minutes).

    Raises
    ------
    ValueError
        ``force``: when ``path`` exists and ``force`` is False (nothing is computed).
    """
    path = refuse_existing(path, force)
    setup = paper_setup()
    table = channel_level_table(setup, gains_dir, progress=progress)
    return save_sweep_table(table, path, _manifest(setup, gains_dir,
                                                   list(dict.fromkeys(table.design))))


def load_channel_levels(path=CHANNEL_TABLE):
    """The stored table and its manifest, checked (:func:`qsec.report.sweeps.load_sweep_table`)."""
    return load_sweep_table(path)


def main(argv=None) -> int:
    """``python -m qsec.report.channels --force``: regenerate the stored table."""
    args = _regeneration_parser("channels", CHANNEL_TABLE).parse_args(argv)
    return _regenerate_cli("channels", args.out, lambda: regenerate_channel_levels(
        args.out, args.gains_dir, force=args.force, progress=lambda m: print(m, flush=True)))


if __name__ == "__main__":
    raise SystemExit(main())
