"""Texture: a per-triangle atlas (each triangle a half cell of a square grid) baked from the best view of each
triangle — the most frontal, unoccluded image within range — and the exports (GLB, OBJ + MTL + PNG, PLY)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import trimesh
from PIL import Image

from auvpost.geometry import project_to_camera
from auvpost.io.workspace import atomic_path
from auvpost.progress import progress


def best_views(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, poses: list[np.ndarray], cal,
               max_depth: float) -> np.ndarray:
    """Per triangle the index of the image that sees its centre most frontally (−1: none), occlusion-checked."""
    centre = vertices[faces].mean(axis=1)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(faces.astype(np.uint32)))
    best = np.full(len(faces), -1)
    score = np.zeros(len(faces))
    for j, pose in enumerate(poses):
        c = pose[:3, 3]
        v, dist, z, u, w = project_to_camera(centre, pose, cal.K)
        cos = np.abs((normals * v).sum(1)) / np.maximum(dist, 1e-9)
        s = cos / np.maximum(dist, 1e-9)
        cand = (z > 0) & (u >= 1) & (u < cal.width - 1) & (w >= 1) & (w < cal.height - 1) & (dist <= max_depth) & (s > score)
        idx = np.flatnonzero(cand)
        if len(idx) == 0:
            continue
        rays = np.hstack([np.broadcast_to(c, (len(idx), 3)), v[idx] / dist[idx, None]]).astype(np.float32)
        hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        ok = hit >= dist[idx] * (1 - 1e-3) - 1e-3
        best[idx[ok]], score[idx[ok]] = j, s[idx[ok]]
    return best


def bake(mesh: o3d.geometry.TriangleMesh, image_paths: list[Path], poses: list[np.ndarray], cal, size: int,
         max_depth: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(vertices per corner (3F, 3), faces (F, 3), uv (3F, 2), texture RGB (size, size, 3) uint8, per face the
    image it was textured from (F,), −1 where none saw it: the vertex colours, else grey)."""
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
    mesh.compute_triangle_normals()
    n = np.asarray(mesh.triangle_normals)
    view = best_views(v, f, n, poses, cal, max_depth)
    cells = int(np.ceil(np.sqrt((len(f) + 1) / 2)))
    cell = size / cells
    k = np.arange(len(f))
    row, col, upper = (k // 2) // cells, (k // 2) % cells, k % 2 == 0
    pad = 1.0  # texels kept free around each triangle against bleeding
    x0, y0 = col * cell + pad, row * cell + pad
    span = cell - 2 * pad
    # corners of each triangle's half cell, in texels
    a = np.stack([x0, y0], 1)
    b = np.stack([x0 + span, y0], 1)
    c = np.stack([x0, y0 + span], 1)
    d = np.stack([x0 + span, y0 + span], 1)
    t0, t1, t2 = np.where(upper[:, None], a, d), np.where(upper[:, None], b, c), np.where(upper[:, None], c, b)
    texture = np.full((size, size, 3), 128, np.uint8)
    colours = np.asarray(mesh.vertex_colors) if mesh.has_vertex_colors() else None
    # texel centres per triangle cell, as barycentric weights of its three corners
    m = max(2, int(np.ceil(span)))
    gu, gv = np.meshgrid((np.arange(m) + 0.5) / m, (np.arange(m) + 0.5) / m)
    gu, gv = gu.ravel(), gv.ravel()
    inside = gu + gv <= 1.0
    gu, gv = gu[inside], gv[inside]
    bary = np.stack([1 - gu - gv, gu, gv], 1)  # weights of corners 0, 1, 2
    views = np.unique(view)
    with progress("baking the texture", total=len(views)) as advance:
        for j in views:
            advance(1)
            tris = np.flatnonzero(view == j)
            pts = np.einsum("sk,tkd->tsd", bary, v[f[tris]]).reshape(-1, 3)
            tex = np.einsum("sk,tkd->tsd", bary, np.stack([t0[tris], t1[tris], t2[tris]], 1)).reshape(-1, 2)
            if j < 0:
                if colours is None:
                    continue
                rgb = (np.einsum("sk,tkd->tsd", bary, colours[f[tris]]).reshape(-1, 3) * 255).astype(np.uint8)
            else:
                img = cv2.imread(str(image_paths[j]))
                pose = np.linalg.inv(poses[j])
                rvec, tvec = cv2.Rodrigues(pose[:3, :3])[0], pose[:3, 3]
                if cal.distortion_model == "equidistant":  # the fisheye model has its own projection
                    uv, _ = cv2.fisheye.projectPoints(pts.reshape(-1, 1, 3), rvec, tvec, cal.K, np.asarray(cal.D, float))
                else:
                    uv, _ = cv2.projectPoints(pts, rvec, tvec, cal.K, cal.D)
                uv = uv.reshape(-1, 2).astype(np.float32)
                bgr = np.concatenate([cv2.remap(img, c[:, :1], c[:, 1:], cv2.INTER_LINEAR).reshape(-1, 3)
                                      for c in np.array_split(uv, max(1, len(uv) // 30000 + 1))])  # remap's size limit
                rgb = bgr[:, ::-1]
            px = np.clip(tex.astype(np.int64), 0, size - 1)
            texture[px[:, 1], px[:, 0]] = rgb
    uv = np.stack([t0, t1, t2], 1).reshape(-1, 2) / size
    uv[:, 1] = 1.0 - uv[:, 1]  # image rows grow downwards, texture v upwards
    corners = v[f].reshape(-1, 3)
    return corners, np.arange(len(f) * 3).reshape(-1, 3), uv, texture, view


def export(folder: Path, corners: np.ndarray, faces: np.ndarray, uv: np.ndarray, texture: np.ndarray) -> None:
    """model.glb (one file, texture embedded), model.obj + model.mtl + model_texture.png, model.ply (vertex colours
    sampled from the texture)."""
    image = Image.fromarray(texture)
    mesh = trimesh.Trimesh(corners, faces, process=False,
                           visual=trimesh.visual.TextureVisuals(uv=uv, image=image))
    with atomic_path(folder / "model.glb") as tmp:
        tmp.write_bytes(trimesh.exchange.gltf.export_glb(trimesh.Scene(mesh)))
    obj = trimesh.exchange.obj.export_obj(mesh, include_texture=True, mtl_name="model.mtl", return_texture=True)
    text, files = obj
    for name, data in files.items():
        target = "model_texture.png" if name.lower().endswith(".png") else name
        if target.endswith(".mtl"):
            data = data.decode().replace(next(n for n in files if n.lower().endswith(".png")), "model_texture.png").encode()
        with atomic_path(folder / target) as tmp:
            tmp.write_bytes(data)
    with atomic_path(folder / "model.obj") as tmp:
        tmp.write_text(text)
    h, w = texture.shape[:2]
    px = np.clip((uv * [w - 1, h - 1]).astype(int), 0, [w - 1, h - 1])
    colours = texture[h - 1 - px[:, 1], px[:, 0]]
    ply = trimesh.Trimesh(corners, faces, vertex_colors=colours, process=True)
    with atomic_path(folder / "model.ply") as tmp:
        tmp.write_bytes(trimesh.exchange.ply.export_ply(ply))
