"""The sweep layer's error: a spec (or its use) that cannot be run, said in one line."""


class SpecError(ValueError):
    """A sweep spec that cannot be used; the message is one line."""
