"""Vehicle dynamics: parameter sets, compiled kernels and their NumPy references."""

from ._cache_guard import refresh_kernel_cache

refresh_kernel_cache()

# the guard must run before any kernel module is imported (E402 ignored for this file in pyproject.toml)
from .car_params import CarParams
from .car_platoon import CarPlatoonDynamics, StepRecords, road_table
from .slip_control import SlipControlParams
from .tyre import MagicFormulaParams

__all__ = ["CarParams", "CarPlatoonDynamics", "StepRecords", "road_table", "MagicFormulaParams", "SlipControlParams"]
