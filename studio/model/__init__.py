"""The MuJoCo model of a design: the mounted hand (MjSpec), its classes, the benchmark objects,
the task scene, MJCF export and the grasp poses of a hand on an object [m].

MuJoCo loads on first access; import the submodules by name.
"""

from __future__ import annotations
