"""Watch a run in the browser: ``proprio run TASK --live [PORT]`` and ``proprio view DIR``.

The page shows the behaviour tree with each node's status (as ``proprio
show`` draws it), the CoP over the shoe outlines in the floating base with
its target and each foot against its goal, the cost and the goal errors per
update of the current transition, the goals met so far, the latest camera
frame with the tags outlined, the load-cell forces, the driver, its options,
the elapsed time and the searches per minute.

Three parts, so that watching never slows or blocks a search:

- :mod:`proprio.live.publisher`, in the run's thread: the runner's hooks put
  references to what was measured into a bounded queue and a latest-frame
  slot, nothing more (a full queue drops, it never waits);
- :mod:`proprio.live.server`, in its own thread: aiohttp drains them, keeps
  the page's record (:mod:`proprio.live.record`, the same data as
  ``searches.jsonl`` and the blackboard) and streams changes to each browser
  as server-sent events; a browser that stops reading is dropped;
- ``static/``: one page, its script and uPlot, vendored (no CDN: a robot's
  machine is often offline).

Safe by default: 127.0.0.1 only unless ``--live-host`` says otherwise,
read-only, and Stop requires the token printed on the terminal (it stops the
run as Ctrl-C does: the robot holds, the summary is written, ``--resume``
continues).  The web server is the optional extra ``proprio[live]``.
"""

from proprio.live.errors import LiveError, NotARunError
from proprio.live.publisher import LivePublisher, StopRequested

__all__ = ["LiveError", "LivePublisher", "NotARunError", "StopRequested"]
