"""The load-share term: a transition may ask what share of the GRF a shoe carries.

In double support many force splits give the same CoP; the share is what
"put the weight on the right foot" means, and the shoes measure it directly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fakes import make_measurement

from proprio.behaviours.cost import CostUndefinedError, evaluate
from proprio.drivers.nao_joints import NAO_JOINT_LIMITS
from proprio.sensing.rig import default_rig
from proprio.tasks.loader import TaskError, load_task, resolve
from proprio.tasks.plan import Objective
from proprio.tasks.terms import LoadSpec


def _objective(*specs: object) -> Objective:
    """The left shoe's load-share term alone (or ``specs``)."""
    return Objective.of("right", *(specs or (LoadSpec(targets={"left": 0.1}, weight=100.0),)))


def test_load_share_error_enters_the_cost_weighted() -> None:
    m = make_measurement(grf_side_n={"left": 15.0, "right": 35.0})  # left share 0.3
    b = evaluate(m, _objective())
    assert b.residual.shape == (1,)
    assert b.residual[0] == pytest.approx(np.sqrt(100.0) * (0.3 - 0.1))
    assert b.cost == pytest.approx(0.5 * 100.0 * 0.2**2)


@pytest.mark.parametrize(("left_n", "error"), [(15.0, 0.0), (20.0, 0.0), (25.0, 0.1)])
def test_a_ceiling_costs_only_a_share_above_it(left_n: float, error: float) -> None:
    """``at_most``: a shoe lighter than its target meets it; a heavier one is off by the excess."""
    m = make_measurement(grf_side_n={"left": left_n, "right": 50.0 - left_n})
    b = evaluate(m, _objective(LoadSpec(targets={"left": 0.4}, weight=100.0, at_most=True)))
    assert b.load_errors == {"left": pytest.approx(error)}
    assert b.residual[0] == pytest.approx(10.0 * error)


def test_no_load_target_means_no_term() -> None:
    m = make_measurement(grf_side_n={"left": 15.0, "right": 35.0})
    assert evaluate(m, Objective("right")).residual.shape == (0,)


def test_load_term_without_load_is_undefined_not_zero() -> None:
    m = make_measurement(grf_side_n={"left": 0.0, "right": 0.0})
    with pytest.raises(CostUndefinedError, match="no load"):
        evaluate(m, _objective())


TASK = """\
name: unload
parameters: {{W: 0.113}}
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
defaults:
  weights: {{load: 250.0}}
sequence:
  - transition:
      name: unload_left
      base: right
      joints: roll
      cop: null
      feet: {{left: [0, W, 0], right: [0, 0, 0]}}
      load: {{left: {share}{extra}}}
  - mirror: {{of: unload_left, name: unload_right}}
"""


def _plan(tmp_path: Path, share: str, extra: str = "") -> object:
    path = tmp_path / "unload.yaml"
    path.write_text(TASK.format(share=share, extra=extra))
    return resolve(load_task(path), joint_names=tuple(NAO_JOINT_LIMITS), rig=default_rig())


def test_task_file_load_targets_resolve_and_mirror(tmp_path: Path) -> None:
    first, mirrored = _plan(tmp_path, "0.05").transitions  # type: ignore[attr-defined]
    assert first.objective.term("load") == LoadSpec(targets={"left": 0.05}, weight=250.0)
    assert mirrored.objective.base_side == "left"
    assert mirrored.objective.term("load") == LoadSpec(targets={"right": 0.05}, weight=250.0)


def test_a_ceiling_resolves_and_mirrors(tmp_path: Path) -> None:
    first, mirrored = _plan(tmp_path, "0.3", ", at_most: true").transitions  # type: ignore[attr-defined]
    assert first.objective.term("load") == LoadSpec({"left": 0.3}, 250.0, at_most=True)
    assert mirrored.objective.term("load") == LoadSpec({"right": 0.3}, 250.0, at_most=True)


@pytest.mark.parametrize(
    ("share", "extra", "value"),
    [("0.3", ", at_most: maybe", "maybe"), ("null", ", at_most: true", "True")],
)
def test_a_bad_ceiling_is_refused_with_its_path(
    tmp_path: Path, share: str, extra: str, value: str
) -> None:
    """Not a boolean, or a ceiling with no share under it."""
    with pytest.raises(TaskError) as err:
        _plan(tmp_path, share, extra)
    msg = str(err.value)
    assert "unload.yaml" in msg and "at_most" in msg and value in msg


@pytest.mark.parametrize("share", ["1.5", "-0.1"])
def test_a_share_outside_zero_one_is_refused_with_its_path(tmp_path: Path, share: str) -> None:
    with pytest.raises(TaskError) as err:
        _plan(tmp_path, share)
    msg = str(err.value)
    assert "unload.yaml" in msg and "load.left" in msg and share in msg


def test_shoe_friction_is_a_documented_world_option() -> None:
    from proprio.contracts import DriverOptionError
    from proprio.drivers.sim.options import options_help, parse_options

    assert parse_options({"shoe_friction": "0.4"}).shoe_friction == 0.4
    assert "shoe_friction" in options_help()
    with pytest.raises(DriverOptionError, match="shoe_friction"):
        parse_options({"shoe_friction": "0"})
