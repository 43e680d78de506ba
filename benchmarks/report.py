"""Write ``docs/results.md`` and the README's headline rows from the benchmarks' JSON.

Every benchmark prints its result as JSON (``--json``).  Stored as
``benchmarks/results/NAME.json`` (each section below names the command that
writes its file), those files are the only source of the figures in
``docs/results.md`` and of the README's headline rows, the block between
``<!-- results:begin`` and ``<!-- results:end -->``.  Each table says the
machine (CPU model and cores), the package versions (numpy, scipy, mujoco,
opencv, py_trees), the commit, the command and the date, as the result
records them.  A result that is not stored yet is a row "not measured yet:
run COMMAND".

    python3 benchmarks/report.py            # write docs/results.md and the README's rows
    python3 benchmarks/report.py --check    # exit 1 if either is not what the results give

Standard library only: it reads JSON and writes Markdown.  Exit status: 0
written (or up to date), 1 ``--check`` found a stale file, 2 a result file
that cannot be read or is not the output of its command.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "BEGIN_MARKER",
    "END_MARKER",
    "SECTIONS",
    "ReportError",
    "Section",
    "headline_block",
    "load_results",
    "main",
    "render_results",
    "replace_block",
]

ROOT = Path(__file__).resolve().parents[1]
RESULTS_DIR = ROOT / "benchmarks" / "results"
RESULTS_MD = ROOT / "docs" / "results.md"
README = ROOT / "README.md"
#: The README's generated block lies between these (the begin line may carry a note).
BEGIN_MARKER = "<!-- results:begin"
END_MARKER = "<!-- results:end -->"
#: The packages a table names: (distribution name, label).
SHOWN_PACKAGES = (
    ("numpy", "numpy"),
    ("scipy", "scipy"),
    ("mujoco", "mujoco"),
    ("opencv-python-headless", "opencv"),
    ("py_trees", "py_trees"),
)
#: The paper's MFSC errors (Sec. V, Fig. 5c): the fit, then the initial guess.
PAPER_FIT = (0.09, 0.8)
PAPER_INITIAL = (3.5, 4.5)
#: A dash for a value the result does not have.
NONE = "—"

Result = Mapping[str, Any]


class ReportError(Exception):
    """A result file cannot be read, or is not what its command writes."""


@dataclass(frozen=True)
class Section:
    """One table of ``docs/results.md``, from ``benchmarks/results/<name>.json``."""

    name: str
    title: str
    command: str
    about: str
    table: Callable[[Result], list[str]]
    #: (label, cell) of the README's headline row, or None: not a headline.
    headline: tuple[str, Callable[[Result], str]] | None = None


# --- formatting ---------------------------------------------------------------


def _num(x: Any, spec: str = ".3g") -> str:
    return NONE if x is None else format(x, spec)


def _ms(seconds: Any) -> str:
    return NONE if seconds is None else f"{1e3 * float(seconds):.1f}"


def _pct(x: Any) -> str:
    return NONE if x is None else f"{100.0 * float(x):.1f} %"


def _count(n: int, word: str) -> str:
    """``1 seed``, ``2 seeds``, ``0 falls``."""
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def _median(values: Sequence[float]) -> float | None:
    return float(statistics.median(values)) if values else None


def _row(*cells: Any) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _head(*names: str, left: int = 1) -> list[str]:
    """A table's header and alignment lines: the first ``left`` columns left, the rest right."""
    return [
        _row(*names),
        "|" + "|".join("---" if i < left else "---:" for i in range(len(names))) + "|",
    ]


def anchor(title: str) -> str:
    """The fragment a Markdown renderer gives a ``## title`` heading."""
    text = re.sub(r"[^\w\- ]", "", title.lower())
    return text.strip().replace(" ", "-")


def provenance(result: Result, fallback_command: str) -> list[str]:
    """Where, when and how a result was measured, as the result records it."""
    m = result.get("machine") or {}
    other = result.get("system") or result.get("host") or {}
    packages = {**(other.get("packages") or {}), **(m.get("packages") or {})}
    cpu = m.get("cpu_model") or other.get("cpu_model") or "CPU not recorded"
    cores = m.get("cpus") or other.get("cores")
    machine = f"{cpu}, {cores} cores" if cores else cpu
    when = str(result.get("measured_at") or "")[:10] or "date not recorded"
    shown = ", ".join(
        f"{label} {packages.get(dist) or 'not recorded'}" for dist, label in SHOWN_PACKAGES
    )
    commit = m.get("commit") or "not recorded"
    command = result.get("command") or fallback_command
    return [
        f"Measured {when} on {machine}; {shown}; commit {commit}.",
        "",
        f"Command: `{command}`",
    ]


# --- the walks ----------------------------------------------------------------


def _goals(run: Result) -> tuple[int | None, int | None]:
    """(met, total) of a run: summary.json's count, else transitions within the 5 mm goals."""
    if run.get("goals_total") is not None:
        return run.get("goals_met"), run.get("goals_total")
    if "over_goal" in run and "transitions" in run:
        done = len(run["transitions"])
        return done - len(run["over_goal"]), run.get("planned_transitions", done)
    return None, None


def _outcome(run: Result) -> str:
    if run.get("fell"):
        where = (run.get("abort") or {}).get("transition") or run.get("stopped_in")
        return f"fell in {where}" if where else "fell"
    if run.get("completed"):
        return "completed"
    abort = run.get("abort") or {}
    return f"stopped: {abort.get('kind', 'unknown')}"


def _largest(run: Result) -> str:
    rows = [t for t in run.get("transitions", []) if t.get("searches") is not None]
    if not rows:
        return NONE
    t = max(rows, key=lambda t: t["searches"])
    return f"{t['name']} ({t['searches']})"


def _walk_totals(result: Result) -> tuple[int, int, int, float | None, list[int]]:
    """(goals met, goals total, falls, median searches, seeds) over a walk result's runs."""
    met = total = falls = 0
    searches = []
    for run in result["runs"]:
        m, t = _goals(run)
        met, total = met + (m or 0), total + (t or 0)
        falls += bool(run.get("fell"))
        searches.append(run["total_searches"])
    return met, total, falls, _median(searches), [r["seed"] for r in result["runs"]]


def walk_table(result: Result) -> list[str]:
    lines = _head("seed", "goals met", "distance (m)", "searches", "largest transition", "outcome")
    for run in result["runs"]:
        met, total = _goals(run)
        lines.append(
            _row(
                run["seed"],
                NONE if total is None else f"{met} of {total}",
                _num(run.get("distance_m"), ".3f"),
                run["total_searches"],
                _largest(run),
                _outcome(run),
            )
        )
    met, total, falls, median, seeds = _walk_totals(result)
    planned = result["runs"][0].get("planned_distance_m") if result["runs"] else None
    options = result.get("driver_options") or {}
    world = ", ".join(f"{k}={v}" for k, v in options.items()) or "the default world"
    lines += [
        "",
        f"Over {_count(len(seeds), 'seed')} ({world}): {met} of {total} goals met, "
        f"{_count(falls, 'fall')}, "
        f"median {_num(median, '.0f')} searches; planned distance {_num(planned, '.3f')} m.",
    ]
    return lines


def walk_headline(result: Result) -> str:
    met, total, falls, median, seeds = _walk_totals(result)
    return (
        f"{met} of {total} goals met over {_count(len(seeds), 'seed')}, "
        f"{_count(falls, 'fall')}, "
        f"median {_num(median, '.0f')} searches"
    )


def _peak(run: Result, key: str) -> tuple[float | None, str]:
    best: tuple[float | None, str] = (None, "")
    for t in run.get("transitions", []):
        for joint, ratio in ((t.get("torques") or {}).get(key) or {}).items():
            if best[0] is None or ratio > best[0]:
                best = (ratio, joint)
    return best


def single_support_table(result: Result) -> list[str]:
    lines = _head(
        "seed",
        "goals met",
        "distance (m)",
        "searches",
        "largest torque / limit, measured",
        "in a move",
        "outcome",
    )
    for run in result["runs"]:
        met, total = _goals(run)
        measured, mj = _peak(run, "peak_measured_ratio")
        applied, aj = _peak(run, "peak_applied_ratio")
        lines.append(
            _row(
                run["seed"],
                NONE if total is None else f"{met} of {total}",
                _num(run.get("distance_m"), ".3f"),
                run["total_searches"],
                f"{_num(measured, '.2f')} {mj}".strip(),
                f"{_num(applied, '.2f')} {aj}".strip(),
                _outcome(run),
            )
        )
    lines += [
        "",
        "The torques are the simulator's (the controller never sees them), as a share of "
        "each motor's limit: at the settled postures the searches measure, and at any "
        "moment of a move.",
    ]
    return lines


# --- the shoe calibration -------------------------------------------------------


def _level(result: Result, noise: float) -> Result | None:
    for level in result["levels"]:
        if abs(float(level["loadcell_noise_n"]) - noise) < 1e-12:
            return level
    return None


def calibration_table(result: Result) -> list[str]:
    lines = _head(
        "noise (N per reading)",
        "test GRF (N)",
        "test CoP (mm)",
        "train GRF (N)",
        "train CoP (mm)",
        "floor GRF (N)",
        "floor CoP (mm)",
        "initial guess, test (N, mm)",
    )
    for lv in result["levels"]:

        def med(key: str, lv: Result = lv) -> Any:
            return (lv.get(key) or {}).get("median")

        lines.append(
            _row(
                lv["loadcell_noise_n"],
                _num(med("test_grf_calibrated_n")),
                _num(med("test_cop_calibrated_mm")),
                _num(med("train_grf_calibrated_n")),
                _num(med("train_cop_calibrated_mm")),
                _num(med("test_grf_floor_n")),
                _num(med("test_cop_floor_mm")),
                f"{_num(med('test_grf_initial_n'))}, {_num(med('test_cop_initial_mm'))}",
            )
        )
    lines += [
        "",
        f"Medians over {result['levels'][0]['seeds'] if result['levels'] else 0} drift draws "
        f"per noise level; {result.get('samples')} postures "
        f"({result.get('samples_left_out', 0)} left out: a shoe moved), "
        f"{result.get('readings_per_posture')} readings each, drift "
        f"{result.get('drift')}, {_pct(result.get('test_fraction'))} held out.  The floor "
        "is what the true drifted parameters score on the same noisy data.  The paper "
        f"reports {PAPER_FIT[0]} N and {PAPER_FIT[1]} mm for the fit and "
        f"{PAPER_INITIAL[0]} N and {PAPER_INITIAL[1]} mm for the initial guess.",
    ]
    return lines


def calibration_headline(result: Result) -> str:
    lv = _level(result, float(result.get("sim_default_noise_n", 0.05)))
    if lv is None:
        return NONE
    grf = lv["test_grf_calibrated_n"]["median"]
    cop = lv["test_cop_calibrated_mm"]["median"]
    return (
        f"held-out errors {_num(grf, '.3f')} N and {_num(cop, '.3f')} mm at the default "
        f"noise (the paper: {PAPER_FIT[0]} N and {PAPER_FIT[1]} mm)"
    )


# --- the optimizers --------------------------------------------------------------


def searches_table(result: Result) -> list[str]:
    quick = bool(result.get("quick"))
    names = ["optimizer", "a→b searches", "a→b updates", "a→b final cost"]
    if not quick:
        names += ["walk searches", "walk final cost (sum)", "largest warm step"]
    lines = _head(*names)
    for name, res in result["optimizers"].items():
        a = res["a_b"]
        label = name
        if name == result.get("baseline"):
            label = f"{name} (the paper's, η = {_num(result.get('baseline_eta'), 'g')})"
        if name == result.get("best"):
            label = f"**{label}**"
        cells = [
            label,
            _num(a.get("searches_median"), ".0f"),
            _num(a.get("updates_median"), ".0f"),
            _num(a.get("final_cost_median")),
        ]
        if not quick:
            w = res.get("walk") or {}
            if "not_run" in w or not w:
                cells += ["not run"] * 3
            else:
                cells += [
                    _num(w.get("searches_median"), ".0f"),
                    _num(w.get("final_cost_median")),
                    _num(w.get("warm_step_searches_max"), ".0f"),
                ]
        lines.append(_row(*cells))
    seeds = result.get("seeds") or []
    lines += [
        "",
        f"Medians over seeds {', '.join(map(str, seeds))} (the walk: the completed runs).",
    ]
    noise = result.get("noise_check") or {}
    if noise.get("optimizer"):
        parts = []
        for scope, label in (("a_b", "a→b"), ("walk", "the walk")):
            n = noise.get(scope)
            if n:
                parts.append(
                    f"{label} converged on {n['all_converged']} of {len(seeds)} seeds "
                    f"(median {_num(n.get('searches_median'), '.0f')} searches)"
                )
        lines.append(
            f"At {_num(noise.get('loadcell_noise_n'), 'g')} N of load-cell noise per reading "
            f"(3× the default), {noise['optimizer']}: " + "; ".join(parts) + "."
        )
    return lines


def searches_headline(result: Result) -> str:
    opts = result["optimizers"]
    best, base = result.get("best"), result.get("baseline")
    cells = [
        f"{name} {_num(opts[name]['a_b'].get('searches_median'), '.0f')}"
        for name in dict.fromkeys((best, base))
        if name in opts
    ]
    seeds = len(result.get("seeds") or [])
    return f"searches, median over {_count(seeds, 'seed')}: " + ", ".join(cells)


# --- robustness ---------------------------------------------------------------------


def robustness_table(result: Result) -> list[str]:
    lines = _head(
        "condition",
        "runs",
        "completed",
        "fell",
        "goals met",
        "share",
        "worst run",
        "median searches",
        "largest transition",
        "retries",
    )
    rows = [*result["per_condition"].items(), ("**all**", result["aggregate"])]
    for name, c in rows:
        lines.append(
            _row(
                name,
                c["runs"],
                c["completed"],
                c["fell"],
                f"{c['goals_met']} of {c['goals_total']}",
                _pct(c.get("goals_met_share")),
                _pct(c.get("worst_run_share")),
                _num(c.get("median_total_searches"), ".0f"),
                _num(c.get("max_transition_searches"), ".0f"),
                c.get("retries", 0),
            )
        )
    t = result.get("targets") or {}

    def ok(flag: Any) -> str:
        return NONE if flag is None else ("met" if flag else "missed")

    seeds = result.get("seeds") or []
    matrix = Path(str(result.get("matrix") or "benchmarks/robustness_matrix.yaml")).name
    lines += [
        "",
        f"Seeds {', '.join(map(str, seeds))} of every condition "
        f"(`benchmarks/{matrix}`).  Targets: no fall ({ok(t.get('no_fall'))}); "
        f"goals met on at least {_pct(t.get('goals_met_share_min'))} of all transitions "
        f"({ok(t.get('goals_met_share_ok'))}) and {_pct(t.get('worst_run_share_min'))} "
        f"of every run's ({ok(t.get('worst_run_share_ok'))}); median searches at most "
        f"{_num(t.get('median_total_searches_max'), '.0f')} "
        f"({ok(t.get('median_total_searches_ok'))}).",
    ]
    for r in result.get("runs", []):
        if r.get("status") not in ("completed", "stopped"):
            lines.append(f"- {r['condition']} seed {r['seed']}: {r['status']}: {r.get('reason')}")
    return lines


def robustness_headline(result: Result) -> str:
    a = result["aggregate"]
    return (
        f"goals met on {_pct(a.get('goals_met_share'))} of transitions "
        f"({_count(len(result['per_condition']), 'world')} × "
        f"{_count(len(result.get('seeds') or []), 'seed')}), "
        f"{_count(a['fell'], 'fall')}"
    )


# --- sensing and the cost of a search ----------------------------------------------


def sensing_table(result: Result) -> list[str]:
    lines = _head("error", "median", "p95", "max")
    for key, label in (
        ("foot_pos_err_mm", "foot position (mm)"),
        ("foot_rot_err_deg", "foot rotation (deg)"),
        ("cop_err_mm", "CoP (mm)"),
    ):
        s = result[key]
        lines.append(_row(label, _num(s["median"]), _num(s["p95"]), _num(s["max"])))
    options = result.get("options") or {}
    world = ", ".join(f"{k}={v}" for k, v in options.items())
    lines += ["", f"{result['n']} random double-support postures ({world})."]
    return lines


SEARCH_PARTS = (
    ("move_s", "move"),
    ("settle_s", "settle"),
    ("loadcells_s", "load cells"),
    ("render_s", "camera frame"),
    ("detect_s", "tag detection"),
    ("measure_other_s", "the rest of the measurement"),
    ("search_s", "**one search**"),
)


def search_cost_table(result: Result) -> list[str]:
    lines = _head("part of a search", "wall (ms, median)", "CPU (ms, median)")
    for key, label in SEARCH_PARTS:
        lines.append(
            _row(label, _ms(result["wall"][key]["median"]), _ms(result["cpu"][key]["median"]))
        )
    pixels = result.get("frame_pixels") or {}
    lines += [
        "",
        f"{result['n']} searches, camera `{result.get('camera')}` "
        f"({pixels.get('regions', NONE)} images, {pixels.get('total', NONE)} pixels a frame), "
        f"renderer {result.get('gl_renderer') or 'not recorded'}.",
    ]
    return lines


def search_cost_live_table(result: Result) -> list[str]:
    lines = _head("per search", "CPU (ms, median)")
    for key, label in (
        ("overhead_cpu_per_search_s", "the live view's work (hooks and server)"),
        ("hooks_cpu_per_search_s", "of it, the hooks in the run's thread"),
        ("frames_cpu_per_search_s", "of it, camera frames"),
        ("browser_cpu_per_search_s", "the browser (another process)"),
        ("search_cpu_s", "a search of the live run"),
    ):
        lines.append(_row(label, _ms((result.get(key) or {}).get("median"))))
    lines += [
        "",
        f"{result.get('runs')} runs of `{result.get('task')}` with and without the view, "
        f"{result.get('searches_per_run')} searches each.  The view's work is "
        f"{_pct(result.get('overhead_share_of_search_wall'))} of a search's wall time "
        f"(target at most {_pct(result.get('target_share'))}); the whole process's CPU with "
        f"the view minus without is {_pct(result.get('ab_share_of_search_wall'))} of it.",
    ]
    return lines


def sweep_scaling_table(result: Result) -> list[str]:
    lines = _head("runs", "workers", "one after another (s)", "as a sweep (s)", "ratio", "target")
    lines.append(
        _row(
            result["runs"],
            result.get("workers"),
            _num(result["serial_wall_s"], ".0f"),
            _num(result["sweep_wall_s"], ".0f"),
            _num(result["ratio"], ".2f"),
            f"at most {_num(result.get('target_ratio'), 'g')}",
        )
    )
    same = "the same" if result.get("same_results") else "different"
    lines += ["", f"`{result.get('task')}`; both ways gave {same} results per seed."]
    return lines


# --- the sections -------------------------------------------------------------------

SECTIONS: tuple[Section, ...] = (
    Section(
        "searches",
        "Searches per optimizer",
        "python3 benchmarks/searches.py --json --walk-optimizers trust_region "
        "--out benchmarks/results/searches.json",
        "The same rig, targets and seeds with each optimizer: a→b "
        "(`tasks/shift_cop.yaml`) and, for the trust region, the whole walk.  The "
        "paper's fixed step gets the η a sweep picks on a→b.",
        searches_table,
        ("CoP shift a→b", searches_headline),
    ),
    Section(
        "walk",
        "Walk, double support",
        "python3 benchmarks/walk.py --json --seeds 0 1 2 3 4 5 6 7 8 9 "
        "> benchmarks/results/walk.json",
        "`tasks/walk.yaml`, six footsteps, on ten seeds of the default world.",
        walk_table,
        ("double-support walk", walk_headline),
    ),
    Section(
        "walk_payload",
        "Walk with an unknown payload",
        "python3 benchmarks/walk.py --json --seeds 0 1 --driver-opt payload_kg=0.3 "
        "> benchmarks/results/walk_payload.json",
        "The same walk with 0.3 kg on the head that the controller is not told about.",
        walk_table,
        ("the walk, 0.3 kg payload", walk_headline),
    ),
    Section(
        "single_support",
        "Walk, single support",
        "python3 benchmarks/single_support.py --json --seeds 0 "
        "> benchmarks/results/single_support.json",
        "`tasks/walk_single_support.yaml`, four footsteps with the foot lifted 10 mm, "
        "and the leg torques against their limits.",
        single_support_table,
        ("single-support walk", walk_headline),
    ),
    Section(
        "calibration",
        "Shoe self-calibration",
        "python3 benchmarks/calibration.py --json > benchmarks/results/calibration.json",
        "The calibration task's CoP path recorded once with noise-free, undrifted cells; "
        "then, per noise level, drifted cells fitted as the fit step does.",
        calibration_table,
        ("shoe self-calibration (MFSC)", calibration_headline),
    ),
    Section(
        "robustness_walk",
        "Robustness, double-support walk",
        "python3 benchmarks/robustness.py --json > benchmarks/results/robustness_walk.json",
        "`tasks/walk.yaml`, one unchanged file, over the worlds of "
        "`benchmarks/robustness_matrix.yaml` (mass, friction, noise, payloads, body "
        "perturbations), seeds 0-4.",
        robustness_table,
        ("the walk over the robustness matrix", robustness_headline),
    ),
    Section(
        "robustness_walk_unseen",
        "Robustness, double-support walk, unseen seeds",
        "python3 benchmarks/robustness.py --json --seeds 100:105 "
        "> benchmarks/results/robustness_walk_unseen.json",
        "The same matrix on seeds 100-104.",
        robustness_table,
        ("the walk, unseen seeds", robustness_headline),
    ),
    Section(
        "robustness_walk_single_support",
        "Robustness, single-support walk",
        "python3 benchmarks/robustness.py --json --task tasks/walk_single_support.yaml "
        "> benchmarks/results/robustness_walk_single_support.json",
        "`tasks/walk_single_support.yaml` over the same matrix.",
        robustness_table,
        ("single support over the matrix", robustness_headline),
    ),
    Section(
        "robustness_walk_single_support_unseen",
        "Robustness, single-support walk, unseen seeds",
        "python3 benchmarks/robustness.py --json --task tasks/walk_single_support.yaml "
        "--seeds 100:105 > benchmarks/results/robustness_walk_single_support_unseen.json",
        "The single-support walk on seeds 100-104.",
        robustness_table,
    ),
    Section(
        "robots_walk",
        "Other robots, double-support walk",
        "python3 benchmarks/robustness.py --json --matrix benchmarks/robots_matrix.yaml "
        "--conditions op3 > benchmarks/results/robots_walk.json",
        "`tasks/walk.yaml`, unchanged, on MuJoCo Menagerie's Robotis OP3 "
        "(`--driver-opt robot=op3`), seeds 0-4; the NAO's row is the matrix's default.",
        robustness_table,
        ("the walk on the Robotis OP3", robustness_headline),
    ),
    Section(
        "robots_walk_single_support",
        "Other robots, single-support walk",
        "python3 benchmarks/robustness.py --json --matrix benchmarks/robots_matrix.yaml "
        "--conditions op3 --task tasks/walk_single_support.yaml "
        "> benchmarks/results/robots_walk_single_support.json",
        "`tasks/walk_single_support.yaml`, unchanged, on the OP3, seeds 0-4.",
        robustness_table,
    ),
    Section(
        "sensing_accuracy",
        "Sensing accuracy",
        "python3 benchmarks/sensing_accuracy.py --json > benchmarks/results/sensing_accuracy.json",
        "The controller's own measurement (vision for the feet, Eq. 2 for the CoP) "
        "against the simulator's truth.",
        sensing_table,
    ),
    Section(
        "search_cost",
        "The cost of a search",
        "taskset -c 1 python3 benchmarks/search_cost.py --json "
        "> benchmarks/results/search_cost.json",
        "Wall and CPU time of one search on the simulated rig, by part, with the camera's "
        "region readout.",
        search_cost_table,
    ),
    Section(
        "search_cost_full",
        "The cost of a search, full frames",
        "taskset -c 1 python3 benchmarks/search_cost.py --json --camera full "
        "> benchmarks/results/search_cost_full.json",
        "The same with whole camera frames.",
        search_cost_table,
    ),
    Section(
        "search_cost_live",
        "The cost of the live view",
        "python3 benchmarks/search_cost.py --json --live "
        "> benchmarks/results/search_cost_live.json",
        "What `proprio run --live` adds to a search, with headless Chromium on the page.",
        search_cost_live_table,
    ),
    Section(
        "sweep_scaling",
        "Sweep scaling",
        "python3 benchmarks/sweep_scaling.py --json > benchmarks/results/sweep_scaling.json",
        "8 walks on 2 sweep workers against the same 8 one after another (a quiet machine).",
        sweep_scaling_table,
    ),
)


# --- reading and writing ------------------------------------------------------------


def load_results(directory: Path) -> dict[str, Result]:
    """The stored results by section name; unknown files are named on stderr."""
    known = {s.name for s in SECTIONS}
    out: dict[str, Result] = {}
    if not directory.is_dir():
        return out
    for path in sorted(directory.glob("*.json")):
        if path.stem not in known:
            print(f"report: {path}: not a result this report reads (skipped)", file=sys.stderr)
            continue
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ReportError(f"{path}: cannot be read as JSON ({exc})") from None
        if not isinstance(data, dict):
            raise ReportError(
                f"{path}: a benchmark result is a JSON object, not {type(data).__name__}"
            )
        out[path.stem] = data
    return out


def _not_measured(section: Section) -> str:
    return f"not measured yet: run `{section.command}`"


def _render(section: Section, result: Result, what: Callable[[Result], Any]) -> Any:
    try:
        return what(result)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ReportError(
            f"benchmarks/results/{section.name}.json: not the output of "
            f"`{section.command}` ({type(exc).__name__}: {exc})"
        ) from None


def render_results(results: Mapping[str, Result]) -> str:
    """The text of ``docs/results.md``."""
    lines = [
        "# Results",
        "",
        "<!-- Written by `python3 benchmarks/report.py` from benchmarks/results/*.json; "
        "edit those, not this file. -->",
        "",
        "Every table comes from one benchmark's JSON and says the command that wrote it, "
        "the machine, the package versions, the commit and the date.  To measure again, "
        "run a section's command from the repository's root (it writes "
        "`benchmarks/results/NAME.json`), then `python3 benchmarks/report.py`, which "
        "rewrites this file and the README's headline rows.",
        "",
        "A run repeats exactly on one machine and install, not across them: another CPU "
        "or other numpy and scipy versions give other runs on most walk seeds, since the "
        "search turns sub-pixel differences into other steps.  "
        "`python3 -m pip install -c benchmarks/constraints.txt -e .` installs the "
        "versions the constraints file pins.",
    ]
    for section in SECTIONS:
        lines += ["", f"## {section.title}", "", section.about, ""]
        result = results.get(section.name)
        if result is None:
            lines += [*_head("result"), _row(_not_measured(section))]
            continue
        lines += provenance(result, section.command)
        lines.append("")
        lines += _render(section, result, section.table)
    return "\n".join(lines) + "\n"


def headline_block(results: Mapping[str, Result]) -> str:
    """The README's headline rows (the lines between the markers)."""
    lines = _head("benchmark", "result", "measured", left=3)
    for section in SECTIONS:
        if section.headline is None:
            continue
        label, cell = section.headline
        link = f"[{label}](docs/results.md#{anchor(section.title)})"
        result = results.get(section.name)
        if result is None:
            lines.append(_row(link, "not measured yet (the link gives the command)", NONE))
        else:
            when = str(result.get("measured_at") or "")[:10] or "date not recorded"
            lines.append(_row(link, _render(section, result, cell), when))
    return "\n".join(lines)


def replace_block(text: str, block: str, where: str = "README.md") -> str:
    """``text`` with the lines between its results markers replaced by ``block``."""
    start = text.find(BEGIN_MARKER)
    end = text.find(END_MARKER)
    if start < 0 or end < start:
        raise ReportError(
            f"{where}: no results block ({BEGIN_MARKER} ... -->, then {END_MARKER}) to write into"
        )
    head_end = text.index("\n", start) + 1
    return text[:head_end] + block + "\n" + text[end:]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=RESULTS_DIR, help="the JSON results")
    parser.add_argument("--out", type=Path, default=RESULTS_MD, help="the results page")
    parser.add_argument(
        "--readme", type=Path, default=README, help="the README whose headline rows to write"
    )
    parser.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 if a file is stale"
    )
    args = parser.parse_args(argv)
    try:
        results = load_results(args.results)
        page = render_results(results)
        readme_old = args.readme.read_text(encoding="utf-8")
        readme_new = replace_block(readme_old, headline_block(results), str(args.readme))
    except (ReportError, OSError) as exc:
        print(f"report: {exc}", file=sys.stderr)
        return 2
    old_page = args.out.read_text(encoding="utf-8") if args.out.exists() else None
    stale = [
        p
        for p, old, new in ((args.out, old_page, page), (args.readme, readme_old, readme_new))
        if old != new
    ]
    if args.check:
        for path in stale:
            print(
                f"report: {path} is not what the results give: run python3 benchmarks/report.py",
                file=sys.stderr,
            )
        return 1 if stale else 0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(page, encoding="utf-8")
    args.readme.write_text(readme_new, encoding="utf-8")
    for path in stale:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
