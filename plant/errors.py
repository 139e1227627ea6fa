"""The one exception type for user mistakes (bad parameters, impossible operating points).

Anything raised as :class:`UserInputError` reaches the user as a one-line message, never a traceback.
"""


class UserInputError(ValueError):
    """A value supplied by the user is invalid; the message names the value and what was expected."""


class NoSteadyState(UserInputError):
    """A loading with no steady state on the solution branch from the nominal point: ``loading`` (asked for),
    ``last_solved`` (the last loading on the way there that has one; the nominal point when even the first step
    failed) and ``first_failed`` (the next one on the way, which has none), each a :class:`plant.params.Loading`."""

    def __init__(self, message: str, loading, last_solved, first_failed):
        super().__init__(message)
        self.loading, self.last_solved, self.first_failed = loading, last_solved, first_failed
