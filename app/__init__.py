"""The EBD editor: command line, renderer and Qt editor."""

__version__ = "0.1.0"
