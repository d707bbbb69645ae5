"""A rigged, animated character as glTF 2.0 binary (``.glb``): the textured mesh, its skeleton with skinning
weights, and the motion as an animation, for other tools (Blender, three.js, game engines). Written with
``pygltflib``.

The drawing is flat, so the model is too: the mesh lies in the z = 0 plane (x right, y up, the character's height
one unit), each body part a little in front of the one drawn before it in the first frame (a static layering: the
per-frame draw order of a GIF cannot be expressed). There is one skin joint per skeleton joint, every one a child of
one skeleton root node (no chain of parents: each joint's animated transform is its own, so a stretched limb does
not shear its children). Joint ``j`` with parent ``p`` stands at ``p`` and points at ``j``; per frame it is moved to
``p``'s position, turned to the bone's angle and stretched along the bone to its length, so linear-blend skinning
reproduces each bone's rigid motion (with the length change the projections give foreshortened limbs). The root
joint only moves. A vertex follows the bones nearest to it (:func:`skin_weights`), at most four. ARAP bends a limb smoothly where skinning blends
two rigid bones, so the two differ near the joints (``tests/amateur_drawings/animate/test_animate_gltf.py`` bounds
the difference). The material is unlit (``KHR_materials_unlit``): the drawing's own colours, as in a GIF frame.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.util.fileio import atomic_path

#: How far in front of the part drawn before it each body part lies, in units of the character's height.
LAYER_STEP = 1e-3
#: The stretch of a bone along its length, at most and at least.
STRETCH_RANGE = (0.5, 2.0)
#: Bones shorter than this (in units of the character's height) keep their length.
SHORT_BONE = 0.1
#: How quickly a vertex's weight falls with its distance from the nearest bone, in units of the character's height.
BLEND = 0.02
#: Joints that move a vertex at most (glTF's JOINTS_0 / WEIGHTS_0 hold four).
JOINTS_PER_VERTEX = 4


def skin_weights(vertices: np.ndarray, positions: np.ndarray, parents: np.ndarray, height_px: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``(V, 4)`` joint indices (uint16) and weights (float32, rows summing to 1) of the mesh's ``vertices``
    (texture pixels) for the skeleton at rest (``positions`` ``(J, 2)``, ``parents``): each vertex follows the
    bones nearest to it, ``exp(-(d - d_nearest) / BLEND)`` with ``BLEND`` a fraction of the character's height, so
    a vertex inside a limb follows that limb and one at a joint blends the two bones; bones shorter than
    :data:`SHORT_BONE` (a root to a hip) carry no vertex, their children do."""
    bones = [(int(parent), child) for child, parent in enumerate(parents) if parent >= 0
             and np.hypot(*(positions[child] - positions[parent])) >= SHORT_BONE * height_px]
    if not bones:
        raise AnimationError("glTF: the skeleton has no bone long enough to carry the mesh")
    start = positions[[p for p, _ in bones]]
    direction = positions[[c for _, c in bones]] - start
    along = np.clip(((vertices[:, None] - start[None]) * direction[None]).sum(-1)
                    / (direction * direction).sum(-1)[None], 0.0, 1.0)
    distance = np.linalg.norm(vertices[:, None] - (start[None] + along[..., None] * direction[None]), axis=-1)
    nearest = np.argsort(distance, axis=1, kind="stable")[:, :JOINTS_PER_VERTEX]
    closest = np.take_along_axis(distance, nearest, axis=1)
    weights = np.exp(-(closest - closest[:, :1]) / (BLEND * height_px))
    weights /= weights.sum(axis=1, keepdims=True)
    joints = np.array([c for _, c in bones])[nearest]
    return joints.astype(np.uint16), weights.astype(np.float32)


def _to_model(points: np.ndarray, unit_px: float, origin: np.ndarray) -> np.ndarray:
    """Texture pixels (x right, y down) to model units (x right, y up, the character's height 1)."""
    points = (np.asarray(points, np.float64) - origin) / unit_px
    return np.stack([points[..., 0], -points[..., 1]], axis=-1)


def joint_transforms(positions: np.ndarray, parents: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per frame and joint (``positions`` ``(F, J, 2)`` in model units): translation ``(F, J, 3)``, rotation
    quaternion ``(F, J, 4)`` (x, y, z, w, about z), scale ``(F, J, 3)`` (ones: the caller sets the stretch) and bone
    length ``(F, J)`` of the joint's node (see the module docstring); the root's node sits at the root, unturned."""
    frames, joints = positions.shape[:2]
    translation = np.zeros((frames, joints, 3), np.float64)
    angle = np.zeros((frames, joints), np.float64)
    length = np.ones((frames, joints), np.float64)
    for child in range(joints):
        parent = int(parents[child])
        if parent < 0:
            translation[:, child, :2] = positions[:, child]
            continue
        bone = positions[:, child] - positions[:, parent]
        translation[:, child, :2] = positions[:, parent]
        angle[:, child] = np.arctan2(bone[:, 1], bone[:, 0])
        length[:, child] = np.hypot(bone[:, 0], bone[:, 1])
    # Unwrapped, so that linear interpolation between keys turns the short way.
    angle = np.unwrap(angle, axis=0)
    rotation = np.zeros((frames, joints, 4), np.float64)
    rotation[..., 2], rotation[..., 3] = np.sin(angle / 2.0), np.cos(angle / 2.0)
    scale = np.ones((frames, joints, 3), np.float64)
    return translation, rotation, scale, length


def _matrices(translation: np.ndarray, rotation: np.ndarray, stretch: np.ndarray) -> np.ndarray:
    """``(..., 4, 4)`` T @ R(z) @ S(stretch along x) for node transforms (column vectors)."""
    cos = rotation[..., 3] ** 2 - rotation[..., 2] ** 2
    sin = 2.0 * rotation[..., 2] * rotation[..., 3]
    out = np.zeros(translation.shape[:-1] + (4, 4), np.float64)
    out[..., 0, 0], out[..., 0, 1] = cos * stretch, -sin
    out[..., 1, 0], out[..., 1, 1] = sin * stretch, cos
    out[..., 2, 2] = out[..., 3, 3] = 1.0
    out[..., :3, 3] = translation
    return out


def write_gltf(path: str | os.PathLike, rigged, joint_positions: np.ndarray, fps: float,
               draw_order=None) -> Path:
    """Write ``rigged`` (a :class:`~amateur_drawings.animate.animation.RiggedCharacter`) posed by ``joint_positions``
    (``(F, J, 2)`` texture pixels per frame, e.g. ``clip.retargeted[0].joint_positions``) at ``fps`` as a ``.glb``,
    atomically. ``draw_order``: the body parts' order of the first frame (the layering), default skeleton order."""
    import pygltflib as gltf
    from PIL import Image

    path = Path(path)
    if path.suffix.lower() != ".glb":
        raise AnimationError(f"{path}: a glTF binary ends in .glb")
    mesh, character = rigged.mesh, rigged.character
    skeleton = character.skeleton
    joint_positions = np.asarray(joint_positions, np.float64)
    if joint_positions.ndim != 3 or joint_positions.shape[1:] != (len(skeleton.names), 2) or not len(joint_positions):
        raise AnimationError(f"{path}: joint positions must be (frames, {len(skeleton.names)}, 2), got "
                             f"{joint_positions.shape}")
    if not np.isfinite(joint_positions).all():
        raise AnimationError(f"{path}: joint positions are not all finite")
    texture = rigged.renderer.texture
    height_px, width_px = texture.shape[:2]
    unit_px = float(max(np.ptp(mesh.vertices[:, 1]), 1.0))
    origin = np.array([mesh.vertices[:, 0].mean(), mesh.vertices[:, 1].max()])  # between the feet
    rest = _to_model(skeleton.positions[None], unit_px, origin)
    posed = _to_model(joint_positions, unit_px, origin)
    num_joints = len(skeleton.names)
    rest_t, rest_r, _, rest_len = joint_transforms(rest, skeleton.parents)
    t, r, s, length = joint_transforms(posed, skeleton.parents)
    # A bone stretches with its projected length (foreshortened limbs), within STRETCH_RANGE; a short bone (the
    # root to a hip) does not: its stretch would swing the far vertices it carries.
    stretch = np.clip(length / np.maximum(rest_len, 1e-9), *STRETCH_RANGE)
    stretch[:, (skeleton.parents < 0) | (rest_len[0] < SHORT_BONE)] = 1.0
    s[..., 0] = stretch
    inverse_bind = np.linalg.inv(_matrices(rest_t[0], rest_r[0], np.ones(num_joints)))  # (J, 4, 4)

    joints, weights = skin_weights(mesh.vertices, skeleton.positions, skeleton.parents, unit_px)
    uv = mesh.texture_coordinates(width_px, height_px).astype(np.float32)
    positions2 = _to_model(mesh.vertices, unit_px, origin)
    order = [int(g) for g in (draw_order if draw_order is not None else range(num_joints))]
    layer = {group: rank for rank, group in enumerate(order)}

    blob = bytearray()
    views, accessors = [], []

    def add(array: np.ndarray, kind: str, component: int, target: int | None = None, bounds: bool = False) -> int:
        while len(blob) % 4:
            blob.append(0)
        data = np.ascontiguousarray(array).tobytes()
        views.append(gltf.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(data), target=target))
        blob.extend(data)
        accessor = gltf.Accessor(bufferView=len(views) - 1, componentType=component, count=len(array), type=kind)
        if bounds:
            columns = np.asarray(array).reshape(len(array), -1)
            accessor.min, accessor.max = columns.min(axis=0).tolist(), columns.max(axis=0).tolist()
        accessors.append(accessor)
        return len(accessors) - 1

    primitives = []
    for group in sorted(set(int(g) for g in mesh.groups), key=lambda g: layer.get(g, len(order))):
        members = mesh.triangles[mesh.groups == group]
        used, local = np.unique(members, return_inverse=True)
        z = np.full(len(used), LAYER_STEP * layer.get(group, len(order)))
        points = np.column_stack([positions2[used], z]).astype(np.float32)
        attributes = gltf.Attributes(
            POSITION=add(points, gltf.VEC3, gltf.FLOAT, gltf.ARRAY_BUFFER, bounds=True),
            TEXCOORD_0=add(uv[used], gltf.VEC2, gltf.FLOAT, gltf.ARRAY_BUFFER),
            JOINTS_0=add(joints[used], gltf.VEC4, gltf.UNSIGNED_SHORT, gltf.ARRAY_BUFFER),
            WEIGHTS_0=add(weights[used], gltf.VEC4, gltf.FLOAT, gltf.ARRAY_BUFFER))
        indices = local.reshape(-1).astype(np.uint32)
        primitives.append(gltf.Primitive(attributes=attributes, material=0, mode=gltf.TRIANGLES,
                                         indices=add(indices, gltf.SCALAR, gltf.UNSIGNED_INT,
                                                     gltf.ELEMENT_ARRAY_BUFFER)))
    inverse_bind_accessor = add(inverse_bind.transpose(0, 2, 1).reshape(num_joints, 16).astype(np.float32),
                                gltf.MAT4, gltf.FLOAT)
    png = io.BytesIO()
    Image.fromarray(texture, "RGBA").save(png, format="PNG")
    while len(blob) % 4:
        blob.append(0)
    views.append(gltf.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(png.getvalue())))
    blob.extend(png.getvalue())
    image_view = len(views) - 1

    # Nodes: 0 the mesh, 1 the skeleton root, 2.. one per joint.
    joint_nodes = list(range(2, 2 + num_joints))
    nodes = [gltf.Node(name=character.name or "character", mesh=0, skin=0),
             gltf.Node(name="skeleton", children=joint_nodes)]
    for j, name in enumerate(skeleton.names):
        nodes.append(gltf.Node(name=name, translation=t[0, j].tolist(), rotation=r[0, j].tolist(),
                               scale=s[0, j].tolist()))
    frames = len(joint_positions)
    times = add((np.arange(frames) / float(fps)).astype(np.float32), gltf.SCALAR, gltf.FLOAT, bounds=True)
    samplers, channels = [], []
    for j in range(num_joints):
        for target_path, values, kind in (("translation", t[:, j], gltf.VEC3), ("rotation", r[:, j], gltf.VEC4),
                                          ("scale", s[:, j], gltf.VEC3)):
            samplers.append(gltf.AnimationSampler(input=times, output=add(values.astype(np.float32), kind,
                                                                          gltf.FLOAT), interpolation="LINEAR"))
            channels.append(gltf.AnimationChannel(sampler=len(samplers) - 1,
                                                  target=gltf.AnimationChannelTarget(node=2 + j, path=target_path)))
    document = gltf.GLTF2(
        asset=gltf.Asset(version="2.0", generator="amateur-drawings"),
        scene=0, scenes=[gltf.Scene(nodes=[0, 1])], nodes=nodes,
        meshes=[gltf.Mesh(name="drawing", primitives=primitives)],
        skins=[gltf.Skin(name="rig", joints=joint_nodes, skeleton=1, inverseBindMatrices=inverse_bind_accessor)],
        materials=[gltf.Material(name="drawing", doubleSided=True, alphaMode=gltf.MASK, alphaCutoff=0.5,
                                 pbrMetallicRoughness=gltf.PbrMetallicRoughness(
                                     baseColorTexture=gltf.TextureInfo(index=0), metallicFactor=0.0,
                                     roughnessFactor=1.0),
                                 extensions={"KHR_materials_unlit": {}})],
        extensionsUsed=["KHR_materials_unlit"],
        textures=[gltf.Texture(source=0, sampler=0)],
        samplers=[gltf.Sampler(magFilter=gltf.LINEAR, minFilter=gltf.LINEAR, wrapS=gltf.CLAMP_TO_EDGE,
                               wrapT=gltf.CLAMP_TO_EDGE)],
        images=[gltf.Image(bufferView=image_view, mimeType="image/png")],
        animations=[gltf.Animation(name="motion", samplers=samplers, channels=channels)],
        accessors=accessors, bufferViews=views, buffers=[gltf.Buffer(byteLength=len(blob))])
    document.set_binary_blob(bytes(blob))
    with atomic_path(path, suffix=".glb") as tmp:
        document.save_binary(str(tmp))
    return path
