"""``lcil train-detector``: the learned detector's recipe (:mod:`lcil.perception.learned`).

Training images come from the simulator, which labels every pixel itself
(:meth:`lcil.sim.table_top.TableTop.segmentation`): training-split scenes in the
varied world (every axis; held-out values never drawn) and in the thesis world, with
cups already standing in bins (``prefill``: the label a cup in a bin must keep) and,
for one frame of every scene, the arm posed over the table (the runner looks mid-motion
when recovery is on). Distractors, the table and the arm are background. Images are
stored at the network's input size (the camera image shrunk by its scale).

The network trains on crops, half of them centred on an object or a distractor (most
of a frame is table), with the frame's brightness, colour temperature and colour
balance jittered as far as the lights the training split never draws (dimmer, warmer),
part of a crop shadowed (a low light's long shadows are held out), the table's and the
distractors' hues turned (the held-out tables are cool tints, the held-out distractors
in-between hues), and some cups made solid (their opening filled with the rim's colour)
and labelled distractors, so that a cup is told by its opening and not by being round
and coloured. The loss is class-weighted cross-entropy (objects are a few per cent of
the pixels) with distractor pixels weighted as the hard negatives they are: a red ball
must not read as a red cup. Adam with a one-cycle
schedule; weights go to ``<out>/detector.pt`` beside ``detector.json``, outside git
like the policy's. The rendered frames are kept in ``<out>/frames.npz`` so a second
fit (other steps, other width) need not render them again (``--frames``).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

THESIS_SHARE = 0.2  # of the scenes: the thesis world, exactly as evaluated
PREFILL = 0.5  # a bin starts with 1-3 cups in it half the time
DISTRACTOR = 255  # stored label of a distractor's pixels: background, weighted
FRAMES_FILE = "frames.npz"
SOLID_MIN_OPENING = 0.15  # of a cup's pixels: a smaller opening is not filled
FAINT_OPENING = (0.3, 0.8)  # how far a faint opening is brightened towards the rim


@dataclass(frozen=True)
class DetectorRecipe:
    scenes: int = 1000  # training scenes; two frames each (arm at home, arm over the table)
    # Of the scenes: the share that also hold the shapes axis's objects (blocks, cylinders,
    # small cups, both bin sizes) under the varied world's looks, and the network then
    # labels every type (25 classes). 0 (the default): cups and bins only (13 classes),
    # the recipe the look axes' figures were measured with: a detector that knows blocks
    # and cylinders also takes clutter's boxes and cylinders for them (65 false
    # positives against 21 under clutter, BENCHMARKS.md). For the shapes axis:
    # ``--shapes 0.3 --scenes 1400`` (as many look-only scenes as the default, 980).
    shapes: float = 0.0
    first_seed: int = 100_000  # training-split seeds, far from the recorder's
    steps: int = 14000
    batch_size: int = 16
    crop: int = 64  # crop side at the network's input size
    lr: float = 3e-3
    hard_negative: float = 6.0  # loss weight of a distractor pixel against the table's 1
    focus: float = 0.5  # share of crops centred on an object or distractor pixel
    recolour: float = 0.5  # share of crops whose distractors take another hue
    # Share of crops whose cups are made solid (their cavity filled with the rim's colour)
    # and labelled as distractors: a cup is told by its opening, and a round, cup-sized
    # distractor with a flat top (the clutter's held-out standing cylinders) is no cup.
    solid_cups: float = 0.25
    # Share of crops whose cups' openings are brightened part of the way to the rim (the
    # cups stay cups): under a low light the inner wall is lit and the opening faint.
    # Tried at 0.3 and not adopted: 0.3 % more found under light, a quarter more false
    # positives under clutter (BENCHMARKS.md, "Two recipes tried").
    faint_openings: float = 0.0
    # Share of crops whose background (the table, the arm) takes another hue: the training
    # tables are warm (woods, beiges, greys), the held-out ones cool tints.
    recolour_table: float = 0.3
    brightness: tuple[float, float] = (0.45, 1.35)  # a crop's gain, drawn log-uniform
    # Share of crops darkened in part, as a shadow darkens what lies in it: a low light
    # (held out) casts long shadows across cups and bins that the training lights do not.
    shadows: float = 0.5
    width: int = 16
    scale: int = 2
    image_height: int = 240
    image_width: int = 320
    workers: int = 1
    seed: int = 0


def _scene_frames(job) -> tuple[np.ndarray, np.ndarray]:
    """Two frames of one training scene at the network's input size: (2, h, w, 3) uint8
    images and (2, h, w) uint8 class maps."""
    import cv2

    from lcil.perception.learned import class_map
    from lcil.scene.sampler import SceneConfig, sample_scene
    from lcil.scene.world import LOOK_AXES, WorldConfig
    from lcil.sim.table_top import CameraConfig, TableTop

    seed, recipe = job
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
    world = WorldConfig() if rng.random() < THESIS_SHARE else WorldConfig("varied", LOOK_AXES)
    # Its own stream: with no shapes share the frames are the recipe before's.
    if recipe.shapes > 0 and world.name == "varied" and np.random.default_rng([seed, 8]).random() < recipe.shapes / (1 - THESIS_SHARE):
        world = WorldConfig("varied", (*world.axes, "shapes"))
    scene = sample_scene(seed, SceneConfig(prefill=PREFILL, world=world), split="train")
    sim = TableTop(scene, CameraConfig(recipe.image_height, recipe.image_width))
    try:
        ids = {i: o.class_id for i, o in enumerate(scene.objects)}
        images, labels = [], []
        for pose in range(2):
            if pose:  # the hand over a random point of the table, 8-35 cm up
                _pose_arm(sim, rng)
            image, seg = sim.render(), sim.segmentation()
            s = recipe.scale
            images.append(cv2.resize(image, (image.shape[1] // s, image.shape[0] // s), interpolation=cv2.INTER_AREA))
            labels.append(class_map(seg, ids, DISTRACTOR)[s // 2 :: s, s // 2 :: s].astype(np.uint8))
        return np.stack(images), np.stack(labels)
    finally:
        sim.close()


def _pose_arm(sim, rng) -> None:
    """Put the hand over a random table point (a few tries: not every yaw is reachable)."""
    import mujoco

    from lcil.scene.robot import NATURAL_YAW_OFFSET
    from lcil.sim.ik import IKError, gripper_down

    for _ in range(8):
        tcp = np.array([rng.uniform(0.3, 0.68), rng.uniform(-0.3, 0.3), rng.uniform(0.08, 0.35)])
        try:
            q = sim.ik.solve(tcp, gripper_down(NATURAL_YAW_OFFSET + float(rng.uniform(-1.2, 1.2))), sim.home_q)
        except IKError:
            continue
        sim.data.qpos[sim._arm_qpos] = q
        mujoco.mj_forward(sim.model, sim.data)
        return


RENDER_FIELDS = ("scenes", "first_seed", "scale", "image_height", "image_width", "shapes")


def make_data(recipe: DetectorRecipe, progress: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Render the training set: (N, h, w, 3) uint8 images and (N, h, w) uint8 class maps
    (``DISTRACTOR`` where a distractor shows)."""
    from tqdm import tqdm

    jobs = [(recipe.first_seed + k, recipe) for k in range(recipe.scenes)]
    bar = tqdm(total=len(jobs), unit="scene", desc="rendering", disable=not progress)
    out = {}
    if recipe.workers <= 1:
        for job in jobs:
            out[job[0]] = _scene_frames(job)
            bar.update()
    else:
        from lcil.parallel.processes import imap_unordered

        for seed, result in imap_unordered(_seeded_frames, jobs, recipe.workers, chunksize=8):
            out[seed] = result
            bar.update()
    bar.close()
    ordered = [out[seed] for seed, _ in jobs]  # seed order, whatever order the workers finished in
    return np.concatenate([i for i, _ in ordered]), np.concatenate([lab for _, lab in ordered])


def _seeded_frames(job):
    return job[0], _scene_frames(job)


def _render_key(recipe: DetectorRecipe) -> dict:
    """The settings frames are rendered for: frames saved under other ones do not serve
    (no shapes share: the key frames carried before the share existed)."""
    return {f: getattr(recipe, f) for f in RENDER_FIELDS if f != "shapes" or recipe.shapes > 0}


def save_frames(path: Path, images: np.ndarray, labels: np.ndarray, recipe: DetectorRecipe) -> None:
    np.savez(path, images=images, labels=labels, key=np.array(json.dumps(_render_key(recipe), sort_keys=True)))


def check_frames(path: Path, recipe: DetectorRecipe) -> None:
    """A ValueError naming what differs when ``path`` holds frames rendered for other
    settings (reads only the stored key, not the frames)."""
    with np.load(path) as saved:
        key = json.loads(str(saved["key"]))
    differ = {f: (key.get(f), v) for f, v in _render_key(recipe).items() if key.get(f) != v}
    if differ:
        raise ValueError(f"{path} was rendered for other settings: " +
                         ", ".join(f"{f} {a} (wanted {b})" for f, (a, b) in differ.items()))


def load_frames(path: Path, recipe: DetectorRecipe) -> tuple[np.ndarray, np.ndarray]:
    """Frames rendered before for the same scenes and image size (or a ValueError naming
    what differs)."""
    check_frames(path, recipe)
    with np.load(path) as saved:
        return saved["images"], saved["labels"]


def class_weights(labels: np.ndarray, classes: int) -> np.ndarray:
    """Inverse square-root frequency, background 1 (every class present at least once
    counts; distractor pixels count as background)."""
    counts = np.bincount(labels.ravel(), minlength=256)[:256].astype(np.float64)
    counts[0] += counts[DISTRACTOR]
    counts = counts[:classes]
    weights = np.where(counts > 0, np.sqrt(counts[0] / np.maximum(counts, 1)), 1.0)
    return (weights / weights[0]).astype(np.float32)


def _crops(images, labels, size: int, batch: int, rng, focus: float = 0.0):
    """``batch`` crops; a ``focus`` share of them centred on a random object or
    distractor pixel of their frame (clipped to the frame)."""
    n, h, w = labels.shape
    idx = rng.integers(n, size=batch)
    ys, xs = rng.integers(0, h - size + 1, size=batch), rng.integers(0, w - size + 1, size=batch)
    for k in np.flatnonzero(rng.random(batch) < focus):
        py, px = np.nonzero(labels[idx[k]])
        if len(py):
            j = rng.integers(len(py))
            ys[k] = np.clip(py[j] - size // 2, 0, h - size)
            xs[k] = np.clip(px[j] - size // 2, 0, w - size)
    img = np.stack([images[i, y : y + size, x : x + size] for i, y, x in zip(idx, ys, xs)])
    lab = np.stack([labels[i, y : y + size, x : x + size] for i, y, x in zip(idx, ys, xs)])
    return img, lab


def _photometric(x, rng, brightness: tuple[float, float]):
    """Each crop's brightness (a gain drawn log-uniform in ``brightness``), colour
    temperature and colour balance (x0.92-1.08 per channel) jittered, on inputs in [-1,
    1]. The temperature gain (red x(1 + 0.25 t), blue x(1 - 0.35 t), t in [-1, 1]) reaches
    past the training lights' colours, as far as a 3,000 K lamp shifts them; the gain
    as far down as a dim lamp low over the table takes a lit surface (held out: 0.55 of
    the light at 35 degrees against the training split's 0.75 at 50 or more), since the
    held-out lights are warmer and dimmer than any the training scenes draw."""
    import torch

    n = x.shape[0]
    t = rng.uniform(-1.0, 1.0, size=n)
    temperature = np.stack([1 + 0.25 * t, np.ones(n), 1 - 0.35 * t], axis=1)
    level = np.exp(rng.uniform(np.log(brightness[0]), np.log(brightness[1]), size=(n, 1)))
    gain = level * rng.uniform(0.92, 1.08, size=(n, 3)) * temperature
    gain = torch.from_numpy(gain.astype(np.float32))[:, :, None, None]
    return ((x + 1.0) * gain - 1.0).clamp(-1.0, 1.0)


def _shadows(x, rng, share: float):
    """In a ``share`` of the crops (inputs in [-1, 1]), darken a random part: a half-plane
    or an ellipse, to 0.35-0.75 of its brightness, its edge softened over a pixel or two."""
    import cv2
    import torch

    n, _, h, w = x.shape
    pick = np.flatnonzero(rng.random(n) < share)
    if not len(pick):
        return x
    x = x.clone()
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    for k in pick:
        if rng.random() < 0.5:
            angle = rng.uniform(0, 2 * np.pi)
            cy, cx = rng.uniform(0, h), rng.uniform(0, w)
            mask = ((xx - cx) * np.cos(angle) + (yy - cy) * np.sin(angle) > 0).astype(np.float32)
        else:
            mask = np.zeros((h, w), np.float32)
            axes = (int(rng.integers(3, max(4, w // 2))), int(rng.integers(3, max(4, h // 2))))
            cv2.ellipse(mask, (int(rng.integers(w)), int(rng.integers(h))), axes, float(rng.uniform(0, 180)), 0, 360, 1.0, -1)
        mask = cv2.GaussianBlur(mask, (0, 0), float(rng.uniform(0.5, 1.5)))
        factor = 1.0 - (1.0 - float(rng.uniform(0.35, 0.75))) * torch.from_numpy(mask)
        x[k] = ((x[k] + 1.0) * factor[None] - 1.0).clamp(-1.0, 1.0)
    return x


def _fill_openings(images: np.ndarray, labels: np.ndarray, rng, solid: float, faint: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Change what a crop's cups show of their openings ((N, h, w, 3) uint8, (N, h, w)
    class maps). In a ``solid`` share of the crops each cup's opening is filled with its
    rim's colour and the cup labelled a distractor: what the camera would see of a solid
    cylinder of that size and colour. In a further ``faint`` share the opening
    is only brightened towards the rim (a :data:`FAINT_OPENING` part of the way) and the
    cup stays a cup: a light low over the table lights the inner wall, and a cup's
    opening then shows as a faint crescent, not the dark one the training lights give
    (the held-out lights' misses; tried, BENCHMARKS.md "Two recipes tried").

    The opening is the cup's shaded pixels (under the shape cues' WALL_SHADE of its lit
    ones' brightness) off its outline's edge, where the inner wall shows; the side wall
    the camera sees outside the rim is kept. Cups whose opening shows too little to
    tell (:data:`SOLID_MIN_OPENING`) are left as they are."""
    import cv2

    from lcil.perception.learned import CUP_IDS
    from lcil.perception.shape_cues import WALL_SHADE

    u = rng.random(len(images))
    fill = (u < solid).astype(np.float64)
    if faint > 0:  # its own draws only when asked for: without, the crops are the recipe's before it
        brighten = (u >= solid) & (u < solid + faint)
        fill[brighten] = rng.uniform(*FAINT_OPENING, size=int(brighten.sum()))
    pick = np.flatnonzero(fill > 0)
    if not len(pick):
        return images, labels
    images, labels = images.copy(), labels.copy()
    for k in pick:
        mask = np.isin(labels[k], CUP_IDS).astype(np.uint8)
        n, comp = cv2.connectedComponents(mask, connectivity=8)
        value = images[k].max(axis=2).astype(np.float32)
        for j in range(1, n):
            part = comp == j
            lit = float(np.percentile(value[part], 90))
            inside = cv2.erode(part.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
            opening = inside & (value < WALL_SHADE * lit)
            rim = part & (value >= WALL_SHADE * lit)
            if opening.sum() < SOLID_MIN_OPENING * part.sum() or not rim.any():
                continue  # an opening too small to tell (a cup seen edge-on): a solid one would look the same
            shown = images[k][opening].astype(np.float32)
            images[k][opening] = np.round(shown + fill[k] * (np.median(images[k][rim], axis=0) - shown)).astype(np.uint8)
            if fill[k] == 1.0:
                labels[k][part] = DISTRACTOR
    return images, labels


def _recolour(x, hard, rng, share: float):
    """In a ``share`` of the crops, turn the pixels of ``hard`` ((N, h, w) bool) to another
    hue (a rotation about the grey axis) and saturation. Distractors: one is background
    whatever its colour, so the network must tell it by its shape, not by a hue the
    training scenes happen to give distractors. The background: the table is background
    whatever its tint. Objects keep their colours (their class)."""
    import torch

    n = x.shape[0]
    pick = np.flatnonzero(rng.random(n) < share)
    if not len(pick):
        return x
    x = x.clone()
    axis = np.ones(3) / np.sqrt(3.0)
    cross = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    for k in pick:
        angle = rng.uniform(0, 2 * np.pi)
        turn = np.eye(3) * np.cos(angle) + np.sin(angle) * cross + (1 - np.cos(angle)) * np.outer(axis, axis)
        rgb = (x[k] + 1.0) / 2.0  # (3, h, w) in [0, 1]
        grey = rgb.mean(0, keepdim=True)
        turned = torch.einsum("ij,jhw->ihw", torch.from_numpy(turn.astype(np.float32)), rgb - grey)
        turned = (grey + turned * float(rng.uniform(0.6, 1.4))).clamp(0.0, 1.0) * 2.0 - 1.0
        mask = hard[k][None].expand_as(turned)
        x[k] = torch.where(mask, turned, x[k])
    return x


def recipe_classes(recipe: DetectorRecipe) -> int:
    """The classes the recipe's network labels: every type's with a shapes share, else
    the thesis's cups and bins."""
    from lcil.perception.learned import CLASSES, THESIS_CLASSES

    return CLASSES if recipe.shapes > 0 else THESIS_CLASSES


def fit(images: np.ndarray, labels: np.ndarray, recipe: DetectorRecipe, log=print):
    """Train a PixelNet on the rendered set; returns the model and its per-step losses."""
    import torch

    from lcil.perception.learned import NetConfig, PixelNet, to_input

    torch.manual_seed(recipe.seed)
    rng = np.random.default_rng(recipe.seed)
    classes = recipe_classes(recipe)
    model = PixelNet(NetConfig(recipe.width, recipe.scale, classes)).train()
    opt = torch.optim.Adam(model.parameters(), lr=recipe.lr)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=recipe.lr, total_steps=recipe.steps, pct_start=0.1)
    weights = torch.from_numpy(class_weights(labels, classes))
    losses, started = [], time.time()
    for step in range(recipe.steps):
        img, lab = _crops(images, labels, min(recipe.crop, labels.shape[1], labels.shape[2]), recipe.batch_size, rng,
                          recipe.focus)
        if rng.random() < 0.5:  # the view mirrored: layouts have no handedness
            img, lab = img[:, :, ::-1], lab[:, :, ::-1]
        img, lab = _fill_openings(np.ascontiguousarray(img), np.ascontiguousarray(lab), rng, recipe.solid_cups,
                                  recipe.faint_openings)
        lab = torch.from_numpy(lab).long()
        hard = lab == DISTRACTOR
        x = _recolour(to_input(img, 1), hard, rng, recipe.recolour)  # already at the input size
        x = _recolour(x, lab == 0, rng, recipe.recolour_table)
        x = _shadows(x, rng, recipe.shadows)
        x = _photometric(x, rng, recipe.brightness)
        target = lab.masked_fill(hard, 0)
        pixel_weight = weights[target] * torch.where(hard, recipe.hard_negative, 1.0)
        per_pixel = torch.nn.functional.cross_entropy(model(x), target, reduction="none")
        loss = (per_pixel * pixel_weight).sum() / pixel_weight.sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(float(loss.detach()))
        if log and (step + 1) % max(1, recipe.steps // 10) == 0:
            log(f"step {step + 1}/{recipe.steps}: loss {np.mean(losses[-50:]):.4f} ({time.time() - started:.0f} s)")
    return model.eval(), losses


def train_detector(recipe: DetectorRecipe, out: Path, progress: bool = True, frames: Path | None = None) -> Path:
    """Render (or load ``frames``, or ``<out>/frames.npz`` left by an earlier run), train
    and save; returns the folder holding the detector."""
    import torch

    from lcil.perception.learned import CONFIG_FILE, WEIGHTS_FILE, NetConfig

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(max(1, os.cpu_count() or 1))
    t0 = time.time()
    cached = Path(frames) if frames is not None else out / FRAMES_FILE
    if cached.is_file():
        images, labels = load_frames(cached, recipe)
        if progress:
            print(f"frames from {cached} ({len(images)} images)")
    elif frames is not None:
        raise FileNotFoundError(f"{frames}: no rendered frames there")
    else:
        images, labels = make_data(recipe, progress)
        save_frames(cached, images, labels, recipe)
    t1 = time.time()
    model, losses = fit(images, labels, recipe, log=print if progress else None)
    t2 = time.time()
    torch.save(model.state_dict(), out / WEIGHTS_FILE)
    meta = {**NetConfig(recipe.width, recipe.scale, recipe_classes(recipe)).to_dict(), "recipe": asdict(recipe), "images": int(len(images)),
            "frames": str(cached), "render_seconds": round(t1 - t0, 1), "train_seconds": round(t2 - t1, 1),
            "final_loss": round(float(np.mean(losses[-50:])), 5)}
    (out / CONFIG_FILE).write_text(json.dumps(meta, indent=2))
    return out
