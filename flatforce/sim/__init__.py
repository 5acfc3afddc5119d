r"""The simulation layer: a plant stepped in time under a controller.

The run (:mod:`.simulate`: assembly, the control samples, the stop reasons), the integrator
(:mod:`.integrator`: RK4 on the manifold), the recorder (:mod:`.recorder`), the stop policy
(:mod:`.stops`), the result (:mod:`.result`) and the plant's model errors and effects
(:mod:`.perturbation`).  The plant's equations of motion are the model's
(:mod:`flatforce.model.dynamics`).

May import: the model, the foundation, and of the law only its protocol
(:mod:`flatforce.law.protocol`): the simulator sees a controller through
:class:`~flatforce.law.protocol.Controller`, never its insides.
"""
