r"""The view layer: meshcat scenes and HTML animations (:mod:`.viz`), matplotlib figures
(:mod:`.plotting`).  They draw objects (systems, results, plans); they never parse a config or
read a results file.

May import: the simulator's results, the planning, law and model layers, the foundation.
"""
