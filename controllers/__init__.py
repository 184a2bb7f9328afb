"""Servo controllers of the micro-lathe: pure numerical code (numpy and scipy, no MuJoCo, no I/O).

Every controller has ``reset()`` and ``update(reference_um, measured_um) -> command`` and exposes
its discrete transfer function in z^-1 for analysis (``tf()`` returns ``(num, den)``).
"""

from controllers.openloop import OpenLoop, Playback

__all__ = ["OpenLoop", "Playback"]
