"""The goal region of level `poses`: one centre per object instance and goal pose in the
`palm_center` frame [m], fixed and the same for every design.

Each centre is where the presets' goal-pose grasps (`studio.policies.scripted.pose_grasps`)
hold that instance for that pose: the median over the presets whose grasp held it in the
pose (the comment names them; "none in the pose": no preset's script reaches the pose, and
the centre is where their nearest grasp holds it). Measured once with
`python scripts/pose_goals.py` and written here, so the target never moves with the design.
Changing a centre is a new metric revision (`METRIC_REVISION`).
"""

from __future__ import annotations

__all__ = ["POSE_CENTERS"]

POSE_CENTERS: dict[tuple[str, str], tuple[float, float, float]] = {
    ("barbell_0.75", "horizontal"): (0.0186, 0.0277, 0.0822),  # v3, v5
    ("barbell_0.75", "tilt45"): (0.014, 0.1318, 0.01),  # v3, v5, v6, v7
    ("barbell_0.75", "cigarette"): (0.014, 0.1322, 0.009),  # v3, v5, v6, v7
    ("barbell_0.75", "vertical"): (0.014, 0.1297, 0.0104),  # v3, v5, v6, v7 (none in the pose)
    ("barbell_1", "horizontal"): (0.0034, 0.0213, 0.0571),  # v3, v5, v6, v7
    ("barbell_1", "tilt45"): (0.014, 0.1263, 0.0111),  # v3, v5, v6, v7
    ("barbell_1", "cigarette"): (0.014, 0.129, 0.009),  # v3, v5, v6, v7
    ("barbell_1", "vertical"): (0.014, 0.1212, 0.0112),  # v3, v5, v6, v7 (none in the pose)
    ("barbell_1.25", "horizontal"): (0.005, 0.0062, 0.0437),  # v3, v5, v6, v7
    ("barbell_1.25", "tilt45"): (0.014, 0.1206, 0.0126),  # v3, v5, v6, v7
    ("barbell_1.25", "cigarette"): (0.014, 0.125, 0.009),  # v3, v5, v6, v7
    ("barbell_1.25", "vertical"): (0.014, 0.1159, 0.0131),  # v5
    ("board_0.75", "horizontal"): (-0.0, 0.1399, 0.0125),  # v3, v5
    ("board_0.75", "tilt45"): (-0.0018, 0.1454, 0.0121),  # v3, v5, v6, v7
    ("board_0.75", "cigarette"): (0.0092, 0.0774, 0.0609),  # v3, v5, v6, v7 (none in the pose)
    ("board_0.75", "vertical"): (0.0095, 0.0777, 0.0609),  # v3, v5, v6, v7
    ("board_1", "horizontal"): (-0.0018, 0.1401, 0.009),  # v3, v5, v6, v7
    ("board_1", "tilt45"): (-0.0017, 0.1433, 0.0129),  # v3, v5, v6, v7
    ("board_1", "cigarette"): (0.0018, 0.0041, 0.0725),  # v3, v5, v6, v7 (none in the pose)
    ("board_1", "vertical"): (0.0145, 0.0101, 0.1066),  # v3, v5, v6, v7
    ("board_1.25", "horizontal"): (-0.0018, 0.1401, 0.009),  # v3, v5, v6, v7
    ("board_1.25", "tilt45"): (0.0, 0.1413, 0.0225),  # v3, v5
    ("board_1.25", "cigarette"): (0.0088, 0.0104, 0.0504),  # v3, v5, v6, v7 (none in the pose)
    ("board_1.25", "vertical"): (0.0125, 0.0103, 0.1047),  # v3, v5, v6, v7
    ("cross3d_0.75", "horizontal"): (-0.0018, 0.1275, 0.009),  # v3, v5, v6, v7
    ("cross3d_0.75", "tilt45"): (-0.0017, 0.1254, 0.0096),  # v3, v5, v6, v7
    ("cross3d_0.75", "cigarette"): (-0.0018, 0.1275, 0.009),  # v3, v5, v6, v7
    ("cross3d_0.75", "vertical"): (-0.0018, 0.1275, 0.009),  # v3, v5, v6, v7
    ("cross3d_1", "horizontal"): (-0.0018, 0.123, 0.009),  # v3, v5, v6, v7
    ("cross3d_1", "tilt45"): (-0.0018, 0.1189, 0.0098),  # v3, v5, v6, v7
    ("cross3d_1", "cigarette"): (-0.0018, 0.123, 0.009),  # v3, v5, v6, v7
    ("cross3d_1", "vertical"): (-0.0018, 0.123, 0.009),  # v3, v5, v6, v7
    ("cross3d_1.25", "horizontal"): (-0.0018, 0.1177, 0.009),  # v3, v5, v6, v7
    ("cross3d_1.25", "tilt45"): (-0.0018, 0.1114, 0.0101),  # v3, v5, v6, v7
    ("cross3d_1.25", "cigarette"): (-0.0018, 0.1177, 0.009),  # v3, v5, v6, v7
    ("cross3d_1.25", "vertical"): (-0.0018, 0.1177, 0.009),  # v3, v5, v6, v7
    ("pen_0.75", "horizontal"): (0.014, 0.1493, 0.0152),  # v3, v5, v6 (none in the pose)
    ("pen_0.75", "tilt45"): (0.014, 0.1395, 0.0168),  # v3
    ("pen_0.75", "cigarette"): (0.014, 0.1403, 0.0125),  # v3, v5
    ("pen_0.75", "vertical"): (0.014, 0.1509, 0.014),  # v5, v6
    ("pen_1", "horizontal"): (0.014, 0.1442, 0.0122),  # v3, v5, v6, v7 (none in the pose)
    ("pen_1", "tilt45"): (0.014, 0.1442, 0.0121),  # v3, v5, v6, v7
    ("pen_1", "cigarette"): (0.014, 0.1384, 0.0125),  # v3, v5
    ("pen_1", "vertical"): (0.014, 0.1464, 0.0132),  # v5, v6, v7
    ("pen_1.25", "horizontal"): (0.0221, 0.0112, 0.1045),  # v3
    ("pen_1.25", "tilt45"): (0.014, 0.1421, 0.0125),  # v3, v5, v6, v7
    ("pen_1.25", "cigarette"): (0.014, 0.1576, 0.009),  # v3, v5, v6, v7
    ("pen_1.25", "vertical"): (0.014, 0.1433, 0.0136),  # v5, v6, v7
    ("ring_0.75", "horizontal"): (-0.0, 0.1402, 0.0125),  # v3, v5
    ("ring_0.75", "tilt45"): (0.0, 0.1442, 0.0138),  # v3, v5
    ("ring_0.75", "cigarette"): (0.0, 0.1438, 0.0139),  # v3, v5 (none in the pose)
    ("ring_0.75", "vertical"): (0.0, 0.1438, 0.0139),  # v3, v5 (none in the pose)
    ("ring_1", "horizontal"): (0.0, 0.1393, 0.0124),  # v3, v5
    ("ring_1", "tilt45"): (-0.0018, 0.1457, 0.013),  # v3, v5, v6, v7
    ("ring_1", "cigarette"): (0.0088, 0.0774, 0.0608),  # v3, v5, v6, v7 (none in the pose)
    ("ring_1", "vertical"): (-0.0017, 0.1471, 0.0153),  # v3, v5, v6, v7
    ("ring_1.25", "horizontal"): (-0.0, 0.0773, 0.0414),  # v3, v5, v6, v7
    ("ring_1.25", "tilt45"): (-0.0018, 0.1432, 0.0126),  # v3, v5, v6, v7
    ("ring_1.25", "cigarette"): (-0.0035, 0.0115, 0.0631),  # v3, v5, v6, v7 (none in the pose)
    ("ring_1.25", "vertical"): (0.0093, 0.0755, 0.0603),  # v3, v5, v6, v7
    ("sphere_0.75", "horizontal"): (-0.0018, 0.1209, 0.0103),  # v3, v5, v6, v7
    ("sphere_0.75", "tilt45"): (-0.0018, 0.1209, 0.0103),  # v3, v5, v6, v7
    ("sphere_0.75", "cigarette"): (-0.0018, 0.1209, 0.0103),  # v3, v5, v6, v7
    ("sphere_0.75", "vertical"): (-0.0018, 0.1209, 0.0103),  # v3, v5, v6, v7
    ("sphere_1", "horizontal"): (-0.0018, 0.1136, 0.0105),  # v3, v5, v6, v7
    ("sphere_1", "tilt45"): (-0.0018, 0.1136, 0.0105),  # v3, v5, v6, v7
    ("sphere_1", "cigarette"): (-0.0018, 0.1136, 0.0105),  # v3, v5, v6, v7
    ("sphere_1", "vertical"): (-0.0018, 0.1136, 0.0105),  # v3, v5, v6, v7
    ("sphere_1.25", "horizontal"): (-0.0018, 0.1065, 0.0129),  # v3, v5, v6, v7
    ("sphere_1.25", "tilt45"): (-0.0018, 0.1065, 0.0129),  # v3, v5, v6, v7
    ("sphere_1.25", "cigarette"): (-0.0018, 0.1065, 0.0129),  # v3, v5, v6, v7
    ("sphere_1.25", "vertical"): (-0.0018, 0.1065, 0.0129),  # v3, v5, v6, v7
}
