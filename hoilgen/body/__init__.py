"""Body models: SMPL / SMPL-H / SMPL-X files and the built-in open body, posed by numpy LBS.

``load_body_model("open")`` gives the open default body; ``load_body_model(path, gender,
family)`` a user's SMPL-family file or folder. Pose helpers (rotations, forward kinematics,
joint limits, named poses, interacting regions) are in :mod:`hoilgen.body.pose`; pictures of
posed bodies in :mod:`hoilgen.body.preview` (imports matplotlib, so it is not imported here).
"""

from hoilgen.body.model import BodyModel, BodyOutput, hand_pose_from_pca, load_body_model

__all__ = ["BodyModel", "BodyOutput", "hand_pose_from_pca", "load_body_model"]
