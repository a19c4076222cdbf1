"""Vehicle dynamics: parameter sets, compiled kernels and their NumPy references."""

from .car_params import CarParams
from .car_platoon import CarPlatoonDynamics, StepRecords, road_table
from .slip_control import SlipControlParams
from .tyre import MagicFormulaParams

__all__ = ["CarParams", "CarPlatoonDynamics", "StepRecords", "road_table", "MagicFormulaParams", "SlipControlParams"]
