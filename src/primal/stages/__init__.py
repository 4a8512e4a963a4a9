"""The library side of the DVC stages: each entry point in ``pipelines/`` composes its Hydra config
and calls one function here, which builds typed settings, calls the library and writes the outputs.

Every function takes the repository root (``root``) the entry point runs in: relative paths in the
config are resolved against it, so a copy of the repository runs as itself.
"""
