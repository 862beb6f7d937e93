"""A single pick or place sub-task in the simulated table-top, as a gymnasium env.

``reset(seed)`` builds evaluation scene ``seed``, draws its command, picks one of
its pick (or place) sub-tasks, and lets the scripted expert perform everything
before it; the policy then gets the instruction (``task_description``), the
robot state, the object table (from the detector, or ground truth) and the
camera. An episode ends when the sub-task succeeds physically, fails for good,
or runs out of steps.

``perturb`` (one of :data:`lcil.sim.perturb.PERTURBATIONS`) perturbs every episode
in the simulator, as ``lcil eval --perturb`` does a command: ``displace`` and ``add``
in picks, ``slip``, ``bin`` and ``add`` in places, ``noise`` in both; ``info``
carries the events (``perturbations``). ``world`` / ``axis`` make the scenes look as
``lcil eval --world`` does (the layouts and commands stay the seed's), and
``detector`` picks the detector that reads them (the hue one, or a trained one's
folder).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lcil.demos.rollout import LABELERS, DemoSettings, perform, plan_scene
from lcil.perception.scoring import match_detection
from lcil.scene.object_table import SLOT_FEATURES, SLOTS, slot_mask
from lcil.scene.sampler import SceneConfig
from lcil.scene.world import WorldConfig
from lcil.sim import checks
from lcil.scene.robot import JOINT_LOWER, JOINT_UPPER, MAX_OPENING
from lcil.sim.table_top import CameraConfig, TableTop


class SubTaskEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        subtask: str = "pick",
        obs_type: str = "pixels_agent_pos",
        image_height: int = 240,
        image_width: int = 320,
        split: str = "eval",
        object_table: str = "detector",
        labels: str = "varied",
        visual: str = "low",
        render_mode: str = "rgb_array",
        perturb: str | None = None,
        world: str = "thesis",
        axis: str | None = None,
        detector: str = "hue",
    ):
        if subtask not in ("pick", "place"):
            raise ValueError(f"subtask must be 'pick' or 'place'; got {subtask!r}")
        self.subtask_kind = subtask
        if perturb is not None:
            from lcil.sim.perturb import PERTURBATIONS, PerturbError

            if perturb not in PERTURBATIONS:
                raise PerturbError(f"unknown perturbation {perturb!r}; choose from {', '.join(PERTURBATIONS)}")
            if (perturb == "displace" and subtask != "pick") or (perturb in ("slip", "bin") and subtask != "place"):
                raise PerturbError(f"'{perturb}' acts during a {'pick' if perturb == 'displace' else 'place'}: "
                                   f"use LcilPick-v0 / LcilPlace-v0 accordingly, not a {subtask} env")
        self.perturb = perturb
        self.perturber = None
        self.obs_type = obs_type
        self.object_table_source = object_table
        self.render_mode = render_mode
        if detector != "hue":
            from lcil.perception.learned import CONFIG_FILE, WEIGHTS_FILE

            if not (Path(detector) / WEIGHTS_FILE).is_file() or not (Path(detector) / CONFIG_FILE).is_file():
                raise FileNotFoundError(f"detector {detector!r}: neither 'hue' nor a folder holding a trained detector "
                                        f"({WEIGHTS_FILE} and {CONFIG_FILE}; lcil train-detector makes one)")
        self.detector = detector
        scene = SceneConfig(world=WorldConfig.preset(world, axis))  # an unknown world or axis: SceneError naming it
        if object_table == "detector" and scene.world.shapes:
            _check_shapes_detector(detector, image_height, image_width)
        self.settings = DemoSettings(scene=scene, camera=CameraConfig(image_height, image_width), split=split,
                                     labels=labels, visual=visual)
        self.labeler = LABELERS[labels]
        obs = {
            "agent_pos": spaces.Box(-np.inf, np.inf, (8,), np.float32),
            "environment_state": spaces.Box(0.0, np.inf, (SLOTS * SLOT_FEATURES,), np.float32),
        }
        if obs_type == "pixels_agent_pos":
            obs["pixels"] = spaces.Dict({"top": spaces.Box(0, 255, (image_height, image_width, 3), np.uint8)})
        self.observation_space = spaces.Dict(obs)
        # 7 joint position targets within the Panda's limits + the hand's width target.
        low = np.append(JOINT_LOWER, 0.0).astype(np.float32)
        high = np.append(JOINT_UPPER, MAX_OPENING).astype(np.float32)
        self.action_space = spaces.Box(low, high, dtype=np.float32)
        self.sim: TableTop | None = None
        self.task_description = ""
        self.task = ""
        self._detector = None

    # -- episode set-up -------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        scene_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**31 - 1))
        rng = np.random.default_rng(np.random.SeedSequence([scene_seed, 7]))
        scene, command, subtasks, label_rng = plan_scene(scene_seed, self.settings)
        indices = [i for i, s in enumerate(subtasks) if s.action == self.subtask_kind]
        chosen = indices[int(rng.integers(len(indices)))]
        if self.sim is not None:
            self.sim.close()
        self.perturber, spares = self._perturber(scene_seed, subtasks[chosen], command, scene)
        self.sim = TableTop(scene, self.settings.camera, self.settings.fps, self.settings.visual, spare_cups=spares)
        pick_index = chosen if self.subtask_kind == "pick" else chosen - 1
        perform(self.sim, subtasks[:pick_index])  # the command so far, done by the expert
        self._table, self._slot_objects = self._object_table()
        if self.subtask_kind == "place":
            perform(self.sim, subtasks[pick_index : pick_index + 1])
        self.current = subtasks[chosen]
        self.held = subtasks[pick_index].target
        self.scene_seed, self.command = scene_seed, command.text
        self.task_description = self.labeler(self.current, label_rng)
        self.task = self.current.text
        # Slots the instruction's words fit: what attention should mark (thesis 4.1.3).
        self.target_mask = slot_mask(self._slot_objects, self.current.matches)
        if self.perturber is not None:
            self.perturber.start(self.current, self.sim)  # a bin moves here: after the table was taken
        info = {"is_success": False, "scene_seed": scene_seed, "command": command.text, "target_mask": self.target_mask}
        return self._observation(), info

    def _perturber(self, scene_seed: int, current, command, scene):
        """The episode's perturbation (its one sub-task is the target) and the spare cups it needs."""
        if self.perturb is None:
            return None, ()
        from lcil.sim.perturb import CommandFacts, Perturber, command_facts, spare_color

        whole = command_facts(command, scene)
        facts = CommandFacts(
            (current.action,), grows=whole.grows, grow_color=whole.grow_color, named_colors=whole.named_colors,
            covers_every_cup=whole.covers_every_cup, uncoloured=whole.uncoloured,
        )
        spare = spare_color(self.perturb, facts, scene, scene_seed)
        return Perturber(self.perturb, scene_seed, facts), ((spare,) if spare else ())

    def _object_table(self) -> tuple[np.ndarray, list[int | None]]:
        """The flat object table and, per filled slot, the scene object it shows."""
        truth, truth_objects = self.sim.object_table()
        table, slot_objects = truth, list(truth_objects)
        if self.object_table_source == "detector":
            from lcil.perception.select import scene_detector

            detector = scene_detector(self.detector, self.sim.calibration(), self.sim.scene.world)  # this scene's camera: a world may move it
            table, detections = detector.object_table(self.sim.render(), self.sim.depth() if detector.uses_depth else None)
            slot_objects = [match_detection(d, truth, truth_objects) for d in detections]
        return table.reshape(-1).astype(np.float32), slot_objects

    # -- stepping -------------------------------------------------------------------------------

    def _observation(self) -> dict:
        obs = {"agent_pos": self.sim.state(), "environment_state": self._table.copy()}
        if self.obs_type == "pixels_agent_pos":
            obs["pixels"] = {"top": self.sim.render()}
        return obs

    def step(self, action):
        action = np.asarray(action, dtype=np.float64).reshape(8)
        if self.perturber is not None:
            action = self.perturber.actuate(action, self.sim)
        self.sim.step(action)
        if self.perturber is not None:
            self.perturber.after_step(self.sim)
        success, failed = self._outcome()
        info = {"is_success": success}
        if self.perturber is not None:
            info["perturbations"] = [e.to_dict() for e in self.perturber.events]
        if failed:
            info["failure"] = failed
        return self._observation(), float(success), bool(success or failed), False, info

    def _outcome(self) -> tuple[bool, str | None]:
        """(succeeded, why it can no longer succeed) from the simulator's checks."""
        sim, objects = self.sim, self.sim.scene.objects
        if self.subtask_kind == "pick":
            cup = checks.held_cup(sim)
            if cup is None:
                return False, None
            if cup in self.current.matches:
                return True, None
            return False, f"lifted the {objects[cup].label}, which the words do not fit"
        if checks.place_failure(sim, self.held, self.current.target) is None:
            return True, None
        if checks.put_down_outside(sim, self.held, self.current.target):
            return False, f"the {objects[self.held].label} was put down outside the {objects[self.current.target].label}"
        return False, None

    def render(self):
        return self.sim.render() if self.sim is not None else None

    def close(self):
        if self.sim is not None:
            self.sim.close()
            self.sim = None


def _check_shapes_detector(detector: str, height: int, width: int) -> None:
    """A detector that can read the shapes axis at this image size, or a ValueError naming why not."""
    if detector == "hue":
        from lcil.perception.shape_cues import resolution_problem
        from lcil.sim.camera import top_camera

        coarse = resolution_problem(top_camera(height, width))
        if coarse:
            raise ValueError(f"images of {height}x{width} are too coarse for the hue detector to tell the shapes apart: {coarse}")
        return
    from lcil.perception.learned import knows_shapes

    if not knows_shapes(detector):
        raise ValueError(f"detector {detector!r} was trained on cups and bins only: the shapes axis needs the hue "
                         "detector or one trained with the shapes (lcil train-detector --shapes SHARE)")
