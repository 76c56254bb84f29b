"""The one exception type for bad input: the CLI prints its message on one line."""


class OmppInputError(ValueError):
    """Raised when a public input is not what was expected; the message names both."""


class FitError(RuntimeError):
    """The optimisation cannot go on (e.g. the loss stays non-finite)."""


class FitInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during a fit, after its state was saved (or could not be)."""
