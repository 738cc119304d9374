"""Automatic model choices, each returning its reason for the report."""

from engine.auto.noise import estimate_noise_mad
from engine.auto.weight import DiscrepancyChoice, discrepancy_weight

__all__ = ["DiscrepancyChoice", "discrepancy_weight", "estimate_noise_mad"]
