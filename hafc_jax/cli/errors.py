"""The command line's one error: what the user asked for cannot be done (a leaf module, so
every command can raise it without importing the entry point back)."""


class UserError(Exception):
    """A problem with what the user asked for; printed as one line, exit status 2."""
