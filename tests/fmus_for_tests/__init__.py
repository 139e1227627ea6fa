"""Tiny FMUs and helpers for the co-simulation master's own tests (not part of the study)."""
