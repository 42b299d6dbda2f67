"""The open data set: an Anny body kit (identities, pose sets, benchmark manifest) and its posing code.

`body` (load a kit, pose it with torch FK + LBS) needs only torch, numpy and safetensors; `export`,
`poses`, `identities` and `render` build the kit and need `anny`.
"""

from .body import BodyKit, rotvec_to_matrix

__all__ = ["BodyKit", "rotvec_to_matrix"]
