"""Errors of the μ toolchain. All derive from :class:`SynthesisError` so a caller can catch one type."""


class SynthesisError(RuntimeError):
    """A synthesis, analysis or reduction step could not produce a verified result."""


class RankDeficientError(SynthesisError, ValueError):
    """The H∞ problem violates a rank assumption (D12, D21, the jω-axis conditions, stabilisability)."""


class GuardTimeout(SynthesisError):
    """A guarded library call did not return within its time limit."""


class NumericalFailure(SynthesisError):
    """A library routine reported failure (or its process died)."""
