"""Figures (PNG via matplotlib Agg; matplotlib is imported inside the functions)."""
