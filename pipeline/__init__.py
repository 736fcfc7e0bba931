"""The MWD survey pipeline: the runtime, the simulated tool and the `pipeline` command.

Subpackages: ``files`` (the files it reads and writes), ``reports`` (figures and text),
``sim`` (the simulated tool), ``runtime`` (sources through stages into sinks), ``commands``
(one module per command, imported by ``cli`` by name and by nothing else). Top-level modules
shared by them: ``messages`` (stderr lines), ``progress`` (the progress line of a long command
on a terminal), ``errors``, ``geomag`` (IGRF), ``cliargs`` (the common flags of cli.md). The
pipeline imports transports and estimators; neither imports it.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
