"""Contact sheets of posed bodies: a painter's-algorithm, flat-shaded orthographic render saved with pillow.

Anny's axes: Z up, +X the body's left, front -Y. Each cell shows a front view (camera on -Y) and a
side view from the body's left (camera on +X, front to the right), so that sagittal motion shows too.
"""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw, ImageFont

LIGHT = np.array([-0.35, -0.8, 0.5])  # from the viewer's upper left, in front


def _draw_view(draw, verts, faces, u_axis, depth_axis, origin, scale, color, toward_viewer):
    """Draws one orthographic view: screen x = verts . u_axis, screen y = -z, far faces first."""
    tri = verts[faces]  # [F, 3, 3]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1) + 1e-20
    facing = (n @ toward_viewer) / norm
    keep = facing > 0  # back-face culling (faces are wound outward)
    tri, n, norm = tri[keep], n[keep], norm[keep]
    light = LIGHT / np.linalg.norm(LIGHT)
    # Turn the light with the view so both views are lit from the viewer's side.
    l_view = light[0] * u_axis + light[1] * -toward_viewer + np.array([0, 0, light[2]])
    shade = 0.25 + 0.75 * np.clip((n @ l_view) / norm, 0, 1)
    depth = (tri.mean(1) @ depth_axis)
    order = np.argsort(-depth)  # larger depth = farther from the camera
    sx = origin[0] + scale * (tri @ u_axis)
    sy = origin[1] - scale * tri[..., 2]
    rgb = (np.asarray(color)[None, :] * shade[:, None]).astype(np.int32)
    for i in order:
        draw.polygon(
            [(sx[i, 0], sy[i, 0]), (sx[i, 1], sy[i, 1]), (sx[i, 2], sy[i, 2])],
            fill=(int(rgb[i, 0]), int(rgb[i, 1]), int(rgb[i, 2])),
        )


def contact_sheet(meshes, faces, labels=None, cols=8, cell=(240, 300), path=None, title=None, supersample=2):
    """meshes: list of [V, 3] arrays (metres); faces: one [F, 3] array for all, or a list of one per mesh
    (meshes of different topologies). Returns the PIL image (and saves it when `path` is given)."""
    meshes = [np.asarray(m, dtype=np.float64) for m in meshes]
    per_mesh = isinstance(faces, (list, tuple)) and len(faces) == len(meshes) and np.asarray(faces[0]).ndim == 2
    face_list = [np.asarray(f, dtype=np.int64) for f in faces] if per_mesh else \
        [np.asarray(faces, dtype=np.int64)] * len(meshes)

    def outward(f, m):
        # Orient faces outward from the mesh's signed volume.
        t = m[f]
        return f[:, ::-1] if np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() < 0 else f

    face_list = [outward(f, m) for f, m in zip(face_list, meshes)]
    rows = (len(meshes) + cols - 1) // cols
    ss = supersample
    cw, ch = cell[0] * ss, cell[1] * ss
    head = 30 * ss if title else 0
    img = Image.new("RGB", (cols * cw, rows * ch + head), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    # One scale for the whole sheet, so that body sizes compare.
    ext = max(max(np.ptp(m[:, 2]), np.ptp(m[:, 0]) + np.ptp(m[:, 1])) for m in meshes)
    scale = min((ch - 24 * ss) / ext, cw / (ext * 1.05))
    for k, m in enumerate(meshes):
        r, c = divmod(k, cols)
        x0, y0 = c * cw, r * ch + head
        centre = (m.min(0) + m.max(0)) / 2
        v = m - centre
        wf = np.ptp(v[:, 0]) / (np.ptp(v[:, 0]) + np.ptp(v[:, 1]))
        split = x0 + cw * wf
        base_y = y0 + ch / 2 - 6 * ss
        faces = face_list[k]
        _draw_view(draw, v, faces, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]),
                   (x0 + cw * wf / 2, base_y), scale, (205, 170, 140), np.array([0, -1.0, 0]))
        _draw_view(draw, v, faces, np.array([0, -1.0, 0]), np.array([-1.0, 0, 0]),
                   (split + cw * (1 - wf) / 2, base_y), scale, (150, 175, 205), np.array([1.0, 0, 0]))
        if labels is not None:
            draw.text((x0 + 4 * ss, y0 + ch - 16 * ss), str(labels[k]), fill=(0, 0, 0), font=_font(11 * ss))
    if title:
        draw.text((8 * ss, 6 * ss), title, fill=(0, 0, 0), font=_font(16 * ss))
    img = img.resize((img.width // ss, img.height // ss), Image.LANCZOS)
    if path is not None:
        # A 256-colour palette keeps the committed PNGs small; flat shading loses nothing visible.
        img.quantize(256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    return img


def _font(size):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # pillow < 10.1 has no sized default font
        return ImageFont.load_default()


def main(argv=None) -> None:
    """Renders OBJ files side by side on one scale (Z up, front -Y, as the kit's files):

        python -m npt_train.kit.render a.obj b.obj --labels "pose" "result" -o sheet.png
    """
    import argparse
    from pathlib import Path

    from ..round_trip import load_obj_points

    p = argparse.ArgumentParser(description=main.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("meshes", nargs="+", type=Path)
    p.add_argument("--labels", nargs="+")
    p.add_argument("--title")
    p.add_argument("-o", "--output", type=Path, required=True)
    a = p.parse_args(argv)
    verts, faces = [], []
    for path in a.meshes:
        verts.append(load_obj_points(path))
        f = []
        for line in path.read_text().splitlines():
            if line.startswith("f "):
                idx = [int(t.split("/")[0]) - 1 for t in line.split()[1:]]
                f.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
        faces.append(np.asarray(f))
    contact_sheet(verts, faces, labels=a.labels, cols=len(verts), path=a.output, title=a.title)
    print(f"wrote {a.output}")


if __name__ == "__main__":
    main()
