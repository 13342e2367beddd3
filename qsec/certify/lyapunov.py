"""Mean-square stability of the lifted loop: now :mod:`qsec.ts.lyapunov` (generic), re-exported."""

from qsec.ts.lyapunov import SecondMomentOperator, stochastic_lyapunov  # noqa: F401

__all__ = ["SecondMomentOperator", "stochastic_lyapunov"]
