"""Body kinematics: rotations, the 22-joint skeleton, forward kinematics, body models."""
from primal.body.kinematics import forward_kinematics
from primal.body.models import BodyModel, MannequinBody, SmplxBody, make_body

__all__ = ["BodyModel", "MannequinBody", "SmplxBody", "forward_kinematics", "make_body"]
