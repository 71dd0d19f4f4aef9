"""Per-insect constants an env builds once from its species: each a float64 tensor on the env's
device with the insect index first, sub-environment i taking species species_index[i]."""

from __future__ import annotations

import numpy as np
import torch


def per_insect(values, species_index: np.ndarray, device) -> torch.Tensor:
    """(N,) float64: values[species_index[i]] for one value per species."""
    idx = torch.as_tensor(species_index, device=device)
    return torch.tensor(values, device=device, dtype=torch.float64)[idx]


def species_statistics(species, species_index: np.ndarray, device) -> dict:
    """The measured statistics of Eqs 14-15 per insect, (N,) each: amplitude mean and SD (deg),
    frequency mean and SD (Hz), speed range (m/s) and acceleration range (m/s^2)."""
    def column(key, k=None):
        return per_insect([s.statistics[key] if k is None else s.statistics[key][k] for s in species],
                          species_index, device)

    return {"mu_A": column("amplitude_mean_deg"), "sd_A": column("amplitude_sd_deg"),
            "mu_f": column("frequency_mean_hz"), "sd_f": column("frequency_sd_hz"),
            "v_min": column("speed_range_m_s", 0), "v_max": column("speed_range_m_s", 1),
            "a_min": column("acceleration_range_m_s2", 0), "a_max": column("acceleration_range_m_s2", 1)}
