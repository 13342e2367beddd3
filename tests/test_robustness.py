"""qsec.report.robustness: the grid, the runs (plant changed, model fixed), the reductions,
the stored table and its --force guard."""

import math
import pathlib

import numpy as np
import pandas as pd
import pytest

import qsec
from qsec.gains import load_design
from qsec.report import robustness as rb

ROOT = pathlib.Path(__file__).resolve().parents[1]
GAINS = ROOT / "data" / "gains"


def test_points_scale_mass_and_all_three_moments():
    setup = qsec.paper_setup()
    changes, labels = rb.robustness_points(setup)
    assert len(changes) == len(labels) == 5 * 5 * 2
    first, last = changes[0], changes[-1]
    assert first["quadrotor__mass"] == pytest.approx(1.6)
    assert first["quadrotor__inertia"] == pytest.approx((1.0, 1.0, 1.76))
    assert last["quadrotor__inertia"] == pytest.approx((1.5, 1.5, 2.64))
    assert last["network__downlink_delay_probability"] == last["network__uplink_delay_probability"] == 0.2
    assert labels[1] == {"mass_factor": 0.8, "inertia_factor": 0.9, "delay_probability": 0.05}
    with pytest.raises(ValueError, match="mass_factors: factors must be finite and > 0"):
        rb.robustness_points(setup, mass_factors=(0.0, 1.0))
    with pytest.raises(ValueError, match="inertia_factors: needs at least one value"):
        rb.robustness_points(setup, inertia_factors=())


def test_runs_fly_the_plant_with_the_designs_model():
    steps = 150
    table = rb.robustness_runs(designs=("ours_security",), mass_factors=(1.0, 1.2),
                               inertia_factors=(1.1,), delays=(0.2,), runs=2, steps=steps,
                               gains_dir=GAINS)
    assert list(table.columns) == list(rb.RUN_COLUMNS)
    paper = qsec.paper_setup()
    design = load_design(GAINS / "ours_security", paper)
    changes, _ = rb.robustness_points(paper, (1.2,), (1.1,), (0.2,))
    plant = paper.with_changes(**changes[0])
    assert plant.quadrotor.mass == pytest.approx(2.4)
    assert plant.quadrotor.inertia == pytest.approx((1.375, 1.375, 2.42))
    fixed = qsec.simulate(plant, design, runs=2, seed=0, steps=steps).summary()
    matched = qsec.simulate(plant, design, runs=2, seed=0, steps=steps,
                            model_setup="flown").summary()
    row = table[table.mass_factor == 1.2]
    assert np.array_equal(row.MISE_T.to_numpy(), fixed.MISE_T.to_numpy())
    assert not np.array_equal(row.MISE_T.to_numpy(), matched.MISE_T.to_numpy())
    assert np.allclose(row.tracking_rms, np.sqrt(fixed.MISE_T / (steps + 1)), rtol=1e-15)


def _hand_table():
    rows = []
    for design, lost in (("a", [False, True, False]), ("b", [True, True, True])):
        for run, gone in enumerate(lost):
            rows.append({"design": design, "mass_factor": 1.0, "inertia_factor": 1.0,
                         "delay_probability": 0.05, "point": 0, "run": run, "diverged": gone,
                         "divergence_step": 5 if gone else -1,
                         "MISE_T": math.nan if gone else 4.0 * (run + 1),
                         "MISE_O": 1.0, "tracking_rms": math.nan if gone else float(run + 1)})
    return pd.DataFrame(rows)


def test_map_counts_losses_and_takes_the_median_of_the_flown_runs():
    summary = rb.robustness_map(_hand_table())
    a = summary[summary.design == "a"].iloc[0]
    b = summary[summary.design == "b"].iloc[0]
    assert (a.runs, a.lost, a.loss_rate, a.median_tracking_rms) == (3, 1, pytest.approx(1 / 3), 2.0)
    assert (b.lost, b.loss_rate) == (3, 1.0) and math.isnan(b.median_tracking_rms)
    fly = rb.stops_flying(summary).set_index("design")
    assert fly.loc["a", "points_without_loss"] == 0 and fly.loc["a", "inertia_without_loss"] == "-"
    with pytest.raises(ValueError, match="value: must be"):
        rb.robustness_pivots(summary, "MISE_T")


def test_stored_table_loads_is_current_and_refuses_overwrite(tmp_path):
    table, manifest = rb.load_robustness_table(ROOT / rb.ROBUSTNESS_TABLE)
    assert len(table) == 2 * 50 * 100 and rb.stored_robustness_is_current(manifest, GAINS)
    target = tmp_path / "map.csv"
    target.write_text("kept\n")
    with pytest.raises(ValueError, match="force: .* exists"):
        rb.regenerate_robustness(target, GAINS)
    assert rb.main(["--out", str(target), "--gains-dir", str(GAINS)]) == 2
    assert target.read_text() == "kept\n"
