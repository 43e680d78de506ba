"""The MuJoCo simulation driver (``--driver sim``).

Importing this package selects headless EGL rendering for MuJoCo unless
``MUJOCO_GL`` is already set: MuJoCo picks its OpenGL backend when it is first
imported, so this must happen before any ``import mujoco``.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

__all__: list[str] = []
