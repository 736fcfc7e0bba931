"""The MWD survey pipeline runtime and its `pipeline` command."""

__version__ = "0.1.0"
