"""Scale-out on Ray: blocks of scene seeds as Ray tasks, on one machine or a cluster.

Each task records one contiguous block of seeds into its own shard (LeRobot
dataset) and commits an MCAP log per scene, exactly as a local worker process
does (:func:`recorders.record.record_block`), into the output folder, which every
node must see (a shared filesystem on a real cluster). The driver merges the
shards with LeRobot's aggregation, in seed order, so the dataset is the one the
local backend records for the same seeds.

Tasks are idempotent: a task starts its shard afresh and rewrites its logs
atomically, so when a worker process or a node dies, Ray's retry (``max_retries``)
redoes the block and no seed appears twice. A block that fails every retry is
salvaged from its committed logs by the driver, like a dead local worker's.

Ray is imported only here; the default backend does not need it.
"""

from __future__ import annotations

import os
import socket
import time
from collections import Counter
from pathlib import Path

MAX_RETRIES = 3


class RayUnavailable(RuntimeError):
    """Ray is not installed or the cluster cannot be reached."""


class TaskFailed(RuntimeError):
    """A Ray task's own code raised (as opposed to its worker or node dying)."""


def connect(address: str | None) -> None:
    """Join the cluster at ``address``, or start a local Ray instance."""
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - ray is pinned in requirements.lock
        raise RayUnavailable("--backend ray needs the 'ray' package (pinned in requirements.lock)") from exc
    if ray.is_initialized():
        return
    try:
        ray.init(
            address=address,
            ignore_reinit_error=True,
            include_dashboard=False,
            log_to_driver=False,
            runtime_env={"env_vars": {"HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}},
        )
    except (ConnectionError, RuntimeError) as exc:
        raise RayUnavailable(f"cannot reach a Ray cluster at {address!r}: {exc}") from exc


def _node_name() -> str:
    import ray

    ctx = ray.get_runtime_context()
    return f"{socket.gethostname()}/{ctx.get_node_id()[:8]}"


def _record_block_task(block, settings, shard_root, log_dir, vcodec, events):
    """A Ray task: one block of seeds into one shard; returns where it ran."""
    import shutil

    from recorders.record import complete_marker, record_block

    shard_root, log_dir = Path(shard_root), Path(log_dir)
    complete_marker(shard_root).unlink(missing_ok=True)
    if shard_root.exists():  # a retry after a worker or node died: start the shard afresh
        shutil.rmtree(shard_root)
    node = _node_name()
    record_block(block, settings, shard_root, log_dir, vcodec, lambda event: events.put((node, event)))
    return node


def node_slots(nodes: list[dict]) -> list[str]:
    """One entry per CPU of every live node, interleaved across nodes (A, B, A, B, ...).

    A block is minutes of work, so blocks are dealt out to nodes by CPU count up
    front. Ray's SPREAD strategy is only best effort: on a busy machine it was
    seen to queue both blocks of a 2-node cluster on the driver's node.
    """
    per_node = [(n["NodeID"], int(n.get("Resources", {}).get("CPU", 0))) for n in nodes if n.get("Alive")]
    per_node = [(node, cpus) for node, cpus in per_node if cpus > 0]
    if not per_node:
        raise RayUnavailable("the Ray cluster has no live node with a CPU")
    slots = []
    for rank in range(max(c for _, c in per_node)):
        slots += [node for node, cpus in per_node if rank < cpus]
    return slots


def _on_node(node_id: str, soft: bool):
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    return NodeAffinitySchedulingStrategy(node_id, soft=soft)


def run_blocks(blocks, roots, settings, log_dir, vcodec, on_event, address=None) -> tuple[list[bool], Counter]:
    """Run every block as a Ray task; (finished per block, episodes per node)."""
    import ray
    from ray.util.queue import Queue

    connect(address)
    # The queue is an actor; pinned to the driver's node so that losing a worker
    # node cannot take the progress channel with it.
    here = ray.get_runtime_context().get_node_id()
    events = Queue(actor_options={"num_cpus": 0, "scheduling_strategy": _on_node(here, soft=False)})
    task = ray.remote(max_retries=MAX_RETRIES, retry_exceptions=False)(_record_block_task)
    slots = node_slots(ray.nodes())
    # Soft affinity: when a block's node dies, Ray's retry runs it on another one.
    refs = [
        task.options(scheduling_strategy=_on_node(slots[k % len(slots)], soft=True)).remote(b, settings, str(r), str(log_dir), vcodec, events)
        for k, (b, r) in enumerate(zip(blocks, roots))
    ]
    pending = {ref: k for k, ref in enumerate(refs)}
    finished = [False] * len(blocks)
    per_node: Counter = Counter()
    seen: dict[int, str] = {}

    def drain():
        while not events.empty():
            node, event = events.get_nowait()
            if event[0] == "scene":
                seed, result = event[1], event[2]
                if seed in seen:  # a retried block reports its scenes again
                    continue
                per_node[node] += result.episodes
                seen[seed] = node
                on_event(event)

    while pending:
        done, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
        drain()
        for ref in done:
            k = pending.pop(ref)
            try:
                ray.get(ref)
                finished[k] = True
            except ray.exceptions.RayTaskError as exc:
                # The task's own code raised: a bug or bad input, not a lost worker.
                # Retrying or salvaging would only repeat it; show the remote traceback.
                raise TaskFailed(f"recording block {k} raised on a worker:\n{exc}") from None
            except ray.exceptions.RayError:
                finished[k] = False  # its worker or node died every retry: the driver salvages the committed logs
    time.sleep(0.2)
    drain()
    return finished, per_node


def map_tasks(function, chunks, init_args, on_result, address=None, max_retries: int = MAX_RETRIES) -> None:
    """Generic fan-out for the evaluation: ``function(chunk, *init_args)`` per chunk."""
    import ray

    connect(address)
    task = ray.remote(max_retries=max_retries, retry_exceptions=False)(function)
    pending = [task.remote(chunk, *init_args) for chunk in chunks]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for ref in done:
            try:
                items = ray.get(ref)
            except ray.exceptions.RayError as exc:
                for other in pending:
                    ray.cancel(other)
                raise TaskFailed(f"an evaluation task failed after {max_retries} retries:\n{exc}") from None
            for item in items:
                on_result(item)
