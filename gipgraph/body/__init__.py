"""Body model: SMPL forward kinematics (smplx), the generated stand-in model, sensor placement."""

from gipgraph.body.model import BodyModel, BodyState, load_body_model

__all__ = ["BodyModel", "BodyState", "load_body_model"]
