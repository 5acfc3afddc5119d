r"""The model layer: the robot and what restricts and drives it.

    M(q) q̈ + H(q, q̇) = Jφ(q)ᵀ λ + P τ̄,    φ(q) = 0.

The robot loaded into Pinocchio (:mod:`.robot`), the holonomic functions φ and ψ
(:mod:`.functions`, safe expressions in :mod:`.expressions`), their fused compiled evaluator
(:mod:`.evaluator`), the actuation P (:mod:`.actuation`), the constrained system and its
rank structure with the R̄/R̂ split (:mod:`.system`, :mod:`.structure`), the contacts that
annotate constraints (:mod:`.contacts`), the chart ξ = (φ, ψ) solved for q (:mod:`.chart`) and
the constrained forward dynamics, the plant's equations of motion (:mod:`.dynamics`).

May import: the foundation (``flatforce.errors``, ``margins``, ``linalg``, ``registry``,
``schema``, ``files``, ``kernels``).  Nothing above it: no law, plan, simulator, viewer or
application.
"""
