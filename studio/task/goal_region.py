"""The goal region of the task: one centre per object instance in the `palm_center` frame [m],
fixed and the same for every design.

Each centre is where the presets' scripted grasps hold that instance, for the grasp kind the
most presets keep (thumb-opposed kinds first on a tie): measured once with
`python scripts/goal_region.py` and written here, so the target never moves with the design.
Changing a centre is a new metric revision (`METRIC_REVISION`).
"""

from __future__ import annotations

__all__ = ["GOAL_CENTERS"]

GOAL_CENTERS: dict[str, tuple[float, float, float]] = {
    "barbell_0.75": (0.014, 0.1315, 0.0098),  # scissor: v3, v5, v6, v7
    "barbell_1": (0.0076, 0.016, 0.0569),  # wrap: v3, v5, v6, v7
    "barbell_1.25": (0.0039, 0.0062, 0.0441),  # wrap: v3, v5, v6, v7
    "board_0.75": (-0.0018, 0.1424, 0.0121),  # scissor: v3, v5, v6, v7
    "board_1": (-0.0034, 0.025, 0.056),  # wrap: v5, v6, v7
    "board_1.25": (-0.0005, 0.0119, 0.0511),  # wrap: v3, v5, v6, v7
    "cross3d_0.75": (-0.0014, 0.0155, 0.0412),  # wrap: v3, v5, v6, v7
    "cross3d_1": (-0.0012, 0.0121, 0.0391),  # wrap: v3, v5, v6, v7
    "cross3d_1.25": (0.0033, 0.0106, 0.0419),  # wrap: v3, v5, v6, v7
    "pen_0.75": (0.014, 0.1403, 0.0125),  # scissor: v3, v5
    "pen_1": (0.014, 0.1414, 0.0121),  # scissor: v3, v5, v6, v7
    "pen_1.25": (0.014, 0.14, 0.0125),  # scissor: v3, v5, v6, v7
    "ring_0.75": (-0.0, 0.1402, 0.0125),  # scissor: v3, v5
    "ring_1": (-0.0018, 0.1426, 0.013),  # scissor: v3, v5, v6, v7
    "ring_1.25": (-0.0043, 0.0148, 0.0672),  # wrap: v5, v6, v7
    "sphere_0.75": (0.0104, 0.0142, 0.0866),  # pinch: v3, v5, v6, v7
    "sphere_1": (0.0007, 0.0013, 0.0419),  # wrap: v3, v5, v6, v7
    "sphere_1.25": (0.0059, 0.0031, 0.048),  # wrap: v3, v5, v6, v7
}
