"""Names and codes of the kit file (format `npt-anny-kit`, version 1); the Rust crate `npt-body` reads the same.

Tensors (N identities, V vertices, F triangles, J bones, P_s poses in set s):
    faces                 i32 [F, 3]      triangles (Anny's `faces`, counter-clockwise seen from outside)
    skin_indices          i32 [V, 9]      bone of each influence
    skin_weights          f32 [V, 9]      influence weights, rows sum to 1 (zero weights pad)
    bone_parents          i32 [J]         parent bone, -1 for the root; parent < child
    ref_orientations      f32 [J, 3, 3]   U: each bone's orientation in the reference pose (same for all)
    rest_mean             f32 [V, 3]      mean rest shape over all identities
    rest_fit              f32 [N, 2, 3]   per identity and axis: scale (row 0) and offset (row 1) of the mean
    rest_delta            i16 [N, V, 3]   residual steps ...
    rest_step             f32 [N, 3]      ... of this size (metres), per identity and axis:
                                          rest[n] = rest_mean * fit[n,0] + fit[n,1] + f32(delta[n]) * step[n]
    rest_bone_poses       f32 [N, J, 4, 4] P_c = [R_c | h_c], each bone's rest pose
    phenotypes            f32 [N, 6]      gender, age, muscle, weight, height, proportions
    ids_<set>             i32 [n]         identity indices of train / test / val / train_ext
    pose_<set>_rotvec     f32 [P, J, 3]   per-bone rotation (axis * angle, radians), Anny `local-ref`
    pose_<set>_transl     f32 [P, 3]      root translation (metres)
    pose_<set>_kind       i32 [P]         sampler that made it: POSE_KINDS
    benchmark             i32 [216, 7]    BENCHMARK_COLUMNS
    check_identity        i32 [C]         reference meshes posed by Anny itself ...
    check_pose            i32 [C, 2]      ... (pose set code, index) ...
    check_vertices        f32 [C, V, 3]   ... and Anny's output vertices
"""

FORMAT = "npt-anny-kit"
FORMAT_VERSION = "1"

PHENOTYPES = ["gender", "age", "muscle", "weight", "height", "proportions"]
IDENTITY_SETS = ["train", "test", "val", "train_ext"]

# Pose-set codes, as stored in `benchmark` and `check_pose`.
POSE_SETS = ["seen", "unseen", "wide_unseen", "train_ext"]
# Benchmark-set codes (column 0 of `benchmark`).
BENCHMARK_SETS = ["seen", "unseen", "wide_unseen"]
BENCHMARK_COLUMNS = [
    "set",
    "identity",
    "identity_pose_set",
    "identity_pose_index",
    "pose_identity",
    "pose_set",
    "pose_index",
]
# Which sampler made a pose: the reference's two protocol variants, or the wide distribution.
POSE_KINDS = ["protocol_bent", "protocol_straight", "wide"]

INFLUENCES = 9


def ids_key(identity_set: str) -> str:
    return f"ids_{identity_set}"


def pose_keys(pose_set: str) -> tuple[str, str, str]:
    return f"pose_{pose_set}_rotvec", f"pose_{pose_set}_transl", f"pose_{pose_set}_kind"
