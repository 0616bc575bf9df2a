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

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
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

#: where each public name lives: imported on first use (PEP 562), so that ``model.parameters`` alone
#: (what the clock alignment's process needs for the battery's inclination) does not import scipy.signal
#: with ``model.ambient`` (1.8 s on a slow VM)
_HOME = {
    "AmbientResponse": "ambient", "simulate_ambient": "ambient",
    "Location": "modal", "ModelModes": "modal", "compute_modes": "modal", "format_modes_table": "modal",
    "ModelParameters": "parameters", "Scales": "parameters", "load_parameters": "parameters",
    "DOF_GROUPS": "system", "DofLayout": "system", "RollerBatteryModel": "system",
    "TransitResult": "transit", "paper_comparison": "transit", "pendulum_period": "transit",
    "simulate_transits": "transit",
    "PARAMETERS": "updating", "UpdateParameter": "updating", "UpdateResult": "updating",
    "apply_factors": "updating", "default_candidates": "updating", "fit_parameters": "updating",
    "update_parameters": "updating",
}


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'model' has no attribute {name!r}")
    value = getattr(import_module(f"model.{home}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOME))


# a literal list, for the linters and type checkers (the names :data:`_HOME` imports on first use)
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
