r"""The planning layer: the flat parametrization and the analyses built on it.

Every state and input from (ψ(t), λ̂(t)) (:mod:`.parametrization`: the law at zero error), the
force distribution that picks λ̂ within the contacts and effort limits (:mod:`.distribution`),
the actuator-placement adviser (:mod:`.actuators`) and the python-control ``FlatSystem``
(:mod:`.flatsys`).

May import: the law, the model and the foundation.
"""
