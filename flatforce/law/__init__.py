r"""The law layer: the flat tracking controller of Theorem 2 and what it tracks.

The law (2.12) as two linear solves (:mod:`.controller`), the protocol the simulator sees a
controller through and the law's output (:mod:`.protocol`), the gains Λ0, Λ1 (:mod:`.gains`),
the reference ζ = (ψ_ref, λ̂_ref) (:mod:`.reference`) built from signals with exact
derivatives (:mod:`.signals`), and the optional force-feedback outer loop (:mod:`.feedback`).

May import: the model and the foundation.
"""
