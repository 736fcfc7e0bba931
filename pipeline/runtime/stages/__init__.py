"""The runtime's stages, one module each; the chains that compose them are in ``chains``.

``base`` holds the interface (``Stage``: ``process`` each batch, ``finish`` at the end of input)
and the helpers to insert a stage in a chain. The front door of the runtime
(:mod:`pipeline.runtime`) names what other rooms may use.
"""

__all__: list[str] = []
