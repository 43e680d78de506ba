"""Where a transition's searches commanded the free foot, and where it went (diagnostic).

For every search of one transition of a finished run (``searches.jsonl``),
this puts the logged joint angles through the simulator's kinematics
(:meth:`proprio.drivers.sim.driver.SimDriver.simulator_shoe_offset`, ground truth the
controller never sees) and prints, in the support shoe's frame (mm):

- ``vision``: where the camera saw the free shoe (the controller's measurement);
- ``fk_measured``: where the measured joint angles put it;
- ``fk_commanded``: where the commanded angles would have put it (the
  searched joints' commands; joints not searched keep their measured angles,
  so a coupled transition's followers are read, not commanded);
- ``share``: the free shoe's share of the GRF.

Why: a search models how the measurements respond to its joints from probes.
While friction holds a loaded foot the probes see it stay put, so a step can
command the foot somewhere the floor does not let it go -- until the foot
unloads.  ``fk_commanded`` far from ``vision`` at a trial says that happened;
``fk_measured`` far from ``fk_commanded`` says the servos gave way (the
difference is what the joints absorbed).  ``summary`` has the first trial's
numbers and the largest commanded-vs-measured gap.

    python benchmarks/foot_drag.py runs/walk b_unload --json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import _common  # noqa: F401  (sys.path, MUJOCO_GL)
import numpy as np

from proprio.drivers.sim.driver import SimDriver

#: m -> mm.
MM_PER_M = 1000.0


def drag_rows(run_dir: Path, transition: str, driver: SimDriver) -> list[dict[str, Any]]:
    """One row per search of ``transition`` in ``run_dir/searches.jsonl`` (see the module)."""
    rows = []
    with (run_dir / "searches.jsonl").open() as f:
        for line in f:
            r = json.loads(line)
            if r["transition"] != transition:
                continue
            m = r["measurement"]
            base = m["base_side"]
            free = "left" if base == "right" else "right"
            measured = dict(r["q_measured"])
            commanded = {**measured, **r["q_commanded"]}
            grf = m["grf_side_n"]
            total = grf["left"] + grf["right"]
            vision = m["feet_base"].get(free)
            rows.append(
                {
                    "search": r["search"],
                    "update": r["update"],
                    "kind": r["kind"],
                    "joint": r["joint"],
                    "share": grf[free] / total if total > 0 else None,
                    "vision": None if vision is None else [MM_PER_M * float(v) for v in vision[:3]],
                    "fk_measured": (
                        MM_PER_M * driver.simulator_shoe_offset(measured, base=base)
                    ).tolist(),
                    "fk_commanded": (
                        MM_PER_M * driver.simulator_shoe_offset(commanded, base=base)
                    ).tolist(),
                }
            )
    if not rows:
        raise SystemExit(f"{run_dir / 'searches.jsonl'}: no search of transition {transition!r}")
    return rows


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The first trial (the first step the model chose) and the largest gaps."""
    start = rows[0]
    trials = [r for r in rows if r["kind"] == "trial"]

    def moved(r: dict[str, Any], key: str) -> list[float] | None:
        if r[key] is None or start[key] is None:
            return None
        return (np.asarray(r[key]) - np.asarray(start[key])).round(2).tolist()

    gaps = [float(np.linalg.norm(np.subtract(r["fk_commanded"], r["fk_measured"]))) for r in rows]
    out: dict[str, Any] = {
        "searches": len(rows),
        "max_commanded_minus_measured_mm": round(max(gaps), 2),
    }
    if trials:
        t = trials[0]
        out["first_trial"] = {
            "search": t["search"],
            "share": [start["share"], t["share"]],
            "vision_moved_mm": moved(t, "vision"),
            "fk_commanded_moved_mm": moved(t, "fk_commanded"),
            "fk_measured_moved_mm": moved(t, "fk_measured"),
        }
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir", type=Path, help="a finished `proprio run --out` directory")
    p.add_argument("transition", help="the transition's name, e.g. b_unload")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--rows", action="store_true", help="include every search's row")
    args = p.parse_args()
    # the run's own world (a payload or a mass scale leaves the legs' kinematics alone)
    summary = json.loads((args.run_dir / "summary.json").read_text())
    with SimDriver(**summary.get("driver_options", {})) as driver:
        rows = drag_rows(args.run_dir, args.transition, driver)
    result: dict[str, Any] = {
        "run": str(args.run_dir),
        "transition": args.transition,
        "summary": summarise(rows),
    }
    if args.rows:
        result["rows"] = rows
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for r in rows:
            print(
                f"{r['search']:4d} {r['kind']:5s} {str(r['joint']):12s} share "
                f"{r['share'] if r['share'] is not None else float('nan'):6.3f}  vision "
                f"{np.round(r['vision'], 1) if r['vision'] else None}  fk(measured) "
                f"{np.round(r['fk_measured'], 1)}  fk(commanded) "
                f"{np.round(r['fk_commanded'], 1)}"
            )
        print(json.dumps(result["summary"], indent=2))


if __name__ == "__main__":
    main()
