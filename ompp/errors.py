"""The one exception type for bad input: the CLI prints its message on one line."""


class OmppInputError(ValueError):
    """Raised when a public input is not what was expected; the message names both."""
