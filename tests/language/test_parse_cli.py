"""`lcil parse` and `lcil setup` from the command line."""

import json
import subprocess
import sys
from pathlib import Path

LCIL = str(Path(sys.executable).parent / "lcil")


def run(*args):
    return subprocess.run([LCIL, *args], capture_output=True, text=True, timeout=120)


def test_parse_prints_the_design_json(tmp_path):
    scene = tmp_path / "scene.json"
    scene.write_text(
        json.dumps(
            {"objects": [{"type": "cup", "color": "red"}, {"type": "cup", "color": "blue"}, {"type": "cup", "color": "blue"}, {"type": "bin", "color": "green", "bbox": [0.1, 0.1, 0.3, 0.3]}]}
        )
    )
    proc = run("parse", "put two blue cups and one red cup in the green bin", "--scene", str(scene))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert [s["action"] for s in out["subtasks"]] == ["pick", "place"] * 3
    assert out["subtasks"][0]["object"] == {"type": "cup", "color": "blue"}
    assert out["subtasks"][0]["text"] == "pick up the blue cup"
    assert out["subtasks"][1] == {
        "action": "place",
        "object": {"type": "bin", "color": "green"},
        "text": "place it in the green bin",
        "target": 3,
        "matches": [3],
    }
    proc = run("parse", "put the cup in the bin", "--scene", str(scene))
    assert json.loads(proc.stdout)["subtasks"][0]["object"] == {"type": "cup", "color": None}


def test_parse_errors_are_one_line_and_exit_2(tmp_path):
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"objects": [{"type": "cup", "color": "blue"}, {"type": "bin", "color": "green"}]}))
    for command, word in [
        ("put the blue cup", "'cup'"),
        ("put two blue cups in the green bin", "two blue cups"),
        ("put the blue cup in the red bin", "red bin"),
    ]:
        proc = run("parse", command, "--scene", str(scene))
        assert proc.returncode == 2
        assert proc.stdout == ""
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and word in lines[0], proc.stderr
    proc = run("parse", "put the blue cup in the green bin", "--scene", str(tmp_path / "missing.json"))
    assert proc.returncode == 2 and "cannot read scene file" in proc.stderr


def test_parse_imports_no_simulator():
    code = (
        "import sys, lcil.language.parser, lcil.language.vectors, lcil.language.generator;"
        "print([m for m in ('mujoco', 'dm_control', 'torch', 'lerobot') if m in sys.modules])"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.stdout.strip() == "[]"
