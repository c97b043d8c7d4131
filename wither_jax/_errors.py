"""The one exception type a user of the CLI ever sees (as a one-line message)."""


class WitherInputError(ValueError):
    """Bad input: a file, a parameter or an option that the simulator cannot use.

    The CLI turns it into a one-line ``error: ...`` message and exit status 2.
    """
