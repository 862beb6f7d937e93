"""The thesis world, pinned: a digest of what its scenes, commands, sub-tasks, paraphrases
and parses were before the shapes axis (computed at commit df65a19). A change that moves
any of them changes what `make record` writes and `make eval` scores, and must say so
(re-run make train + make eval, then update the digest here)."""

import hashlib
import json

from lcil.demos.rollout import DemoSettings, command_paraphrases, plan_scene
from lcil.language.parser import parse, spec_objects
from lcil.scene.commands import expand, satisfiable_commands
from lcil.scene.sampler import SceneConfig, sample_scene

DIGEST = "9417a1fabf05b191393f2333035cffb7"


def test_the_thesis_worlds_scenes_commands_and_words_are_as_they_were():
    h = hashlib.md5()
    for seed in range(60):
        for split in ("train", "eval"):
            scene = sample_scene(seed, SceneConfig(prefill=0.5 if seed % 2 else 0.0), split)
            h.update(json.dumps([(o.type, o.color, round(o.x, 12), round(o.y, 12), round(o.yaw, 12)) for o in scene.objects]).encode())
            for kind in ("sorting", "kitting"):
                for command in satisfiable_commands(scene, kind):
                    h.update(command.text.encode())
                    h.update(str([(s.text, s.target, s.matches) for s in expand(command, scene)]).encode())
    settings = DemoSettings()
    for seed in range(20):
        scene, command, _, _ = plan_scene(seed, settings)
        h.update(str(command_paraphrases(command, seed, "train")).encode())
        h.update(json.dumps([s.to_json() for s in parse(command.text, spec_objects(scene))]).encode())
    assert h.hexdigest() == DIGEST
