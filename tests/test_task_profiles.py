"""Named profiles and the warm block of a task file.

A profile holds the tuning, a transition names it: its settings are, per
field, built-ins < included files' defaults < this file's defaults < the
profile chain < the transition's own fields.  One ``warm:`` block says
where a warm-started transition begins and how.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from fakes import resolve_text

from proprio.tasks import TaskError, json_schema
from proprio.tasks.plan import Plan, TransitionSpec

INCLUDED = """\
name: child
defaults:
  perturbation_rad: 0.004
  max_step_rad: 0.04
  convergence: {cost_threshold: 0.3, min_improvement: 0.003, max_updates: 5}
profiles:
  child_only: {max_step_rad: 0.011}
  shared: {max_step_rad: 0.012}
sequence:
  - transition:
      name: child_step
      base: right
      joints: [LHipRoll]
      profile: shared
      cop: null
      feet: {left: [0, 0.113, 0], right: [0, 0, 0]}
"""

TASK = """\
name: profiles
defaults:
  perturbation_rad: 0.005
  convergence: {cost_threshold: 0.2, max_updates: 6}
profiles:
  base:
    perturbation_rad: 0.006
    max_step_rad: 0.02
    convergence: {max_updates: 7}
  slide:
    extends: base
    max_step_rad: 0.025
    convergence: {min_improvement: 0.002}
  shared: {max_step_rad: 0.013}
sequence:
  - include: {task: child.yaml}
  - transition:
      name: plain
      base: right
      joints: [LHipRoll]
      cop: null
      feet: {left: [0, 0.113, 0], right: [0, 0, 0]}
  - transition:
      name: profiled
      base: right
      joints: [LHipRoll]
      profile: slide
      cop: null
      feet: {left: [0, 0.113, 0], right: [0, 0, 0]}
  - transition:
      name: own
      base: right
      joints: [LHipRoll]
      profile: slide
      max_step_rad: 0.03
      convergence: {max_updates: 9}
      cop: null
      feet: {left: [0, 0.113, 0], right: [0, 0, 0]}
  - transition:
      name: included_profile
      base: right
      joints: [LHipRoll]
      profile: child_only
      cop: null
      feet: {left: [0, 0.113, 0], right: [0, 0, 0]}
  - mirror: {of: profiled, name: mirrored}
  - mirror: {of: profiled, name: mirrored_own, profile: base}
"""


def _plan(tmp_path: Path, task: str = TASK) -> dict[str, TransitionSpec]:
    (tmp_path / "child.yaml").write_text(INCLUDED)
    plan: Plan = resolve_text(tmp_path, task)
    return {t.name: t for t in plan.transitions}


def test_settings_inherit_builtins_includes_defaults_profiles_then_own_fields(
    tmp_path: Path,
) -> None:
    t = _plan(tmp_path)
    # no profile: this file's defaults over the included file's, over the built-ins
    assert t["plain"].perturbation_rad == 0.005  # this file's defaults
    assert t["plain"].max_step_rad == 0.04  # the included file's defaults
    c = t["plain"].convergence
    assert (c.cost_threshold, c.min_improvement, c.max_updates) == (0.2, 0.003, 6)
    # a profile over the defaults, its base profile under it, field by field
    p = t["profiled"]
    assert (p.perturbation_rad, p.max_step_rad) == (0.006, 0.025)
    c = p.convergence
    assert (c.cost_threshold, c.min_improvement, c.max_updates) == (0.2, 0.002, 7)
    # the transition's own fields over its profile
    o = t["own"]
    assert (o.perturbation_rad, o.max_step_rad, o.convergence.max_updates) == (0.006, 0.03, 9)
    assert o.convergence.min_improvement == 0.002


def test_profiles_of_included_files_merge_under_the_includer(tmp_path: Path) -> None:
    t = _plan(tmp_path)
    assert t["included_profile"].max_step_rad == 0.011  # only the included file has it
    assert t["child_step"].max_step_rad == 0.013  # the includer's 'shared' wins


def test_a_mirror_keeps_the_original_settings_under_its_own_profile(tmp_path: Path) -> None:
    t = _plan(tmp_path)
    assert (t["mirrored"].max_step_rad, t["mirrored"].convergence.max_updates) == (0.025, 7)
    own = t["mirrored_own"]  # profile 'base' over the original's settings
    assert (own.max_step_rad, own.convergence.min_improvement) == (0.02, 0.002)


def test_a_profile_sets_the_steering_terms_too(tmp_path: Path) -> None:
    task = TASK.replace(
        "  shared: {max_step_rad: 0.013}\n",
        "  shared: {max_step_rad: 0.013}\n"
        "  upright: {torso: [0.0, 0.1], weights: {torso: [100.0, 10.0]}}\n",
    ).replace("      name: plain\n", "      name: plain\n      profile: upright\n")
    torso = _plan(tmp_path, task)["plain"].objective.term("torso")
    assert torso.target_rad == (0.0, 0.1) and torso.weight == (100.0, 10.0)


def test_an_unused_profile_is_checked_too(tmp_path: Path) -> None:
    task = TASK.replace("  shared: {max_step_rad: 0.013}\n", "  loop: {extends: loop}\n")
    with pytest.raises(TaskError, match=r"profiles\.loop\.extends: .*cycle: loop -> loop"):
        _plan(tmp_path, task)


WARM = """\
name: warm
sequence:
  - repeat:
      times: 2
      warm: {pick: latest}
      sequence:
        - transition: {name: go, base: left, joints: [LHipPitch], cop: [0, 0]}
        - mirror: {of: go, name: og}
  - transition:
      name: close
      base: left
      joints: [LHipPitch]
      cop: [0, 0]
      warm: {from: go, pick: latest, replay: final}
  - transition:
      name: named
      base: left
      joints: [LHipPitch]
      cop: [0, 0]
      warm: {from: go}
  - transition: {name: cold, base: left, joints: [LHipPitch], cop: [0, 0]}
"""


def test_the_warm_block_names_the_source_the_pick_and_the_replay(tmp_path: Path) -> None:
    t = {x.name: x for x in resolve_text(tmp_path, WARM).transitions}
    assert (t["close"].start_from, t["close"].mirror, t["close"].warm_start) == (
        "og@2",
        True,
        "final",
    )
    assert (t["named"].start_from, t["named"].mirror, t["named"].warm_start) == (
        "go",
        False,
        "trajectory",
    )
    assert t["cold"].start_from is None
    # the repeat's pick: iteration 2 starts from the latest of go or its mirror
    assert (t["go@2"].start_from, t["go@2"].mirror) == ("og", True)


def test_the_replay_is_a_setting_that_defaults_and_profiles_carry(tmp_path: Path) -> None:
    task = WARM.replace("name: warm\n", "name: warm\ndefaults:\n  warm: {replay: model}\n").replace(
        "warm: {from: go}", "warm: {from: go, replay: trajectory}"
    )
    t = {x.name: x for x in resolve_text(tmp_path, task).transitions}
    assert t["og"].warm_start == "model"  # a mirror takes the defaults'
    assert t["named"].warm_start == "trajectory"  # its own
    assert t["close"].warm_start == "final"


@pytest.mark.parametrize(
    ("edit", "where", "problem"),
    [
        (
            ("warm: {from: go}", "warm: {from: gone}"),
            "transition.warm.from",
            "warm.from names no earlier transition",
        ),
        (
            ("name: warm\n", "name: warm\ndefaults:\n  warm: {from: go}\n"),
            "defaults.warm.from",
            "unknown key 'from'",
        ),
        (
            ("warm: {pick: latest}", "warm: {pick: latest, from: go}"),
            "repeat.warm.from",
            "unknown key 'from'",
        ),
        (
            ("warm: {from: go, pick: latest, replay: final}", "warm: {from: go, pik: latest}"),
            "transition.warm.pik",
            "did you mean 'pick'?",
        ),
    ],
)
def test_a_bad_warm_block_names_its_path(
    tmp_path: Path, edit: tuple[str, str], where: str, problem: str
) -> None:
    with pytest.raises(TaskError) as err:
        resolve_text(tmp_path, WARM.replace(*edit))
    assert where in str(err.value) and problem in str(err.value)


def test_the_schema_describes_profiles_and_the_warm_block() -> None:
    schema = json_schema()
    assert "profile" in schema["properties"]["profiles"]["description"]
    defs = schema["$defs"]
    warm = defs["TransitionWarm"]["properties"]
    assert set(warm) == {"from", "pick", "replay"}
    assert all(v.get("description") for v in warm.values())
    assert "extends" in defs["Profile"]["properties"]
    assert "profile" in defs["TransitionItem"]["properties"]
    assert "profile" in defs["MirrorItem"]["properties"]
    assert set(defs["RepeatWarm"]["properties"]) == {"pick"}
    for old in ("start_from", "warm_from", "warm_start"):
        assert old not in json_schema_text(schema)


def json_schema_text(schema: dict) -> str:
    """Every property name of the schema, space-separated (to look for keys)."""
    names: list[str] = []
    for d in [schema, *schema["$defs"].values()]:
        names += list(d.get("properties", {}))
    return " ".join(names)
