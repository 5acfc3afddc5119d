r"""The application layer: the only one that knows YAML and files.

The config schema and its validation (:mod:`.config`), the job that assembles one config's
objects down the layers (:mod:`.job`), results files (:mod:`.results`), the ``flatforce``
command (:mod:`.cli`) and sweeps of many runs (:mod:`.sweep`).

May import: every layer.
"""
