"""The one exception type for user mistakes (bad parameters, impossible operating points).

Anything raised as :class:`UserInputError` reaches the user as a one-line message, never a traceback.
"""


class UserInputError(ValueError):
    """A value supplied by the user is invalid; the message names the value and what was expected.

    Some carry facts as attributes: a loading without steady state (:func:`plant.operating_point`) has
    ``loading`` (asked for), ``last_solved`` (the last loading on the solution branch from the nominal point
    towards it that has one; the nominal point when even the first step failed) and ``first_failed`` (the next
    one on the way, which has none), each a :class:`plant.params.Loading`; elsewhere they are absent."""

