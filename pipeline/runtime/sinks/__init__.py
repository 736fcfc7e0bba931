"""The runtime's sinks, one module each: where a run's results go.

``base`` holds the interface (``Sink``: ``open``, ``write`` each batch, ``tick``, ``close``) and
the raw tap the MCAP recorder implements. The front door of the runtime
(:mod:`pipeline.runtime`) names what other rooms may use.
"""

__all__: list[str] = []
