"""Opt-in workarounds for FMUs with known defects (each module names the tool and version it is for)."""
