"""Hydra targets with a bug in them, for the tests of what the CLI does with genuine errors."""


class ModelWithABug:
    """A dynamics model whose constructor fails the way buggy code does (not a configuration error)."""

    def __init__(self, **kwargs):
        self.scale = 1 / 0
