"""Machining: the physics of the cut and the measurement of the machined surface.

Holds ``forces`` (the specific-energy cutting force model with the size effect, the tool
nose), ``surface`` (the workpiece surface on a grid, cut by the nose; the programmed surface),
``metrology`` (roughness, roundness, diameter error), ``sources`` (the switchable error
sources: spindle error motion, the tool post's compliance, the edge's minimum chip) and
``process`` (:class:`Cutting`, the servo
loop's process strategy that applies the forces in MuJoCo between chunks of steps, and the checks
of a program before it cuts). It sits beside the servo loop, above the machine: it may import
``microlathe_sim.errors``, mujoco and numpy (the machine and program it works on are passed
in), never the servo loop, the experiments or the outputs. A cut as an experiment is
``microlathe_sim.experiments.cutting``; its figures and report are in ``microlathe_sim.output``.
"""

from microlathe_sim.machining.forces import (
    CHUCK_CLEARANCE_UM,
    MAX_DEPTH_UM,
    CuttingModel,
    nose_profile,
)
from microlathe_sim.machining.metrology import SurfaceMetrics, surface_metrics
from microlathe_sim.machining.process import Cutting, check_program
from microlathe_sim.machining.sources import SOURCES, ErrorSources, SpindleErrorMotion, ToolEdge
from microlathe_sim.machining.surface import Surface, nominal_surface

__all__ = ["CHUCK_CLEARANCE_UM", "MAX_DEPTH_UM", "SOURCES", "Cutting", "CuttingModel",
           "ErrorSources", "SpindleErrorMotion", "Surface", "ToolEdge",
           "SurfaceMetrics", "check_program", "nominal_surface", "nose_profile",
           "surface_metrics"]
