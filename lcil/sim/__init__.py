"""MuJoCo / dm_control simulation of the table-top scene.

Importing this package selects headless EGL rendering unless MUJOCO_GL is already set
(``osmesa`` is the software fallback where EGL is missing; see README).
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
# Mesa's llvmpipe renders with one thread per core by default; with one simulation
# process per core, a single render thread each gives the best total throughput.
os.environ.setdefault("LP_NUM_THREADS", "1")
