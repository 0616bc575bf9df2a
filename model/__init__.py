"""The paper's parametric Lagrangian model of the roller battery (no sensors, no files).

Public API
----------
- :class:`model.parameters.ModelParameters`, :class:`model.parameters.Scales`,
  :func:`model.parameters.load_parameters`: the nondimensional parameter set.
- :class:`model.system.RollerBatteryModel`: DOFs, linear M, K, C.
- :func:`model.modal.compute_modes` -> :class:`model.modal.ModelModes`
  (``to_modeset(locations, time_scale_s)``).
- :func:`model.transit.simulate_transits` -> :class:`model.transit.TransitResult`.
- :func:`model.ambient.simulate_ambient`: response to broadband forcing.
"""

from model.ambient import AmbientResponse, simulate_ambient
from model.modal import ModelModes, compute_modes, format_modes_table
from model.parameters import ModelParameters, Scales, load_parameters
from model.system import DOF_GROUPS, DofLayout, RollerBatteryModel
from model.transit import TransitResult, paper_comparison, pendulum_period, simulate_transits

__all__ = [
    "ModelParameters",
    "Scales",
    "load_parameters",
    "RollerBatteryModel",
    "DofLayout",
    "DOF_GROUPS",
    "ModelModes",
    "compute_modes",
    "format_modes_table",
    "simulate_transits",
    "TransitResult",
    "paper_comparison",
    "pendulum_period",
    "simulate_ambient",
    "AmbientResponse",
]
