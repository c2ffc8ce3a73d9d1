"""graspstudio's validation engine (no viser here, ever)."""

# Offscreen rendering needs MUJOCO_GL set before mujoco is imported (DESIGN §12): choose it now, cheaply.
from core.render import select_gl_backend as _select_gl_backend

_select_gl_backend()
