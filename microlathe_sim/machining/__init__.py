"""Machining: the physics of the cut and the measurement of the machined surface.

Holds ``forces`` (the specific-energy cutting force model with the size effect, the tool
nose), ``surface`` (the workpiece surface on a grid, cut by the nose; the programmed surface),
``metrology`` (roughness, roundness, diameter error), ``sources`` (the switchable error
sources: spindle error motion, the tool post's compliance, the edge's minimum chip),
``passes`` (each pass's depth along the tool's engagement and what a cut refuses, without
MuJoCo) and ``process`` (:class:`Cutting`, the servo loop's process strategy that applies the
forces in MuJoCo between chunks of steps, and the check of a program before it cuts). It sits
beside the servo loop, above the machine: it may import ``microlathe_sim.errors``, the nc
package's tools, mujoco and numpy (the machine and program it works on are passed in), never
the servo loop, the experiments or the outputs. A cut as an experiment is
``microlathe_sim.experiments.cutting``; its figures and report are in ``microlathe_sim.output``.

The names below load on first use, so that ``microlathe check`` reads the passes without
MuJoCo.
"""

from microlathe_sim.lazy import lazy_exports

_EXPORTS = {
    "CHUCK_CLEARANCE_UM": "microlathe_sim.machining.forces",
    "MAX_DEPTH_UM": "microlathe_sim.machining.forces",
    "CuttingModel": "microlathe_sim.machining.forces",
    "nose_profile": "microlathe_sim.machining.forces",
    "SurfaceMetrics": "microlathe_sim.machining.metrology",
    "surface_metrics": "microlathe_sim.machining.metrology",
    "DEFAULT_STOCK": "microlathe_sim.machining.passes",
    "StockGeometry": "microlathe_sim.machining.passes",
    "passes": "microlathe_sim.machining.passes",
    "Cutting": "microlathe_sim.machining.process",
    "check_program": "microlathe_sim.machining.process",
    "SOURCES": "microlathe_sim.machining.sources",
    "ErrorSources": "microlathe_sim.machining.sources",
    "SpindleErrorMotion": "microlathe_sim.machining.sources",
    "ToolEdge": "microlathe_sim.machining.sources",
    "Surface": "microlathe_sim.machining.surface",
    "nominal_surface": "microlathe_sim.machining.surface",
}

__all__ = sorted(_EXPORTS)

__getattr__ = lazy_exports(globals(), _EXPORTS)
