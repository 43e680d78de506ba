"""Robustness: one task over a matrix of simulated worlds, on the sweep runner.

The matrix (``benchmarks/robustness_matrix.yaml`` unless ``--matrix``) names
conditions (simulator options) and seeds; every condition runs on every seed,
one unchanged task file for all.  Reported per run and per condition:

- ``completed``, ``fell``, goals met of total;
- searches: the run's total and its largest single transition;
- ``retries`` (``summary.json``'s, 0 where the run has none);
- wall time; a run that failed (e.g. an option the simulator does not have)
  with its reason;

and over the matrix (the finished runs): the falls, the share of all
transitions that met their goals, the worst run's share, the median of the
runs' total searches, the largest transition; checked against the targets
(no fall, at least 97 % of all transitions, at least 90 % in every run, the
median total searches of the task where one is set).

    python benchmarks/robustness.py --json [--task tasks/walk.yaml] [--table]
    python benchmarks/robustness.py --json --seeds 100:105 --out runs/robust
    python benchmarks/robustness.py --json --conditions default,mass_0.9 --seeds 0:1

``--out DIR`` keeps the sweep directory: a second call reuses its finished
runs (an interrupted matrix continues) and ``proprio plot DIR`` draws it.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from _common import add_sweep_args, bench_main, sweep_runs

ROOT = Path(__file__).resolve().parents[1]
MATRIX_FILE = Path(__file__).resolve().parent / "robustness_matrix.yaml"
WALK_TASK = ROOT / "tasks" / "walk.yaml"
#: Targets over the matrix: goals met on this share of all transitions, and
#: of every single run's.
TARGET_SHARE_ALL = 0.97
TARGET_SHARE_EACH_RUN = 0.90
#: The median of a run's total searches over the matrix, per task (by name).
TARGET_MEDIAN_SEARCHES: dict[str, int] = {"walk": 500, "walk_single_support": 300}


class MatrixError(ValueError):
    """The matrix file or the selection cannot run (the message says where)."""


@dataclass(frozen=True)
class Matrix:
    seeds: list[int]
    conditions: dict[str, dict[str, str]]


def load_matrix(path: Path) -> Matrix:
    """``seeds`` (``"A:B"`` in quotes, or a list) and ``conditions`` (name -> options)."""
    from proprio.sweep.grid import GridError, parse_seeds

    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise MatrixError(f"{path}: cannot read the matrix ({exc})") from exc
    if not isinstance(doc, dict) or not isinstance(doc.get("conditions"), dict):
        raise MatrixError(f"{path}: expected a mapping with 'seeds' and 'conditions'")
    raw = doc.get("seeds", "0:1")
    if not isinstance(raw, (str, list)):
        # YAML 1.1 reads an unquoted 5:2 as the base-60 number 302
        raise MatrixError(f'{path}: seeds: {raw!r}: write a range in quotes ("0:5") or a list')
    try:
        seeds = [int(s) for s in raw] if isinstance(raw, list) else parse_seeds(str(raw))
    except (GridError, TypeError, ValueError) as exc:
        raise MatrixError(f"{path}: seeds: {exc}") from exc
    conditions: dict[str, dict[str, str]] = {}
    for name, options in doc["conditions"].items():
        options = options or {}
        if not isinstance(options, dict) or "seed" in options:
            raise MatrixError(
                f"{path}: conditions.{name}: expected option: value pairs (the seeds apart)"
            )
        conditions[str(name)] = {str(k): str(v) for k, v in options.items()}
    return Matrix(seeds, conditions)


def select(matrix: Matrix, names: str | None) -> dict[str, dict[str, str]]:
    """The conditions named in ``--conditions`` (comma-separated), in the matrix's order."""
    if not names:
        return dict(matrix.conditions)
    wanted = [n.strip() for n in names.split(",") if n.strip()]
    unknown = [n for n in wanted if n not in matrix.conditions]
    if unknown:
        raise MatrixError(
            f"--conditions {unknown[0]}: not in the matrix; known: {', '.join(matrix.conditions)}"
        )
    return {n: matrix.conditions[n] for n in matrix.conditions if n in wanted}


def run_entry(result: Any) -> dict[str, Any]:
    """One run of the matrix, from its sweep result."""
    s = result.summary or {}
    transitions = s.get("transitions") or []
    searches = [int(t.get("searches") or 0) for t in transitions]
    finished = result.finished and bool(s)
    return {
        "condition": result.spec.condition,
        "seed": result.spec.seed,
        "options": {k: v for k, v in result.spec.options.items() if k != "seed"},
        "status": result.status,
        "completed": bool(s.get("completed")),
        "fell": bool(s.get("fell")),
        "goals_met": s.get("goals_met") if finished else None,
        "goals_total": s.get("goals_total") if finished else None,
        "searches_total": s.get("total_searches") if finished else None,
        "searches_max_transition": max(searches, default=None) if finished else None,
        "retries": int(s.get("retries") or 0),
        "wall_s": s.get("wall_s", result.wall_s),
        "reason": result.reason,
    }


def _share(run: Mapping[str, Any]) -> float | None:
    total = run.get("goals_total")
    return None if not total else float(run["goals_met"]) / float(total)


def _median(values: Sequence[float]) -> float | None:
    return float(statistics.median(values)) if values else None


def summarise(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Sums over ``runs`` (one condition's, or the whole matrix's)."""
    finished = [r for r in runs if r["status"] in ("completed", "stopped")]
    met = sum(int(r["goals_met"] or 0) for r in finished)
    total = sum(int(r["goals_total"] or 0) for r in finished)
    shares = [(s, r) for r in finished if (s := _share(r)) is not None]
    worst = min(shares, key=lambda sr: sr[0], default=None)
    largest = [r["searches_max_transition"] for r in finished if r["searches_max_transition"]]
    return {
        "runs": len(runs),
        "finished": len(finished),
        "completed": sum(1 for r in finished if r["completed"]),
        "fell": sum(1 for r in finished if r["fell"]),
        "failed": len(runs) - len(finished),
        "goals_met": met,
        "goals_total": total,
        "goals_met_share": met / total if total else None,
        "worst_run_share": None if worst is None else worst[0],
        "worst_run": None if worst is None else f"{worst[1]['condition']} seed {worst[1]['seed']}",
        "median_total_searches": _median([float(r["searches_total"]) for r in finished]),
        "max_transition_searches": max(largest, default=None),
        "retries": sum(int(r["retries"]) for r in runs),
        "wall_s": sum(float(r["wall_s"] or 0.0) for r in runs),
    }


def targets(aggregate: Mapping[str, Any], task_name: str) -> dict[str, Any]:
    """The matrix's targets and whether the finished runs meet them."""
    share, worst = aggregate["goals_met_share"], aggregate["worst_run_share"]
    median_target = TARGET_MEDIAN_SEARCHES.get(task_name)
    median = aggregate["median_total_searches"]
    return {
        "no_fall": aggregate["fell"] == 0,
        "goals_met_share_min": TARGET_SHARE_ALL,
        "goals_met_share_ok": share is not None and share >= TARGET_SHARE_ALL,
        "worst_run_share_min": TARGET_SHARE_EACH_RUN,
        "worst_run_share_ok": worst is not None and worst >= TARGET_SHARE_EACH_RUN,
        "median_total_searches_max": median_target,
        "median_total_searches_ok": (
            None if median_target is None or median is None else median <= median_target
        ),
        "every_run_finished": aggregate["failed"] == 0,
    }


def run(args: argparse.Namespace) -> dict[str, Any]:
    from proprio.sweep import RunSpec, TaskBundle
    from proprio.sweep.grid import dirname, parse_seeds

    matrix = load_matrix(args.matrix)
    seeds = parse_seeds(args.seeds) if args.seeds else matrix.seeds
    chosen = select(matrix, args.conditions)
    bundle = TaskBundle.from_task(args.task)
    specs = [
        RunSpec(
            f"runs/{dirname(name)}/seed{seed}",
            bundle,
            {**options, "seed": str(seed)},
            condition=name,
            seed=seed,
        )
        for name, options in chosen.items()
        for seed in seeds
    ]
    grid = {
        "matrix": str(args.matrix),
        "seeds": seeds,
        "conditions": [{"name": n, "options": o} for n, o in chosen.items()],
    }
    with tempfile.TemporaryDirectory(prefix="proprio-robustness-") as tmp:
        root = Path(args.out) if args.out else Path(tmp)
        results = sweep_runs(specs, root, args, grid=grid)
    runs = [run_entry(r) for r in results]
    per_condition = {
        name: summarise([r for r in runs if r["condition"] == name]) for name in chosen
    }
    aggregate = summarise(runs)
    task_name = next((r.summary.get("task") for r in results if r.summary), Path(args.task).stem)
    return {
        "benchmark": "robustness",
        "task": str(args.task),
        "task_sha1": bundle.digest,
        "matrix": str(args.matrix),
        "seeds": seeds,
        "conditions": chosen,
        "sweep_dir": str(args.out) if args.out else None,
        "runs": runs,
        "per_condition": per_condition,
        "aggregate": aggregate,
        "targets": targets(aggregate, str(task_name)),
    }


def table(result: Mapping[str, Any]) -> str:
    """A human table: one row per condition, the aggregate last, then the failures."""

    def pct(x: float | None) -> str:
        return "-" if x is None else f"{100.0 * x:.1f} %"

    def num(x: float | None) -> str:
        return "-" if x is None else f"{x:.0f}"

    head = (
        f"{'condition':24s} {'runs':>4s} {'done':>4s} {'fell':>4s} {'fail':>4s} "
        f"{'goals':>9s} {'share':>8s} {'worst':>8s} {'searches':>8s} {'max tr':>6s} "
        f"{'retries':>7s} {'wall s':>8s}"
    )
    lines = [head, "-" * len(head)]
    rows = [*result["per_condition"].items(), ("all", result["aggregate"])]
    for i, (name, c) in enumerate(rows):
        if i == len(rows) - 1:
            lines.append("-" * len(head))
        lines.append(
            f"{name[:24]:24s} {c['runs']:4d} {c['completed']:4d} {c['fell']:4d} {c['failed']:4d} "
            f"{c['goals_met']:>4d}/{c['goals_total']:<4d} {pct(c['goals_met_share']):>8s} "
            f"{pct(c['worst_run_share']):>8s} {num(c['median_total_searches']):>8s} "
            f"{num(c['max_transition_searches']):>6s} {c['retries']:7d} {c['wall_s']:8.0f}"
        )
    lines.append("(searches: median of the runs' totals; max tr: the largest transition)")
    for r in result["runs"]:
        if r["status"] not in ("completed", "stopped"):
            lines.append(f"{r['condition']} seed {r['seed']}: {r['status']}: {r['reason']}")
    return "\n".join(lines)


def _args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", default=str(WALK_TASK), help="task file (default tasks/walk.yaml)")
    p.add_argument("--matrix", type=Path, default=MATRIX_FILE, help="matrix file (YAML)")
    p.add_argument("--seeds", default=None, help="seeds A:B instead of the matrix's")
    p.add_argument("--conditions", default=None, help="comma-separated subset of the conditions")
    p.add_argument("--out", type=Path, default=None, help="keep (and reuse) the sweep directory")
    p.add_argument("--table", action="store_true", help="also print a table per condition")
    add_sweep_args(p)


def _main() -> None:
    captured: dict[str, Any] = {}

    def wrapped(args: argparse.Namespace) -> dict[str, Any]:
        try:
            result = run(args)
        except MatrixError as exc:
            print(f"robustness: {exc}", file=sys.stderr)
            raise SystemExit(2) from None
        captured["args"], captured["result"] = args, result
        return result

    bench_main(__doc__.splitlines()[0], wrapped, _args)
    if captured["args"].table:
        print(table(captured["result"]))


if __name__ == "__main__":
    _main()
