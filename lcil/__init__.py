"""lcil: language-conditioned imitation learning on LeRobot.

Subpackages and modules: ``objects`` / ``sampler`` / ``commands`` / ``object_table``
(plain data, no simulator), ``sim`` (MuJoCo scene), ``expert`` (scripted
demonstrator), ``cli`` (the ``lcil`` command).
"""

__version__ = "0.1.0"
