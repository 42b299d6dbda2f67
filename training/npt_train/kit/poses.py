"""Pose samplers: the reference's SMPL joint ranges mapped onto Anny's bones (`protocol`), and a `wide` one.

Angles are written as the reference writes them: degrees, per joint, as an SMPL axis-angle about SMPL's
world-aligned T-pose axes (x = body's left, y = up, z = front), for the LEFT side; the right side samples
its own values and mirrors them, (x, y, z) -> (x, -y, -z). SMPL axes map to Anny's (Z up, +X left, front
-Y) as (x, y, z) -> (x, -z, y), a proper rotation, so signs carry over: hip flexion is -x, knee flexion +x,
spine forward bend +x, left arm raise +z (about the front axis), left arm forward swing -y.

SMPL's rest pose is a T-pose (arms horizontal, elbows straight, palms down); Anny's reference pose has the
arms about 49 degrees down and the elbows bent about 42 degrees forward. So that equal angles mean equal
body configurations, each arm bone gets a neutral rotation N_c (reference -> T-pose): the upper arm
(upperarm01/02) is raised to horizontal, the forearm and hand (lowerarm01 and below) straightened onto it
about the elbow hinge (which is then vertical, with the palm facing down, as in SMPL). A joint's SMPL
rotation L_c then becomes Anny's local-ref delta D_c = N_p^T L_c N_c (p = parent): the posed bone's
orientation relative to its reference is the SMPL chain applied to the T-pose. All other bones have N = I.

Finger curls (wide only) turn each finger bone about its own hinge axis: the bone's local X axis in the
reference pose (U_c e_x), which for fingers 2-5 lies within 15 degrees of the geometric knuckle axis
(finger direction x palm normal); a positive angle curls toward the palm on both sides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .rotations import matrix_to_rotvec, min_rotation, rotvec_to_matrix, unit

SIDES = ("L", "R")
HAND_BONES = [f"finger{f}-{k}" for f in range(1, 6) for k in range(1, 4)] + [f"metacarpal{m}" for m in range(1, 5)]


@dataclass(frozen=True)
class Joint:
    """One reference joint: the Anny bones it drives (`{s}` = side) and per-axis ranges in degrees."""

    name: str
    bones: tuple[str, ...]
    x: tuple[float, float] = (0.0, 0.0)
    y: tuple[float, float] = (0.0, 0.0)
    z: tuple[float, float] = (0.0, 0.0)

    @property
    def sided(self) -> bool:
        return any("{s}" in b for b in self.bones)


def _protocol(straight: bool) -> list[Joint]:
    knee = (0.0, 10.0) if straight else (0.0, 100.0)
    abduct = (0.0, 5.0) if straight else (0.0, 40.0)
    wrist = 10.0 if straight else 20.0
    return [
        Joint("global", ("root",), (-2, 2), (-2, 2), (-2, 2)),
        Joint("spine1", ("spine04",), (-1, 1), (-1, 1), (-1, 1)),
        Joint("spine2", ("spine03",), (-1, 1), (-1, 1), (-1, 1)),
        Joint("spine3", ("spine02",), (-1, 1), (-1, 1), (-1, 1)),
        Joint("neck", ("neck01",), (-1, 1), (-1, 1), (-1, 1)),
        Joint("head", ("head",), (-1, 1), (-1, 1), (-1, 1)),
        # The reference gives the collarbone and the shoulder the same sampled values.
        Joint("collar+shoulder", ("clavicle.{s}", "upperarm01.{s}"), y=(-30, 30), z=(-30, 30)),
        Joint("elbow", ("lowerarm01.{s}",), y=(-60, 0)),  # left: -y swings the forearm forward
        Joint("wrist", ("wrist.{s}",), (-wrist, wrist), (-wrist, wrist), (-wrist, wrist)),
        # SMPL's hand joint sits at the knuckles and turns the four fingers rigidly.
        Joint("hand", tuple(f"finger{f}-1.{{s}}" for f in range(2, 6)), (-10, 10), (-10, 10), (-10, 10)),
        Joint("hip", ("upperleg01.{s}",), x=(-90, 0), z=abduct),
        Joint("knee", ("lowerleg01.{s}",), x=knee),
        Joint("ankle", ("foot.{s}",), x=(-10, 10), y=(-10, 10)),
    ]


PROTOCOL_BENT = _protocol(straight=False)
PROTOCOL_STRAIGHT = _protocol(straight=True)

WIDE = [
    Joint("global", ("root",), (-5, 5), (-15, 15), (-5, 5)),
    *[Joint(f"spine{k}", (f"spine0{k}",), (-4, 10), (-7, 7), (-5, 5)) for k in (5, 4, 3, 2, 1)],
    Joint("neck", ("neck01",), (-10, 20), (-20, 20), (-12, 12)),
    Joint("head", ("head",), (-15, 15), (-25, 25), (-10, 10)),
    Joint("collar", ("clavicle.{s}",), y=(-10, 10), z=(-10, 20)),
    Joint("shoulder", ("upperarm01.{s}",), (-40, 40), (-90, 40), (-70, 80)),
    Joint("elbow", ("lowerarm01.{s}",), y=(-135, 0)),
    # Pronation/supination on Anny's forearm twist bone, so the wrist does not candy-wrap.
    Joint("forearm_twist", ("lowerarm02.{s}",), x=(-45, 45)),
    Joint("wrist", ("wrist.{s}",), (-10, 10), (-25, 25), (-60, 50)),
    Joint("hip", ("upperleg01.{s}",), (-110, 25), (-30, 30), (-15, 50)),
    Joint("knee", ("lowerleg01.{s}",), x=(0, 135)),
    Joint("ankle", ("foot.{s}",), (-30, 30), (-15, 15), (-15, 15)),
]

# Finger curls (wide): one curl c ~ U(lo, hi) per finger, each joint bends c times its maximum (degrees),
# plus an independent jitter of +-FINGER_JITTER per joint.
FINGER_CURL = (-0.1, 1.0)
FINGER_MAX = {1: (25.0, 35.0, 55.0), **{f: (80.0, 95.0, 70.0) for f in range(2, 6)}}
FINGER_JITTER = 8.0


def smpl_to_anny(v) -> np.ndarray:
    """SMPL (x left, y up, z front) -> Anny (x left, z up, -y front)."""
    x, y, z = v
    return np.array([x, -z, y], dtype=np.float64)


class RigGeometry:
    """What the samplers need from Anny's rig: labels, parents, U, and reference-pose bone heads of a
    mid-range identity (from which the arm neutral rotations are measured)."""

    def __init__(self, labels, parents, ref_orientations, ref_heads):
        self.labels = list(labels)
        self.index = {name: i for i, name in enumerate(self.labels)}
        self.parents = [int(p) for p in parents]
        self.u = np.asarray(ref_orientations, dtype=np.float64)
        self.heads = np.asarray(ref_heads, dtype=np.float64)
        self.neutral = self._neutral()

    def bone(self, name: str) -> int:
        return self.index[name]

    def _neutral(self) -> np.ndarray:
        n = np.tile(np.eye(3), (len(self.labels), 1, 1))
        for s, sign in zip(SIDES, (1.0, -1.0)):
            h = lambda b: self.heads[self.index[f"{b}.{s}"]]  # noqa: E731
            lateral = np.array([sign, 0.0, 0.0])
            r_up = min_rotation(h("lowerarm01") - h("upperarm01"), lateral)
            forearm = r_up @ unit(h("wrist") - h("lowerarm01"))
            r_fore = min_rotation(forearm, lateral) @ r_up
            for b in ("upperarm01", "upperarm02"):
                n[self.index[f"{b}.{s}"]] = r_up
            for b in ["lowerarm01", "lowerarm02", "wrist"] + HAND_BONES:
                n[self.index[f"{b}.{s}"]] = r_fore
        return n

    def neutral_angles(self) -> dict[str, float]:
        """Sizes (degrees) of the arm neutral rotations, for the documentation."""
        out = {}
        for s in SIDES:
            up = self.neutral[self.index[f"upperarm01.{s}"]]
            fore = self.neutral[self.index[f"lowerarm01.{s}"]]
            out[f"raise_upper_arm.{s}"] = float(np.degrees(np.linalg.norm(matrix_to_rotvec(up))))
            out[f"straighten_elbow.{s}"] = float(np.degrees(np.linalg.norm(matrix_to_rotvec(fore @ up.T))))
        return out

    def hinge_axis(self, bone: int) -> np.ndarray:
        return self.u[bone][:, 0]


def sample_joint_rotations(rng: np.random.Generator, joints: list[Joint], geo: RigGeometry) -> np.ndarray:
    """SMPL-convention rotations L_c (Anny axes, matrices [J, 3, 3]) for one pose; draws in a fixed order."""
    big_l = np.tile(np.eye(3), (len(geo.labels), 1, 1))
    for joint in joints:
        for s in SIDES if joint.sided else (None,):
            deg = np.array([rng.uniform(*joint.x), rng.uniform(*joint.y), rng.uniform(*joint.z)])
            if s == "R":
                deg = deg * np.array([1.0, -1.0, -1.0])  # mirror through the sagittal plane
            rot = rotvec_to_matrix(smpl_to_anny(np.radians(deg)))
            for b in joint.bones:
                big_l[geo.bone(b.format(s=s))] = rot
    return big_l


def to_deltas(big_l: np.ndarray, geo: RigGeometry) -> np.ndarray:
    """D_c = N_p^T L_c N_c for every bone (the root's parent counts as N = I)."""
    n = geo.neutral
    out = np.empty_like(big_l)
    for c, p in enumerate(geo.parents):
        n_p = np.eye(3) if p < 0 else n[p]
        out[c] = n_p.T @ big_l[c] @ n[c]
    return out


def finger_curls(rng: np.random.Generator, geo: RigGeometry, deltas: np.ndarray) -> None:
    """Curls every finger about its bones' own hinge axes (in place, composed after the delta)."""
    for s in SIDES:
        for f in range(1, 6):
            c = rng.uniform(*FINGER_CURL)
            for k in range(3):
                deg = c * FINGER_MAX[f][k] + rng.uniform(-FINGER_JITTER, FINGER_JITTER)
                b = geo.bone(f"finger{f}-{k + 1}.{s}")
                deltas[b] = deltas[b] @ rotvec_to_matrix(geo.hinge_axis(b) * np.radians(deg))


@dataclass(frozen=True)
class Pose:
    rotvec: np.ndarray  # [J, 3] local-ref delta rotations (radians)
    transl: np.ndarray  # [3] root translation (metres)
    kind: int  # schema.POSE_KINDS index


def sample_pose(rng: np.random.Generator, kind: int, geo: RigGeometry) -> Pose:
    """kind 0: protocol (bent), 1: protocol (straight), 2: wide."""
    joints = (PROTOCOL_BENT, PROTOCOL_STRAIGHT, WIDE)[kind]
    deltas = to_deltas(sample_joint_rotations(rng, joints, geo), geo)
    transl = np.zeros(3)
    if kind == 2:
        finger_curls(rng, geo, deltas)
        # Wide poses move the root a little so that consumers exercise the translation path.
        transl = rng.uniform(-0.05, 0.05, size=3)
    rotvec = np.stack([matrix_to_rotvec(d) for d in deltas])
    return Pose(rotvec=rotvec, transl=transl, kind=kind)


def ranges_description() -> dict:
    """The fixed sampler ranges, as stored in the kit's metadata."""

    def joints(js):
        return [{"joint": j.name, "bones": list(j.bones), "x": j.x, "y": j.y, "z": j.z} for j in js]

    return {
        "convention": "degrees, SMPL axis-angle for the left side (x left, y up, z front); right side sampled "
        "independently and mirrored (x, -y, -z); Anny axis = (x, -z, y); delta D_c = N_p^T L_c N_c",
        "protocol_bent": joints(PROTOCOL_BENT),
        "protocol_straight": joints(PROTOCOL_STRAIGHT),
        "wide": joints(WIDE),
        "wide_finger_curl": {"curl": FINGER_CURL, "max_deg_per_joint": FINGER_MAX, "jitter_deg": FINGER_JITTER},
        "wide_root_translation_m": [-0.05, 0.05],
    }
