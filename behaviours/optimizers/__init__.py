"""The optimizers: one module per kind of update rule, behind one protocol.

Each kind (:mod:`~proprio.behaviours.optimizers.base`'s ``Optimizer``) says
which probes an update takes, proposes its step and judges its trials; the
builder (:mod:`proprio.behaviours.builder`) assembles each update's subtree
from the same leaves (perturb, measure, propose, move, judge, check
convergence), and :data:`OPTIMIZERS` names them by the ``kind`` of the task
file's ``optimizer:`` block (its settings: :mod:`proprio.tasks.optimizers`):

- :mod:`~proprio.behaviours.optimizers.gradient_descent`: the paper's fixed step.
- :mod:`~proprio.behaviours.optimizers.armijo`: with a backtracking line search.
- :mod:`~proprio.behaviours.optimizers.levenberg_marquardt`: damped Gauss-Newton
  on the residual vector; :mod:`~proprio.behaviours.optimizers.broyden` its rank-1
  Jacobian updates between probe refreshes (``jacobian_refresh``).
- :mod:`~proprio.behaviours.optimizers.trust_region`: a model-based trust-region
  method on the residual, DFO-LS's ideas in tick-sized pieces.
- :mod:`~proprio.behaviours.optimizers.spsa`: simultaneous-perturbation gradients:
  two probe searches per update whatever the number of joints.

Around them:

- :mod:`~proprio.behaviours.optimizers.base`: the protocol, and the state of one update.
- :mod:`~proprio.behaviours.optimizers.noise`: noise estimate, repeated measurements
  and the perturbation size chosen against the noise (``noise:``).
- :mod:`~proprio.behaviours.optimizers.state`: what they remember between updates.
- :mod:`~proprio.behaviours.optimizers.leaves`: the leaves they add
  (NeedProbes, EstimateNoise, AveragingMeasure); :mod:`proprio.behaviours.trial`
  the leaves of the step (propose, move, measure, judge).
- :mod:`~proprio.behaviours.optimizers.warm`: the models warm starts inherit.
"""

from proprio.behaviours.optimizers.armijo import Armijo
from proprio.behaviours.optimizers.base import Optimizer
from proprio.behaviours.optimizers.broyden import broyden_update, needs_jacobian
from proprio.behaviours.optimizers.gradient_descent import GradientDescent
from proprio.behaviours.optimizers.levenberg_marquardt import LevenbergMarquardt
from proprio.behaviours.optimizers.noise import (
    AveragingSensor,
    average_measurements,
    perturbation_for,
    repeats_for,
    residual_noise,
)
from proprio.behaviours.optimizers.spsa import Spsa, spsa_directions, spsa_gains, spsa_gradient
from proprio.behaviours.optimizers.state import KEY_OPTIMIZER, ModelPoint, OptimizerState
from proprio.behaviours.optimizers.trust_region import (
    TrustRegion,
    box_step,
    fit_linear_model,
    predicted_decrease,
    step_bounds,
    update_radius,
)
from proprio.tasks.plan import TransitionSpec

__all__ = [
    "KEY_OPTIMIZER",
    "OPTIMIZERS",
    "Optimizer",
    "optimizer_for",
    "AveragingSensor",
    "ModelPoint",
    "OptimizerState",
    "average_measurements",
    "box_step",
    "broyden_update",
    "fit_linear_model",
    "needs_jacobian",
    "perturbation_for",
    "predicted_decrease",
    "repeats_for",
    "residual_noise",
    "spsa_directions",
    "spsa_gains",
    "spsa_gradient",
    "step_bounds",
    "update_radius",
]


#: kind -> its optimizer, as a task file's ``optimizer: {kind: ...}`` names it.
OPTIMIZERS: dict[str, Optimizer] = {
    o.kind: o for o in (GradientDescent(), Armijo(), LevenbergMarquardt(), TrustRegion(), Spsa())
}


def optimizer_for(spec: TransitionSpec) -> Optimizer:
    """The optimizer of a transition (by ``spec.optimizer.kind``)."""
    try:
        return OPTIMIZERS[spec.optimizer.kind]
    except KeyError:
        raise KeyError(
            f"transition {spec.name!r}: no optimizer of kind {spec.optimizer.kind!r} "
            f"(known: {', '.join(OPTIMIZERS)})"
        ) from None
