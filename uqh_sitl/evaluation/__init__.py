"""Judging a flight: metrics, the report folder and its plots, the independent judge of the
multi-leg missions."""
