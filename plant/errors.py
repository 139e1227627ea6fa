"""The one exception type for user mistakes (bad parameters, impossible operating points).

Anything raised as :class:`UserInputError` reaches the user as a one-line message, never a traceback.
"""


class UserInputError(ValueError):
    """A value supplied by the user is invalid; the message names the value and what was expected."""
