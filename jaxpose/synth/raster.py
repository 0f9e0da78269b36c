"""A z-buffer triangle rasteriser in numpy: depth, face, barycentric, mask and label maps.

This is the test world's renderer (DESIGN.md, "An honest world to test in"): plain numpy, no
estimator likelihood and no soft renderer. Cameras are jaxpose's own
:class:`~jaxpose.core.cameras.PerspectiveCamera` and
:class:`~jaxpose.core.cameras.OrthographicCamera` (or a plain ``(K, R, t)`` tuple for a pinhole
camera); vertices are placed in the image by the camera's own ``to_camera`` / ``project``, so the
rasteriser adds no projection maths of its own.

Conventions:

* **Pixel centres at integer coordinates** (as in OpenCV and ``jaxpose.kernels.bilinear``):
  pixel ``[row, col]`` samples the image point ``(u, v) = (col, row)`` of ``camera.project``.
  A pixel is covered by a triangle when its centre lies inside the projected triangle.
* **Tie rule.** A centre exactly on an edge belongs to the triangle for which that edge, walked
  in the positive orientation of ``(u, v)`` (corners ordered so that the signed area is
  positive), points lexicographically forward (``dv > 0``, or ``dv == 0`` and ``du > 0``), a
  top-left-style rule: two triangles sharing an edge never both cover, and
  never both miss, a centre on it, so meshes rasterise without cracks or double coverage. Edge
  functions are evaluated with each edge's end points in a canonical order (lower point index
  first), so the two triangles of a shared edge see exactly opposite values.
* **Depth** is the camera-frame ``z`` (world units, metres in jaxpose; ``camera.depth``) of the
  surface point seen through the pixel centre, ``inf`` where no triangle covers the pixel.
  Perspective depth is interpolated as ``1 / z`` (linear in the image); orthographic depth
  linearly. The nearest fragment wins; exact depth ties go to the lower face index.
* **Barycentric coordinates** ``(b0, b1, b2)`` of the visible point with respect to the corners
  ``faces[f]`` of the visible face, sum 1; for perspective cameras they are perspective-correct,
  i.e. ``sum_k b_k V[faces[f, k]]`` is the 3D surface point seen through the pixel centre.
* **Near plane** (perspective only): the parts of triangles closer than ``near`` to the camera
  (camera ``z < near``) are clipped away in the camera frame; a triangle crossing the plane
  becomes one or two triangles whose barycentric coordinates are still reported with respect
  to the original face. Orthographic cameras see every depth (no clipping).
* **Back faces** (``cull_backfaces=True``): faces are taken to be wound counter-clockwise seen
  from outside (trimesh's convention, right-hand normal pointing out); faces whose outward
  normal points away from the camera (or is perpendicular to the viewing ray) are dropped.

Candidate (triangle, pixel) pairs are expanded over every triangle's integer bounding box with
``np.repeat`` in chunks of at most ``chunk_candidates`` pairs, tested with edge functions, and
the nearest fragment per pixel is kept with a lexicographic sort; no Python loop runs over
pixels or triangles.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import Any, NamedTuple

import jax
import numpy as np

from jaxpose._checks import check_array, check_int, check_positive, host_values
from jaxpose.core.cameras import OrthographicCamera, PerspectiveCamera

__all__ = ["Camera", "Fragments", "as_camera", "rasterize", "rasterize_scene"]

Camera = OrthographicCamera | PerspectiveCamera

_DEFAULT_NEAR = 1e-2  # metres
_DEFAULT_CHUNK = 1 << 19  # (triangle, pixel) candidate pairs per chunk: ~100 MB of temporaries


class Fragments(NamedTuple):
    """Per-pixel result of :func:`rasterize` / :func:`rasterize_scene` (numpy arrays).

    Attributes:
        depth: ``(H, W)`` float32 camera-frame depth ``z`` of the visible surface, world units
            (metres); ``inf`` where empty.
        face_index: ``(H, W)`` int32 index of the visible face within its mesh; -1 where empty.
        barycentric: ``(H, W, 3)`` float32 coordinates of the visible point with respect to the
            corners of that face (perspective-correct); 0 where empty.
        mask: ``(H, W)`` bool silhouette, ``face_index >= 0``.
        labels: ``(H, W)`` int32 label of the visible face; -1 where empty.
        mesh_index: ``(H, W)`` int32 index of the visible mesh (always 0 for :func:`rasterize`);
            -1 where empty.
    """

    depth: np.ndarray
    face_index: np.ndarray
    barycentric: np.ndarray
    mask: np.ndarray
    labels: np.ndarray
    mesh_index: np.ndarray


class _Triangles(NamedTuple):
    """Screen-space triangles ready to rasterise (T of them, after culling and clipping).

    ``corners`` index the projected points ``pix`` (P, 2) and their depths ``z`` (P,); ``face``
    is the source face (global index); ``corner_bary`` (T, 3, 3) holds, per corner, its
    barycentric coordinates with respect to the source face (identity unless clipped).
    """

    corners: np.ndarray
    pix: np.ndarray
    z: np.ndarray
    face: np.ndarray
    corner_bary: np.ndarray


def as_camera(camera: Any) -> Camera:
    """Validate ``camera``: a single (unbatched) :class:`PerspectiveCamera` /
    :class:`OrthographicCamera`, or a tuple ``(K, R, t)`` of arrays ``(3, 3), (3, 3), (3,)``
    read as ``PerspectiveCamera(K, R, t)``."""
    if isinstance(camera, tuple | list) and len(camera) == 3:
        camera = PerspectiveCamera(*camera)
    if not isinstance(camera, OrthographicCamera | PerspectiveCamera):
        raise ValueError(
            "camera: expected a PerspectiveCamera, an OrthographicCamera or a (K, R, t) tuple, "
            f"got {type(camera).__name__}"
        )
    if camera.R.shape != (3, 3):
        raise ValueError(
            f"camera: expected a single camera, got a batch of shape {camera.R.shape[:-2]}"
        )
    return camera


@partial(jax.jit, static_argnums=0)
def _camera_method(method: str, camera: Camera, x: jax.Array) -> Any:
    return getattr(camera, method)(x)


def _camera_numpy(camera: Camera, method: str, x: np.ndarray) -> Any:
    """``camera.<method>(x)`` for ``x`` ``(N, k)`` as float64 numpy (a pytree for ``Rays``).

    ``x`` is zero-padded to a power-of-two length so that scenes whose point counts change
    from frame to frame compile the jitted camera method only a few times.
    """
    n = len(x)
    padded = np.zeros((max(64, 1 << (n - 1).bit_length()), x.shape[1]), np.float32)
    padded[:n] = x
    out = _camera_method(method, camera, padded)
    return jax.tree.map(lambda a: np.asarray(a, np.float64)[:n], out)


def _image_size(image_size: Any) -> tuple[int, int]:
    if not isinstance(image_size, tuple | list) or len(image_size) != 2:
        raise ValueError(f"image_size: expected (height, width), got {image_size!r}")
    return (
        check_int("image_size[0] (height)", image_size[0], minimum=1),
        check_int("image_size[1] (width)", image_size[1], minimum=1),
    )


def _mesh_arrays(prefix: str, vertices: Any, faces: Any, labels: Any, default_label: int):
    """Validated numpy ``vertices (V, 3)``, ``faces (F, 3)`` and per-face ``labels (F,)``."""
    dims: dict[str, int] = {}
    vertices = np.asarray(check_array(f"{prefix}vertices", vertices, ("V", 3), dims=dims))
    faces = np.asarray(check_array(f"{prefix}faces", faces, ("F", 3), dims=dims, dtype="int"))
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise ValueError(
            f"{prefix}faces: expected vertex indices in [0, {len(vertices)}), "
            f"got [{faces.min()}, {faces.max()}]"
        )
    if labels is None:
        labels = np.full(len(faces), default_label, np.int32)
    elif isinstance(labels, int | np.integer) and not isinstance(labels, bool):
        labels = np.full(len(faces), int(labels), np.int32)
    else:
        labels = host_values(check_array(f"{prefix}labels", labels, ("F",), dims=dims, dtype="int"))
    if labels.min() < 0:
        raise ValueError(f"{prefix}labels: expected non-negative labels, got {labels.min()}")
    return vertices.astype(np.float64), faces.astype(np.int64), labels.astype(np.int32)


def _cull(camera: Camera, cam_xyz: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Boolean ``(F,)``: faces whose outward (counter-clockwise) normal faces the camera."""
    a, b, c = (cam_xyz[faces[:, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    if isinstance(camera, PerspectiveCamera):
        return np.einsum("fi,fi->f", normal, a) < 0  # camera centre at the camera-frame origin
    return normal[:, 2] < 0  # orthographic: viewing direction +z


def _edge_points(edges: np.ndarray, world: np.ndarray, z: np.ndarray, near: float):
    """Near-plane crossing points of vertex pairs ``edges (E, 2)``.

    Each undirected edge is cut once, interpolating from its lower vertex index, so that the
    faces sharing it get bit-identical points. Returns ``(unique_world (U, 3), inverse (E,),
    weight_first (E,))``: the points, which point each edge maps to, and the interpolation
    weight of ``edges[:, 0]``.
    """
    lo, hi = edges.min(1), edges.max(1)
    _, first, inverse = np.unique(lo * len(world) + hi, return_index=True, return_inverse=True)
    ulo, uhi = lo[first], hi[first]
    t = (near - z[ulo]) / (z[uhi] - z[ulo])
    points = world[ulo] + t[:, None] * (world[uhi] - world[ulo])
    t_edge = t[inverse]
    weight_first = np.where(edges[:, 0] == lo, 1.0 - t_edge, t_edge)
    return points, inverse, weight_first


def _clip(world, pix, faces, z, near, camera):
    """Clip faces against the plane ``z = near`` and project the new points; ``pix`` ``(V, 2)``
    are the vertices' pixels. Returns ``_Triangles``."""
    behind = z[faces] < near
    count = behind.sum(1)
    eye = np.eye(3)
    keep = count == 0
    corners = [faces[keep]]
    source = [np.flatnonzero(keep)]
    bary = [np.broadcast_to(eye, (int(keep.sum()), 3, 3))]
    extra = np.zeros((0, 3))
    cut = np.flatnonzero((count == 1) | (count == 2))
    if len(cut):
        # Roll each cut face so that its odd vertex (the one behind for count 1, the one in
        # front for count 2) comes first: corners (a, b, c) at original positions pos.
        odd = np.where(count[cut] == 1, behind[cut].argmax(1), (~behind[cut]).argmax(1))
        pos = (odd[:, None] + np.arange(3)) % 3
        abc = np.take_along_axis(faces[cut], pos, 1)
        edges = np.concatenate([abc[:, [0, 1]], abc[:, [0, 2]]])
        extra, inverse, w_a = _edge_points(edges, world, z, near)
        n = len(cut)
        p_ab, p_ac = len(world) + inverse[:n], len(world) + inverse[n:]
        onehot = eye[pos]  # (n, 3 corners, 3 original positions)
        bary_ab = w_a[:n, None] * onehot[:, 0] + (1 - w_a[:n, None]) * onehot[:, 1]
        bary_ac = w_a[n:, None] * onehot[:, 0] + (1 - w_a[n:, None]) * onehot[:, 2]
        one = count[cut] == 1
        a, b, c = abc[:, 0], abc[:, 1], abc[:, 2]
        # a behind: the quad (p_ab, b, c, p_ac) as triangles (p_ab, b, c) and (p_ab, c, p_ac).
        corners += [
            np.stack([p_ab, b, c], 1)[one],
            np.stack([p_ab, c, p_ac], 1)[one],
            np.stack([a, p_ab, p_ac], 1)[~one],  # a in front: the tip (a, p_ab, p_ac)
        ]
        source += [cut[one], cut[one], cut[~one]]
        bary += [
            np.stack([bary_ab, onehot[:, 1], onehot[:, 2]], 1)[one],
            np.stack([bary_ab, onehot[:, 2], bary_ac], 1)[one],
            np.stack([onehot[:, 0], bary_ab, bary_ac], 1)[~one],
        ]
    if len(extra):
        pix = np.concatenate([pix, _camera_numpy(camera, "project", extra)])
    depth = np.concatenate([z, np.full(len(extra), near)])
    return _Triangles(
        np.concatenate(corners), pix, depth, np.concatenate(source), np.concatenate(bary)
    )


class _Edges(NamedTuple):
    """Per-triangle edge data: edge ``k`` is opposite corner ``k``, arrays ``(T, 3)``."""

    ax: np.ndarray  # canonical start point
    ay: np.ndarray
    ex: np.ndarray  # canonical direction (end - start)
    ey: np.ndarray
    flip: np.ndarray  # +-1: canonical value times flip is the edge function w_k
    owner: np.ndarray  # bool: a centre on this edge belongs to the triangle (tie rule)
    sign: np.ndarray  # (T,) sign of twice the signed area


def _setup(tris: _Triangles) -> tuple[_Edges, np.ndarray]:
    """Edge functions of all triangles and the non-degenerate ones (bool ``(T,)``).

    ``w_k(q) = cross(p_{k+2} - p_{k+1}, q - p_{k+1})``, so ``w_k / sum_j w_j`` is the screen
    barycentric coordinate of corner ``k``.
    """
    start = tris.corners[:, [1, 2, 0]]
    end = tris.corners[:, [2, 0, 1]]
    flip = np.where(start < end, 1.0, -1.0)
    lo, hi = np.minimum(start, end), np.maximum(start, end)
    a, b = tris.pix[lo], tris.pix[hi]
    p = tris.pix[tris.corners]
    d1, d2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area2 = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    sign = np.sign(area2)
    ccw = (sign[:, None] * flip)[..., None] * (b - a)  # edge direction, positive orientation
    owner = (ccw[..., 1] > 0) | ((ccw[..., 1] == 0) & (ccw[..., 0] > 0))
    edges = _Edges(a[..., 0], a[..., 1], (b - a)[..., 0], (b - a)[..., 1], flip, owner, sign)
    ok = (sign != 0) & np.all(np.isfinite(p), axis=(1, 2))
    return edges, ok


def _edge_values(edges: _Edges, tri: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Canonical edge values ``(M, 3)`` of candidates (triangle ``tri``, pixel ``(x, y)``)."""
    return edges.ex[tri] * (y[:, None] - edges.ay[tri]) - edges.ey[tri] * (
        x[:, None] - edges.ax[tri]
    )


def _screen_bary(edges: _Edges, tri, canonical) -> np.ndarray:
    w = canonical * edges.flip[tri]
    return w / w.sum(1, keepdims=True)


def _bounding_boxes(tris: _Triangles, ok: np.ndarray, size: tuple[int, int]):
    """Integer pixel bounding boxes ``(x0, y0, width, height)`` clipped to the image."""
    h, w = size
    p = np.where(ok[:, None, None], tris.pix[tris.corners], 0.0)
    lo = np.ceil(np.clip(p.min(1), -1.0, [w, h])).astype(np.int64)
    hi = np.floor(np.clip(p.max(1), -1.0, [w, h])).astype(np.int64)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, [w - 1, h - 1])
    extent = np.where(ok[:, None], np.maximum(hi - lo + 1, 0), 0)
    return lo[:, 0], lo[:, 1], extent[:, 0], extent[:, 1]


def _resolve(tris, edges, ok, size, chunk, perspective):
    """Z-buffer: the winning triangle (-1 if none) and depth of every pixel, flat ``(H*W,)``."""
    h, w = size
    x0, y0, bw, bh = _bounding_boxes(tris, ok, size)
    count = bw * bh
    zbuf = np.full(h * w, np.inf)
    tbuf = np.full(h * w, -1, np.int64)
    fbuf = np.full(h * w, np.iinfo(np.int64).max)
    ids = np.flatnonzero(count)
    ends = np.cumsum(count[ids])
    start = 0
    while start < len(ids):
        done = ends[start - 1] if start else 0
        stop = max(int(np.searchsorted(ends, done + chunk, side="right")), start + 1)
        block = ids[start:stop]
        start = stop
        n = count[block]
        tri = np.repeat(block, n)
        local = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        x = x0[tri] + local % bw[tri]
        y = y0[tri] + local // bw[tri]
        canonical = _edge_values(edges, tri, x, y)
        signed = canonical * (edges.flip[tri] * edges.sign[tri, None])
        inside = np.all((signed > 0) | ((canonical == 0) & edges.owner[tri]), axis=1)
        tri, x, y, canonical = tri[inside], x[inside], y[inside], canonical[inside]
        lam = _screen_bary(edges, tri, canonical)
        zc = tris.z[tris.corners[tri]]
        z = 1.0 / np.sum(lam / zc, 1) if perspective else np.sum(lam * zc, 1)
        pid = y * w + x
        face = tris.face[tri]
        order = np.lexsort((face, z, pid))
        pid, z, tri, face = pid[order], z[order], tri[order], face[order]
        first = np.r_[True, pid[1:] != pid[:-1]]
        pid, z, tri, face = pid[first], z[first], tri[first], face[first]
        better = (z < zbuf[pid]) | ((z == zbuf[pid]) & (face < fbuf[pid]))
        pid, z, tri, face = pid[better], z[better], tri[better], face[better]
        zbuf[pid], tbuf[pid], fbuf[pid] = z, tri, face
    return tbuf, zbuf


def _rasterize(vertices, faces, face_labels, face_mesh, camera, size, cull, near, chunk):
    """Shared core of :func:`rasterize` and :func:`rasterize_scene` (validated numpy input)."""
    h, w = size
    cam_xyz = _camera_numpy(camera, "to_camera", vertices)
    pix = _camera_numpy(camera, "project", vertices)
    if cull:
        faces_id = np.flatnonzero(_cull(camera, cam_xyz, faces))
    else:
        faces_id = np.arange(len(faces))
    perspective = isinstance(camera, PerspectiveCamera)
    if perspective:
        tris = _clip(vertices, pix, faces[faces_id], cam_xyz[:, 2], near, camera)
        tris = tris._replace(face=faces_id[tris.face])
    else:
        eye = np.broadcast_to(np.eye(3), (len(faces_id), 3, 3))
        tris = _Triangles(faces[faces_id], pix, cam_xyz[:, 2], faces_id, eye)
    edges, ok = _setup(tris)
    tbuf, zbuf = _resolve(tris, edges, ok, size, chunk, perspective)

    covered = np.flatnonzero(tbuf >= 0)
    tri = tbuf[covered]
    y, x = np.divmod(covered, w)
    lam = _screen_bary(edges, tri, _edge_values(edges, tri, x, y))
    if perspective:
        lam = lam / tris.z[tris.corners[tri]]
        lam /= lam.sum(1, keepdims=True)
    bary = np.zeros((h * w, 3), np.float32)
    bary[covered] = np.einsum("nk,nkj->nj", lam, tris.corner_bary[tri])
    face = np.full(h * w, -1, np.int64)
    face[covered] = tris.face[tri]
    labels = np.where(face >= 0, face_labels[face], -1)
    mesh = np.where(face >= 0, face_mesh[face], -1)
    return zbuf, face, bary, labels, mesh


def _fragments(size, zbuf, face, bary, labels, mesh) -> Fragments:
    h, w = size
    return Fragments(
        depth=zbuf.reshape(h, w).astype(np.float32),
        face_index=face.reshape(h, w).astype(np.int32),
        barycentric=bary.reshape(h, w, 3),
        mask=(face >= 0).reshape(h, w),
        labels=labels.reshape(h, w).astype(np.int32),
        mesh_index=mesh.reshape(h, w).astype(np.int32),
    )


def _options(near: Any, chunk_candidates: Any) -> tuple[float, int]:
    check_positive("near", near)
    return float(near), check_int("chunk_candidates", chunk_candidates, minimum=1)


def rasterize(
    vertices: Any,
    faces: Any,
    camera: Any,
    image_size: tuple[int, int],
    *,
    face_labels: Any = None,
    cull_backfaces: bool = False,
    near: float = _DEFAULT_NEAR,
    chunk_candidates: int = _DEFAULT_CHUNK,
) -> Fragments:
    """Rasterise one triangle mesh with a z-buffer (conventions in the module docstring).

    Args:
        vertices: ``(V, 3)`` world coordinates (metres).
        faces: ``(F, 3)`` integer vertex indices.
        camera: :class:`PerspectiveCamera`, :class:`OrthographicCamera` or ``(K, R, t)``.
        image_size: ``(H, W)`` in pixels.
        face_labels: optional ``(F,)`` non-negative integer label per face (e.g. body part);
            default 0 for every face.
        cull_backfaces: drop faces turned away from the camera (counter-clockwise = front).
        near: near-plane depth (world units) of perspective cameras; nearer parts are clipped.
        chunk_candidates: most (triangle, pixel) pairs tested at once (caps memory; the result
            does not depend on it).

    Returns:
        :class:`Fragments` with ``(H, W)`` maps.

    Raises:
        ValueError: bad shapes, non-finite vertices, face indices out of range, negative
            labels, an unknown or batched camera, a bad image size.
    """
    size = _image_size(image_size)
    camera = as_camera(camera)
    near, chunk = _options(near, chunk_candidates)
    v, f, labels = _mesh_arrays("", vertices, faces, face_labels, 0)
    mesh = np.zeros(len(f), np.int32)
    out = _rasterize(v, f, labels, mesh, camera, size, bool(cull_backfaces), near, chunk)
    return _fragments(size, *out)


def rasterize_scene(
    meshes: Sequence[tuple],
    camera: Any,
    image_size: tuple[int, int],
    *,
    cull_backfaces: bool = False,
    near: float = _DEFAULT_NEAR,
    chunk_candidates: int = _DEFAULT_CHUNK,
) -> Fragments:
    """Rasterise several meshes into one shared z-buffer.

    Args:
        meshes: sequence of ``(vertices (V_i, 3), faces (F_i, 3))`` or
            ``(vertices, faces, labels)`` where ``labels`` is one non-negative int for the whole
            mesh (e.g. a material or object id), an ``(F_i,)`` int array, or ``None``; the
            default label of mesh ``i`` is ``i``.
        camera, image_size, cull_backfaces, near, chunk_candidates: as in :func:`rasterize`.

    Returns:
        :class:`Fragments`; ``mesh_index`` says which mesh is visible and ``face_index`` is
        the face index within that mesh.
    """
    size = _image_size(image_size)
    camera = as_camera(camera)
    near, chunk = _options(near, chunk_candidates)
    if isinstance(meshes, np.ndarray) or not isinstance(meshes, Sequence) or not meshes:
        raise ValueError("meshes: expected a non-empty list of (vertices, faces[, labels])")
    parts = []
    for i, mesh in enumerate(meshes):
        if not isinstance(mesh, tuple | list) or len(mesh) not in (2, 3):
            raise ValueError(
                f"meshes[{i}]: expected (vertices, faces) or (vertices, faces, labels)"
            )
        labels = mesh[2] if len(mesh) == 3 else None
        parts.append(_mesh_arrays(f"meshes[{i}].", mesh[0], mesh[1], labels, i))
    offsets = np.cumsum([0] + [len(v) for v, _, _ in parts])
    face_offsets = np.cumsum([0] + [len(f) for _, f, _ in parts])
    vertices = np.concatenate([v for v, _, _ in parts])
    faces = np.concatenate([f + o for (_, f, _), o in zip(parts, offsets[:-1], strict=True)])
    labels = np.concatenate([lab for _, _, lab in parts])
    mesh_of_face = np.repeat(np.arange(len(parts), dtype=np.int32), np.diff(face_offsets))
    zbuf, face, bary, labels, mesh = _rasterize(
        vertices, faces, labels, mesh_of_face, camera, size, bool(cull_backfaces), near, chunk
    )
    local = np.where(face >= 0, face - face_offsets[np.maximum(mesh, 0)], -1)
    return _fragments(size, zbuf, local, bary, labels, mesh)
