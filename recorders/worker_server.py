"""The recording workers' fork server: imported by it, never by the recorder.

``multiprocessing`` starts one fork server per recorder and imports the modules
in ``WORKER_PRELOAD`` into it once; each worker is then a fork of that process
with LeRobot and torch already loaded. Importing this module there ties the
server's life to the recorder's: when the recorder dies (even by ``kill -9``)
Linux kills the server, and with it (by the same mechanism) its workers. Without
it the server would only notice on its next wake-up and then spend seconds
tearing down torch while its workers kept recording.
"""

from __future__ import annotations

import sys

from recorders.record import die_with_parent

if "multiprocessing.forkserver" in " ".join(getattr(sys, "orig_argv", [])):
    die_with_parent()
