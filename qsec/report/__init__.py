"""What Section V shows, as numbers and figures: scorecard, ablation, the scenario tables,
figures, sweeps and the ``qsec reproduce`` pipeline."""
