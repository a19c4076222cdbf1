"""Metrics for platoon simulations: ride comfort, spectra, platoon performance.

- :mod:`.comfort` -- ISO 2631-1:1997 weightings (Wk, Wd), weighted RMS, comfort categories;
  Sperling's ride index.
- :mod:`.spectra` -- Welch PSD, mean square amplitude spectrum, spectral peaks.
- :mod:`.platoon` -- spacing error, string stability (Feng et al. 2019), jerk, energy, gap,
  time to collision, time headway, steady-speed mask.

All functions are numpy-only and take signals sampled at a fixed rate, time along the last
axis.
"""

from .comfort import (
    comfort_category_iso2631,
    iso2631_weighted_rms,
    iso2631_weighting_response,
    sperling_index,
    sperling_weighting,
)
from .platoon import (
    head_to_tail_ratio,
    jerk_stats,
    min_gap_m,
    spacing_error_stats,
    steady_speed_mask,
    string_stability_ratios,
    time_headway_s,
    time_to_collision_s,
    traction_and_regenerated_energy,
)
from .spectra import mean_square_amplitude_spectrum, psd_peaks, psd_welch

__all__ = [
    "comfort_category_iso2631",
    "head_to_tail_ratio",
    "iso2631_weighted_rms",
    "iso2631_weighting_response",
    "jerk_stats",
    "mean_square_amplitude_spectrum",
    "min_gap_m",
    "psd_peaks",
    "psd_welch",
    "spacing_error_stats",
    "sperling_index",
    "sperling_weighting",
    "steady_speed_mask",
    "string_stability_ratios",
    "time_headway_s",
    "time_to_collision_s",
    "traction_and_regenerated_energy",
]
