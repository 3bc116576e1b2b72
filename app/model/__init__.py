"""The leg's model: URDF and meshes generated from a leg file, or a user's own URDF.

Pure: numpy, trimesh and the standard library's XML. `write_model` writes
`<root>/urdf/antleg.urdf` and `<root>/assets/*.stl`; `resolve_urdf` says which URDF a viewer
should show for a leg file and how antleg's joint names map onto it; `Leg.joint_positions`
(`app.kinematics.joints`) gives every joint's value for given inputs.

Example:
    >>> from app.legfile import load_leg
    >>> files = resolve_urdf(load_leg())
    >>> files.urdf.name, files.generated
    ('antleg.urdf', True)
"""

from __future__ import annotations

from app.kinematics.joints import ACTUATED_JOINT_NAMES, JOINT_NAMES, MIMIC_JOINTS
from app.model.files import ModelError, ModelFiles, default_cache_dir, packaged_urdf, resolve_urdf
from app.model.meshes import COLOURS, LinkMesh, link_meshes
from app.model.urdf import CLOSURES, FOOT_LINK, ROOT_LINK, GeneratedFiles, urdf_text, write_model

__all__ = [
    "ACTUATED_JOINT_NAMES",
    "CLOSURES",
    "COLOURS",
    "FOOT_LINK",
    "JOINT_NAMES",
    "MIMIC_JOINTS",
    "ROOT_LINK",
    "GeneratedFiles",
    "LinkMesh",
    "ModelError",
    "ModelFiles",
    "default_cache_dir",
    "link_meshes",
    "packaged_urdf",
    "resolve_urdf",
    "urdf_text",
    "write_model",
]
