"""What Section V shows, as numbers and figures: scorecard, ablation, the scenario tables,
figures, sweeps and the ``qsec reproduce`` pipeline.

Layers (import-linter contract "report layers"), top first: ``channel_certificates`` >
``robustness`` | ``channels`` | ``brackets`` | ``loss_rates`` > ``reproduce`` > ``actuators`` >
``section5`` (the face of ``flight`` and ``montecarlo``) | ``ablation`` > ``montecarlo`` >
``flight`` | ``figures`` (Figs. 3-10, the face of ``metric_figures``) | ``scorecard`` | ``sweeps``
> ``metric_figures`` (Figs. 11-13, sweep maps) > ``_plotting``.
"""
