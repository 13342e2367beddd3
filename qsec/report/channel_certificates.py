"""A certificate of its own for each channel the scenario flies (issue 14, item 4).

The design's P (:mod:`qsec.report.channels`), whose worst case is the yaw-torque ramp, promises
levels 3-4 orders of magnitude above the lower bounds of the channels the paper's scenario
excites. Here each of those channels gets its own P: :func:`qsec.certify.continuation_common_P`
on the restricted loop, started from the design's P at its channel level, every level proven by
:func:`qsec.certify.verify_certificate` (extended precision) at the distinct vertices. The
budget is counted in evaluations, so the table is the same on every run of the same machine.

``python -m qsec.report.channel_certificates --force`` writes
``data/design/channel_certificates.csv``, its manifest ``.json`` and the P's
(``channel_certificates.npz``, loaded without pickle, sha256 in the manifest).
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from qsec import certify
from qsec.certify.bounds import mean_system_hinf
from qsec.certify.channels import CHANNEL_SLACK, channel_groups, channel_level, restricted_loop
from qsec.gains import load_certificate, load_design
from qsec.model.params import Setup, paper_setup
from qsec.report.brackets import design_loops
from qsec.report.sweeps import (_design_hashes, _regenerate_cli, _regeneration_parser,
                                load_table_arrays, refuse_existing, save_table_arrays)

__all__ = ["CHANNEL_CERTIFICATE_TABLE", "FLOWN_CHANNELS", "CHANNEL_CERTIFICATE_COLUMNS",
           "channel_certificate", "regenerate_channel_certificates",
           "load_channel_certificates", "main"]

CHANNEL_CERTIFICATE_TABLE = Path("data/design/channel_certificates.csv")
FLOWN_CHANNELS = ("thrust", "sensor", "n", "v", "r")
"""The inputs the paper's scenario excites (the torque attacks are white, std 1e-4: no ramp)."""
CHANNEL_CERTIFICATE_COLUMNS = ["design", "input", "output", "design_P_level", "own_P_level",
                               "lower_bound", "own_factor", "certified", "levels",
                               "evaluations", "vertices"]


def channel_certificate(setup: Setup, name: str, channel: str, output: str = "tracking",
                        gains_dir="data/gains", evaluations: int = 900, max_eval: int = 300,
                        n_freq: int = 60) -> tuple:
    """(table row, P) of one channel of one stored design, its level with a P of its own.

    Parameters
    ----------
    setup : Setup
    name : str
        Stored design in ``gains_dir``.
    channel : str
        Input group of :func:`qsec.certify.channel_groups` ('thrust', 'sensor', 'n', ...).
    output : str
        Output group ('tracking', 'state estimation', 'attack estimation').
    evaluations : int
        Budget of the continuation, in evaluations of the search (deterministic).
    max_eval : int
        Evaluations per level.
    n_freq : int
        Frequency grid of the rigorous lower bound.

    Returns
    -------
    (dict, ndarray)

    Raises
    ------
    ValueError
        ``channel`` / ``output``: not a group of the design's loop.
    """
    design = load_design(Path(gains_dir) / name, setup)
    P0, _ = load_certificate(Path(gains_dir) / name)
    _, loop = design_loops(setup, design)
    inputs, outputs = channel_groups(loop)
    if channel not in inputs:
        raise ValueError(f"channel: must be one of {sorted(inputs)}, got {channel!r}")
    if output not in outputs:
        raise ValueError(f"output: must be one of {sorted(outputs)}, got {output!r}")
    sub = restricted_loop(loop, inputs[channel], outputs[output])
    lb = max(mean_system_hinf(sub, v, n_freq)[0] for v in range(sub.n_vertices))
    start = channel_level(sub, P0) * (1 + CHANNEL_SLACK)
    res = certify.continuation_common_P(sub, P0, start, lb, budget_seconds=1e12,
                                        budget_evaluations=int(evaluations),
                                        max_eval=int(max_eval))
    row = {"design": name, "input": channel, "output": output, "design_P_level": start,
           "own_P_level": res["rho"], "lower_bound": lb, "own_factor": res["rho"] / lb,
           "certified": bool(res["proof"].passed), "levels": len(res["history"]) - 1,
           "evaluations": int(res["evaluations"]), "vertices": int(sub.n_vertices)}
    return row, res["P"]


def regenerate_channel_certificates(path=CHANNEL_CERTIFICATE_TABLE, gains_dir="data/gains",
                                    force: bool = False, designs=("ours_lmi",),
                                    channels=FLOWN_CHANNELS, evaluations: int = 900,
                                    threads: int = 2, progress=None) -> Path:
    """Recompute the stored table, its P's (.npz) and its manifest (minutes per channel).

    Raises
    ------
    ValueError
        ``force``: when ``path`` or its .npz exists and ``force`` is False (nothing computed).
    """
    import pandas as pd
    path = refuse_existing(path, force)
    refuse_existing(path.with_suffix(".npz"), force)
    setup = paper_setup()
    rows, Ps, t0 = [], {}, time.perf_counter()
    jobs = [(name, ch) for name in designs for ch in channels]
    # each channel's continuation is independent and budgeted in evaluations: the threads
    # (numpy's eigensolvers release the GIL) change no number
    with ThreadPoolExecutor(max_workers=max(1, int(threads))) as pool:
        done = list(pool.map(lambda job: channel_certificate(
            setup, job[0], job[1], gains_dir=gains_dir, evaluations=evaluations), jobs))
    for (name, ch), (row, P) in zip(jobs, done):
        rows.append(row)
        Ps[f"P_{name}_{ch}"] = P
        if progress is not None:
            progress(f"{name} {ch} -> tracking: {row['design_P_level']:.4g} with the "
                     f"design's P, {row['own_P_level']:.4g} with its own "
                     f"({row['own_factor']:.3g} x the bound {row['lower_bound']:.3g}), "
                     f"{time.perf_counter() - t0:.0f} s")
    manifest = {"setup_hash": setup.hash(), "designs": list(designs), "channels": list(channels),
                "design_npz_sha256": _design_hashes(designs, gains_dir),
                "evaluations_per_channel": int(evaluations),
                "method": "continuation_common_P on the restricted loop from the design's P at "
                          "its channel level, each level proven by verify_certificate "
                          "(extended precision) at the distinct vertices"}
    return save_table_arrays(pd.DataFrame(rows, columns=CHANNEL_CERTIFICATE_COLUMNS), path,
                             manifest, Ps)


def load_channel_certificates(path=CHANNEL_CERTIFICATE_TABLE):
    """(table, manifest, {(design, input): P}), checked against the manifest, no pickle.

    Raises
    ------
    ValueError
        As :func:`qsec.report.sweeps.load_table_arrays`.
    """
    table, manifest, arrays = load_table_arrays(path)
    Ps = {(d, c): arrays[f"P_{d}_{c}"] for d in manifest["designs"] for c in manifest["channels"]}
    return table, manifest, Ps


def main(argv=None) -> int:
    """``python -m qsec.report.channel_certificates --force``: regenerate the stored table."""
    ap = _regeneration_parser("channel_certificates", CHANNEL_CERTIFICATE_TABLE)
    ap.add_argument("--designs", nargs="*", default=["ours_lmi"])
    ap.add_argument("--evaluations", type=int, default=900)
    ap.add_argument("--threads", type=int, default=2, help="channels at once (no number changes)")
    args = ap.parse_args(argv)
    return _regenerate_cli("channel certificates", args.out,
                           lambda: regenerate_channel_certificates(
                               args.out, args.gains_dir, force=args.force, designs=args.designs,
                               evaluations=args.evaluations, threads=args.threads,
                               progress=lambda m: print(m, flush=True)))


if __name__ == "__main__":
    raise SystemExit(main())
