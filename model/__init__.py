"""The paper's parametric Lagrangian model of the roller battery (no sensors, no files).

Public API
----------
- :class:`model.parameters.ModelParameters`, :class:`model.parameters.Scales`,
  :func:`model.parameters.load_parameters`: the nondimensional parameter set.
- :class:`model.system.RollerBatteryModel`: DOFs, linear M, K, C.
- :func:`model.modal.compute_modes` -> :class:`model.modal.ModelModes`
  (``to_modeset(locations, time_scale_s)``); :class:`model.modal.Location`:
  where a sensor sits on the model.
- :func:`model.transit.simulate_transits` -> :class:`model.transit.TransitResult`.
- :func:`model.ambient.simulate_ambient`: response to broadband forcing.
- :func:`model.updating.update_parameters` -> :class:`model.updating.UpdateResult`:
  updating against identified modes, parameters chosen by leave-one-mode-out error.
"""

from model.ambient import AmbientResponse, simulate_ambient
from model.modal import Location, ModelModes, compute_modes, format_modes_table
from model.parameters import ModelParameters, Scales, load_parameters
from model.system import DOF_GROUPS, DofLayout, RollerBatteryModel
from model.transit import TransitResult, paper_comparison, pendulum_period, simulate_transits
from model.updating import (
                            PARAMETERS,
                            UpdateParameter,
                            UpdateResult,
                            apply_factors,
                            default_candidates,
                            fit_parameters,
                            update_parameters,
)

__all__ = [
    "ModelParameters",
    "Scales",
    "load_parameters",
    "RollerBatteryModel",
    "DofLayout",
    "DOF_GROUPS",
    "Location",
    "ModelModes",
    "compute_modes",
    "format_modes_table",
    "simulate_transits",
    "TransitResult",
    "paper_comparison",
    "pendulum_period",
    "simulate_ambient",
    "AmbientResponse",
    "update_parameters",
    "fit_parameters",
    "UpdateResult",
    "UpdateParameter",
    "PARAMETERS",
    "default_candidates",
    "apply_factors",
]
