"""Fitting registry parameters to encoder logs: ``microlathe fit LOG... --params NAME,...``.

The simulator replays a log's commands open loop (one per servo tick) on a machine built with
candidate registry values, and the values are fitted so that its slide positions reproduce the
logged encoder's. First an excitation report says what the logs drive (fine moves, steps,
saturated steps, reversals, speeds) and which requested parameters they can identify; the rest
are "not identified" and keep their start values. Then a staged fit (latency, the large moves'
gain and swing, the small moves' and reversals' friction, pre-sliding and hysteresis, a joint
refinement) with uncertainty that respects the encoder (its quantisation, autocorrelated
residuals: block bootstrap), and a validation on held-out logs.

Holds ``replay`` (the one import of the log reader, the replay controller and rollouts on the
process pool), ``excitation`` (the regimes, the latency's cross-correlation, what is identifiable),
``estimate`` (the stages on ``scipy.optimize.least_squares``, the uncertainty, the validation
metrics), ``workflow`` (files in, summary out), ``report`` (fitted.toml, FIT.md, fit.json,
fit.png) and ``synthetic`` (logs written by the simulator, for the worked example and tests).
It sits beside ``study``: it may import ``experiments`` (the process pool), ``settings``,
``servo``, ``machine``, ``parameters`` and ``errors``, never ``commands`` or the command line.
"""
