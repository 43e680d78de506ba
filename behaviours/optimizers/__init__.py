"""The optimizers beyond the paper's fixed-step gradient descent.

One module per method, each a set of pure functions tested in isolation;
the ``Update`` leaf (:mod:`proprio.behaviours.update`) dispatches to them and the
builder (:mod:`proprio.behaviours.builder`) assembles their per-update subtrees from
the same leaves (perturb, measure, update, check convergence):

- :mod:`~proprio.behaviours.optimizers.broyden`: Broyden rank-1 Jacobian updates
  between probe refreshes (``levenberg_marquardt`` with ``jacobian_refresh``).
- :mod:`~proprio.behaviours.optimizers.trust_region`: a model-based trust-region
  method on the residual (``trust_region``), DFO-LS's ideas in tick-sized pieces.
- :mod:`~proprio.behaviours.optimizers.spsa`: simultaneous-perturbation gradients
  (``spsa``): two probe searches per update whatever the number of joints.
- :mod:`~proprio.behaviours.optimizers.noise`: noise estimate, repeated measurements
  and the perturbation size chosen against the noise (``noise:``).
- :mod:`~proprio.behaviours.optimizers.state`: what they remember between updates.
- :mod:`~proprio.behaviours.optimizers.leaves`: the leaves they add
  (NeedJacobian, EstimateNoise, AveragingMeasure).
"""

from proprio.behaviours.optimizers.broyden import broyden_update, needs_jacobian
from proprio.behaviours.optimizers.noise import (
    AveragingSensor,
    average_measurements,
    perturbation_for,
    repeats_for,
    residual_noise,
)
from proprio.behaviours.optimizers.spsa import spsa_directions, spsa_gains, spsa_gradient
from proprio.behaviours.optimizers.state import KEY_OPTIMIZER, ModelPoint, OptimizerState
from proprio.behaviours.optimizers.trust_region import (
    box_step,
    fit_linear_model,
    predicted_decrease,
    step_bounds,
    update_radius,
)

__all__ = [
    "KEY_OPTIMIZER",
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
