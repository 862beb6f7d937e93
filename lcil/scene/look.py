"""How one scene looks, as plain data: the values a world drew for it
(:mod:`lcil.scene.world` draws them, :mod:`lcil.sim.world` applies them).

Nothing here imports the rest of lcil, so the scene description
(:class:`lcil.scene.objects.SceneSpec`) can carry a look and read it back.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Lighting:
    azimuth_deg: float
    elevation_deg: float
    intensity: float
    kelvin: float
    shadows: bool

    @property
    def direction(self) -> tuple[float, float, float]:
        """The key light's direction of travel (towards the table)."""
        az, el = math.radians(self.azimuth_deg), math.radians(self.elevation_deg)
        return (-math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az), -math.sin(el))

    @property
    def rgb(self) -> tuple[float, float, float]:
        return kelvin_rgb(self.kelvin)


@dataclass(frozen=True)
class TableLook:
    rgb: tuple[float, float, float]
    texture: str  # one of TABLE_TEXTURES
    repeat: float  # texture tiles per metre


@dataclass(frozen=True)
class CameraJitter:
    dx: float = 0.0
    dy: float = 0.0
    dz: float = 0.0
    pitch_deg: float = 0.0  # about the image's horizontal axis: the view slides along the robot's reach
    roll_deg: float = 0.0  # about the image's vertical axis: the view slides sideways
    yaw_deg: float = 0.0  # about the view's axis: the image turns


@dataclass(frozen=True)
class Distractor:
    shape: str  # one of CLUTTER_SHAPES
    colour: str  # a colour name of COLORS, NEUTRAL_COLOURS or HELD_OUT_COLOURS
    rgb: tuple[float, float, float]
    x: float
    y: float
    yaw: float
    half_size: float  # footprint half-extent, metres
    height: float  # metres

    @property
    def reach(self) -> float:
        """Radius of a circle about (x, y) that holds the footprint at any yaw."""
        return self.half_size * (math.sqrt(2) if self.shape == "box" else 1.0) * (1.6 if self.shape in ("capsule", "ellipsoid") else 1.0)


@dataclass(frozen=True)
class WorldSpec:
    """One scene's look. None fields keep the thesis world's value."""

    preset: str
    axes: tuple[str, ...]
    lighting: Lighting | None = None
    table: TableLook | None = None
    camera: CameraJitter | None = None
    clutter: tuple[Distractor, ...] = ()
    shades: tuple[tuple[float, float, float], ...] = ()  # per scene object, in scene order
    unseen: tuple[str, ...] = ()  # "axis.parameter" names that took a held-out value

    def shade(self, index: int) -> tuple[float, float, float] | None:
        """The rgb scene object ``index`` is drawn in (None: its colour name's own, as
        for a cup added mid-command)."""
        return tuple(self.shades[index]) if index < len(self.shades) else None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["axes"], d["unseen"] = list(self.axes), list(self.unseen)
        d["clutter"] = [asdict(c) for c in self.clutter]
        d["shades"] = [list(s) for s in self.shades]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> WorldSpec:
        def tup(v):
            return tuple(v) if v is not None else None

        lighting = Lighting(**d["lighting"]) if d.get("lighting") else None
        table = TableLook(**{**d["table"], "rgb": tup(d["table"]["rgb"])}) if d.get("table") else None
        camera = CameraJitter(**d["camera"]) if d.get("camera") else None
        clutter = tuple(Distractor(**{**c, "rgb": tup(c["rgb"])}) for c in d.get("clutter", ()))
        return cls(d["preset"], tuple(d.get("axes", ())), lighting, table, camera, clutter,
                   tuple(tuple(s) for s in d.get("shades", ())), tuple(d.get("unseen", ())))


def kelvin_rgb(kelvin: float) -> tuple[float, float, float]:
    """A black body's colour at ``kelvin``, brightest channel 1 (a fit to the CIE
    curve, good to a few per cent from 1,000 to 40,000 K)."""
    t = kelvin / 100.0
    r = 255.0 if t <= 66 else 329.698727446 * (t - 60) ** -0.1332047592
    g = 99.4708025861 * math.log(t) - 161.1195681661 if t <= 66 else 288.1221695283 * (t - 60) ** -0.0755148492
    b = 255.0 if t >= 66 else (0.0 if t <= 19 else 138.5177312231 * math.log(t - 10) - 305.0447927307)
    rgb = np.clip([r, g, b], 0.0, 255.0)
    return tuple(float(round(v, 4)) for v in rgb / rgb.max())
