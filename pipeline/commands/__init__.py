"""The `pipeline` commands, one module each (``pipeline.cli`` imports them by name).

A command module has ``register(subparsers)`` (its flags, with help and units) and
``run(args) -> exit code``, and ``BAD_INPUT`` where its bad-input exit code is not 2. Commands
wire the other rooms together and nothing imports them: what two commands share lives in the
room it belongs to (``pipeline.cliargs``, ``pipeline.sim.args``, ``pipeline.runtime.replay``).
"""

__all__: list[str] = []
