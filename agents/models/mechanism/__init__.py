"""The mechanism HONU (:class:`MechanismHONU`): one model of torque-driven mechanisms.

A mechanism is ``M(q) q'' + r(q, q') = B x`` with ``x`` the inputs (or an actuator's
lagged torques). Two structures share everything but their terms:

- ``consistent`` (:mod:`.consistent`): a Lagrangian with ``M = Phi^T P Phi``, ``P``
  positive definite, a potential and non-negative friction; it cannot create energy.
  Its constraints (:mod:`.constraints`): the fixed gain, bounded least squares, the
  projection onto the consistent set.
- ``free`` (:mod:`.free`): every entry of the inverse dynamics a HONU, each joint's
  equation fitted on its own.

The parts, each written once for both:

- :mod:`.kernel`: the compiled accelerations, the step, its Jacobians, runs, filter pass;
- :mod:`.weak`: the equation error (the weak form, pointwise rows, the one-sample balance);
- :mod:`.observer`: the extended Kalman filter, the smoother, free runs from a head,
  k-step predictions, the stream state;
- :mod:`.training`: the fit (smoothers, least squares, width and noise choices);
- :mod:`.refine`: the output-error refinement on windows (L-M);
- :mod:`.screen`: one weak-form solve per fold for model selection;
- :mod:`.files`: the file format (and the former classes' files);
- :mod:`.model`: the class itself.
"""

from agents.core.archive import SAVED_MODELS
from agents.models.mechanism.model import LagrangianHONU, MechanismHONU

SAVED_MODELS["LagrangianHONU"] = MechanismHONU  # the former class's files load as this one

__all__ = ["LagrangianHONU", "MechanismHONU"]
