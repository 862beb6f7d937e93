"""Episode recorders: the loop that runs the expert (``rollout``), the sinks that write
LeRobot datasets (``lerobot_sink``) and MCAP logs (``mcap_log``), and the run
orchestration (``record``, ``merge``, ``convert``, ``bench``)."""
