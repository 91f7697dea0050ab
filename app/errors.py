"""Errors whose message is meant for the user, one line, no traceback."""


class UserError(Exception):
    """A problem with the user's input; the message names it."""
