"""Logs written by the simulator itself, for the worked example and the recovery tests: an
excitation command sequence (fine moves, steps, saturated steps, reversals or not), run open
loop on a machine with chosen registry values, its encoder read with noise and quantised as the
real one is."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from microlathe_sim.fit.replay import Log, ReplayController, log_from_run

LEVELS = {"fine": (0.06, 0.09, 0.12), "steps": (0.35, 0.5, 0.8), "saturated": (1.3, 2.0)}
"""Command levels |u| of each regime at the model's x gain (1.32 um per unit: small moves of
0.08-0.16 um, large ones of 0.46-1.06 um, above the 0.4 um fine threshold; saturated above the
full move, |u| of about 1.27)."""


def excitation_commands(n: int, seed: int = 0, *, kinds: Sequence[str] = ("fine", "steps",
                                                                          "saturated"),
                        reversals: bool = True, hold: tuple[int, int] = (2, 6)) -> np.ndarray:
    """``n`` commands: runs of ``hold`` ticks at a level drawn from ``kinds``, the sign
    flipping at random (``reversals``) or always positive; a few idle ticks between runs."""
    rng = np.random.default_rng(seed)
    levels = np.concatenate([LEVELS[k] for k in kinds])
    u: list[float] = []
    while len(u) < n:
        sign = rng.choice((-1.0, 1.0)) if reversals else 1.0
        u += [sign * float(rng.choice(levels))] * int(rng.integers(*hold))
        u += [0.0] * int(rng.integers(0, 2))
    out = np.array(u[:n])
    out[-1] = 0.0
    return out


def simulate_log(values: Mapping[str, float], commands: Mapping[str, np.ndarray], *,
                 noise_um: float = 0.0, seed: int = 0, period_s: float = 0.005,
                 model: str | None = None) -> Log:
    """The log of ``commands`` (axis -> u per tick) on the machine with registry ``values``,
    the encoder quantised and with ``noise_um`` of noise (seed ``seed``)."""
    import dataclasses

    from microlathe_sim.servo import ServoLoop
    from microlathe_sim.settings import Settings

    settings = Settings.from_values(dict(values))
    machine = settings.load_machine(model)
    n = len(next(iter(commands.values())))
    cfg = dataclasses.replace(settings.run_config(machine, (n - 1) * period_s),
                              servo_period_s=period_s, encoder_noise_um=noise_um, seed=seed)
    result = ServoLoop(machine, cfg).run({a: ReplayController(u) for a, u in commands.items()})
    return log_from_run(result, axes=tuple(commands),
                        meta={"source": "simulated", "encoder_noise_um": noise_um,
                              "seed": seed, "truth": {k: v if isinstance(v, str) else float(v)
                                                for k, v in values.items()}})
