#!/usr/bin/python3
"""Converts one 4D-DRESS scan frame (Wang et al., CVPR 2024) into what `dama import` reads: a
textured or vertex-coloured mesh, one dama label per face and the frame's SMPL-X fit as body.npz.

Usage
-----
  scripts/convert_4ddress.py --take 4D-DRESS/00122/Outer/Take9 --frame 11 --out DIR
  scripts/convert_4ddress.py --mesh MESH.pkl [--atlas ATLAS.pkl] --labels LABEL.pkl \\
      --smplx SMPLX.pkl --out DIR [--gender neutral|male|female]

then

  dama import --mesh DIR/mesh.obj --parts DIR/labels.npy --body smplx \\
      --model-path SMPLX_NEUTRAL.npz --body-params DIR/body.npz --out DATA

(DIR/mesh.ply instead of DIR/mesh.obj when the scan was written as PLY; take the SMPL-X model file
of body.npz's gender, SMPLX_MALE.npz / SMPLX_FEMALE.npz, when it is not neutral: the fits were made
with the subject's gendered model.) --parts is the per-face label array, in the written mesh's face
order; --body-params gives the importer the dataset's own fit to start from.

Only convert files you trust: pickles can run code when loaded.

The release's layout (what this script reads), per take folder <subject>/<Inner|Outer>/Take<k>
------------------------------------------------------------------------------------------------
Established from the dataset's official repository, github.com/eth-ait/4d-dress: dataset/README.md
("Dataset structure"), dataset/utility.py (load_pickle, SURFACE_LABEL), dataset/visualize.py and
dataset/postprocess.py (how the scan, atlas, labels and SMPL-X files are read), and
4dhumanparsing/lib/utility/dataset.py and render.py (load_scan_mesh, the multi-view renderer); plus
loaders of other projects that read the same files (a 4D-DRESS dataset class building SMPL-X with
smplx.create(..., num_betas=10, num_pca_comps=12), and X-Avatar's X-Humans prepare script, same lab,
same mesh/atlas pickle format, whose OBJ export writes vt = uvs with the atlas flipped top-bottom).

  basic_info.pkl                      dict: 'scan_frames' (frame names, '00011', ...), 'gender'
                                      ('male'/'female'), 'rotation' (3x3, applied by the release's
                                      viewer only, "to view front"), 'offset'.
  Meshes_pkl/mesh-f<frame>.pkl        dict:
      'vertices'  (V,3) float         scan vertices, metres, +y up (the release's parser
                                      renders the bbox-centred scan with up=(0,1,0) in an
                                      orthographic frame of its x/y extent + 0.1, about +-1; other
                                      loaders subtract the SMPL-X 'transl' from them directly).
      'faces'     (F,3) int           0-based triangle indices (~80k faces).
      'colors'    (V,3|4) uint8       per-vertex RGB(A) 0..255; may be absent (the release then
                                      samples them from the atlas).
      'normals'   (V,3) float         per-vertex normals (not used: dama computes its own).
      'uvs'       (V,2) float         per-VERTEX texture coordinates (vertices are split at UV
                                      seams), u right, v up, the OBJ convention: v = 0 is the
                                      image's BOTTOM row as shown (see the atlas).
  Meshes_pkl/atlas-f<frame>.pkl       the texture atlas: a bare (H,W,3) uint8 array, (1024,1024,3)
                                      in the README, possibly smaller (the release resizes it to
                                      1024 before rendering). It is stored BOTTOM-UP: array row r
                                      holds v = (r + 0.5) / H. The release flips it top-bottom
                                      (PIL FLIP_TOP_BOTTOM) before giving it with 'uvs' to trimesh
                                      or pytorch3d, which sample at image row (1 - v) * H.
  Semantic/labels/label-f<frame>.pkl  dict: 'scan_labels' (V,) int, one label per scan vertex:
                                      0 skin, 1 hair, 2 shoe, 3 upper, 4 lower, 5 outer
                                      (SURFACE_LABEL; Inner outfits use 0..4). The parsing code can
                                      add a 'sock' label 6, which is not among the released names.
  SMPLX/mesh-f<frame>_smplx.pkl       dict of numpy arrays, per frame: 'betas' (10),
                                      'global_orient' (3), 'body_pose' (63), 'transl' (3),
                                      'left_hand_pose', 'right_hand_pose' (12 PCA coefficients by
                                      the loaders above, or 45 axis-angle), 'jaw_pose',
                                      'leye_pose', 'reye_pose' (3), 'expression' (10). Loaders
                                      concatenate them along axis 0, i.e. they are 1-D; a leading
                                      batch dimension of 1 ((1,63)) and per-joint shapes ((21,3))
                                      are accepted too. The fit lives in the scan's frame (the same
                                      metres, +y up).

What is written into DIR (atomically: a temporary sibling folder renamed at the end; an existing
non-empty DIR is refused unless --overwrite, and then replaced only once everything is written)
------------------------------------------------------------------------------------------------
  mesh.obj, mesh.mtl, texture.png     when the scan has uvs and an atlas (the default): `v x y z`
                                      (with `r g b` in 0..1 appended when the scan also has vertex
                                      colours, which dama's OBJ reader keeps; --no-vertex-colors
                                      drops them), `vt u v` exactly the release's uvs, `usemtl`,
                                      `f a/a b/b c/c` 1-based (per-corner uvs (F,3,2) get one vt per
                                      corner). texture.png is the atlas flipped top-bottom, 8-bit
                                      RGB, so it is the image as viewed and OBJ's v = 0 is its
                                      bottom row: texture.png[row int((1 - v) * H), col int(u * W)]
                                      is atlas[row int(v * H), col int(u * W)]. mesh.mtl: Kd 1 1 1,
                                      map_Kd texture.png.
  mesh.ply                            otherwise, when the scan has per-vertex colours (or with
                                      --format ply: colours then sampled from the atlas at the
                                      vertex uvs if the scan has none): binary little-endian (ASCII
                                      with --ply-ascii), float x y z, uchar red green blue, faces
                                      as uchar-counted int lists.
  labels.npy                          (F) uint8, per face of the written mesh in its face order, in
                                      dama's ids (0 background, 1 skin, 2 hair, 3 shoes, 4 upper,
                                      5 lower, 6 outer; 4D-DRESS id + 1). A face takes the label
                                      that at least two of its three vertices carry; when all
                                      three differ it takes the outermost of them in the order
                                      skin < hair < shoes < lower < upper < outer (hair above skin;
                                      a garment over another wins, as at a hem the outer layer is
                                      what is seen).
  body.npz                            numpy.savez, every key 1-D float32 (the fit's arrays
                                      flattened, batch dimension of 1 dropped), same names as the
                                      release: betas <- betas, expression <- expression,
                                      global_orient (3) <- global_orient, body_pose (63) <-
                                      body_pose, jaw_pose/leye_pose/reye_pose (3) <- the same,
                                      left_hand_pose/right_hand_pose (45 axis-angle or K PCA
                                      coefficients, passed through) <- the same, transl (3) <-
                                      transl; gender: a string array. Missing face/hand/expression
                                      keys are written as zeros (warned, listed in convert.json);
                                      missing betas/global_orient/body_pose/transl are errors.
  convert.json                        the source files, vertex and face counts, the per-face label
                                      histogram by dama name, the faces decided by the tie rule,
                                      the scan's bounding box, the unit/axis/uv/hand choices and
                                      the `dama import` command to run next.

Assumptions (not establishable from the release; options where a choice exists)
-------------------------------------------------------------------------------
  - No transform is applied: the scan and the fit are kept in the capture frame (metres, +y up),
    the frame dama uses. basic_info's 'rotation' is a viewing rotation and is not applied
    (rotating the scan would need the same rotation of the fit about its pelvis joint, which
    depends on the body model). A warning is printed when the scan's extent along y is not
    that of a person in metres (0.5 .. 2.5).
  - Hand poses of K != 45 values are SMPL-X PCA coefficients, to be decoded with the model file's
    hand components. Whether the fits used flat_hand_mean is not recorded; smplx's default is
    False (the hand mean is added), which is also dama's default; if hands come out wrong, try
    dama's --flat-hand-mean.
  - Gender: --gender, else a 'gender' string in the SMPL-X pickle, else basic_info.pkl's 'gender'
    (with --take or --basic-info), else neutral.
  - Labels outside 0..5 (e.g. 'sock' 6) are an error unless --unknown-label maps them to a dama
    label.
  - Pickles written by Python 2 are read with encoding='latin1'; numpy 2 pickles ('numpy._core')
    load under numpy 1 too.

Errors (a missing file, a missing key, a wrong shape or dtype, a label count that is not the vertex
count, face indices out of range, an existing output) print one line on stderr naming the file and
the problem, exit with status 2 and leave nothing behind in DIR.
"""
import argparse
import json
import os
import pickle
import shutil
import struct
import sys
import tempfile
import zlib
from pathlib import Path

import numpy as np

DAMA_LABELS = ["background", "skin", "hair", "shoes", "upper", "lower", "outer"]
DDRESS_LABELS = ["skin", "hair", "shoe", "upper", "lower", "outer"]  # 4D-DRESS SURFACE_LABEL
DDRESS_TO_DAMA = np.array([1, 2, 3, 4, 5, 6], dtype=np.uint8)  # 4D-DRESS id -> dama id
# Tie rank by dama id (higher = outer): background < skin < hair < shoes < lower < upper < outer.
TIE_RANK = np.array([-1, 0, 1, 2, 4, 3, 5])

# SMPL-X keys: (name, required size or None for any, required key?)
SMPLX_FIELDS = [
    ("betas", None, True),
    ("expression", None, False),
    ("global_orient", 3, True),
    ("body_pose", 63, True),
    ("jaw_pose", 3, False),
    ("leye_pose", 3, False),
    ("reye_pose", 3, False),
    ("left_hand_pose", "hand", False),
    ("right_hand_pose", "hand", False),
    ("transl", 3, True),
]
ZERO_DEFAULT = {"expression": 10, "jaw_pose": 3, "leye_pose": 3, "reye_pose": 3,
                "left_hand_pose": 45, "right_hand_pose": 45}


class ConvertError(Exception):
    """One line for stderr: the file and what is wrong with it."""

    def __init__(self, path, message):
        super().__init__(f"{path}: {message}")


def warn(message):
    print(f"convert_4ddress: warning: {message}", file=sys.stderr)


# ----------------------------------------------------------------------------------------------
# Reading


class _Unpickler(pickle.Unpickler):
    """Maps numpy 2's module names onto numpy 1's, so newer pickles load with Debian's numpy."""

    def find_class(self, module, name):
        if module == "numpy._core" or module.startswith("numpy._core."):
            try:
                return super().find_class(module, name)
            except ModuleNotFoundError:
                module = "numpy.core" + module[len("numpy._core"):]
        return super().find_class(module, name)


def load_pickle(path, what):
    path = Path(path)
    if not path.is_file():
        raise ConvertError(path, f"missing file ({what})" if not path.exists()
                           else f"not a file ({what})")
    for encoding in ("ASCII", "latin1"):
        try:
            with open(path, "rb") as f:
                return _Unpickler(f, encoding=encoding).load()
        except UnicodeDecodeError:
            continue
        except ModuleNotFoundError as e:
            raise ConvertError(path, f"unpickling needs the Python module '{e.name}', which is not "
                                     f"installed (numpy arrays expected)")
        except Exception as e:  # noqa: BLE001 - any unpickling failure is the file's fault
            raise ConvertError(path, f"not a readable pickle ({type(e).__name__}: {e})")
    raise ConvertError(path, "not a readable pickle (undecodable strings)")


def require_key(data, key, path, what):
    if not isinstance(data, dict):
        raise ConvertError(path, f"expected a dict ({what}), found {type(data).__name__}")
    if key not in data:
        keys = ", ".join(sorted(map(str, data.keys()))) or "none"
        raise ConvertError(path, f"missing key '{key}' ({what}; keys: {keys})")
    return data[key]


def numeric(value, path, key):
    if hasattr(value, "detach") and hasattr(value, "cpu"):  # a torch tensor, if torch was there
        value = value.detach().cpu().numpy()
    try:
        array = np.asarray(value)
    except Exception as e:  # noqa: BLE001
        raise ConvertError(path, f"'{key}' is not an array ({e})")
    if array.dtype.kind not in "biuf":
        raise ConvertError(path, f"'{key}' has dtype {array.dtype}, expected numbers")
    return array


def matrix(value, path, key, cols, kinds="biuf"):
    array = numeric(value, path, key)
    if array.ndim == 3 and array.shape[0] == 1:
        array = array[0]
    if array.ndim != 2 or array.shape[1] not in cols or array.shape[0] == 0:
        want = " or ".join(f"(N,{c})" for c in cols)
        raise ConvertError(path, f"'{key}' has shape {array.shape}, expected {want}")
    if array.dtype.kind not in kinds:
        raise ConvertError(path, f"'{key}' has dtype {array.dtype}, expected integers")
    if array.dtype.kind == "f" and not np.all(np.isfinite(array)):
        raise ConvertError(path, f"'{key}' holds NaN or infinite values")
    return array


def to_uint8_colors(array):
    """(N,C) colours, uint8 or float in 0..1 or 0..255 -> (N,3) uint8."""
    rgb = array[..., :3]
    if rgb.dtype == np.uint8:
        return np.ascontiguousarray(rgb)
    scale = 255.0 if rgb.dtype.kind == "f" and rgb.size and rgb.max() <= 1.0 else 1.0
    rgb = rgb.astype(np.float64) * scale
    return np.clip(np.rint(rgb), 0, 255).astype(np.uint8)


def read_mesh(path):
    data = load_pickle(path, "scan mesh")
    vertices = matrix(require_key(data, "vertices", path, "scan mesh"), path, "vertices", (3,))
    faces = matrix(require_key(data, "faces", path, "scan mesh"), path, "faces", (3,), kinds="iu")
    faces = faces.astype(np.int64)
    n = len(vertices)
    bad = faces[(faces < 0) | (faces >= n)]
    if bad.size:
        raise ConvertError(path, f"'faces' holds index {int(bad[0])}, outside the {n} vertices")
    mesh = {"vertices": vertices.astype(np.float64), "faces": faces, "colors": None, "uvs": None,
            "uv_layout": None}
    if data.get("colors") is not None:
        colors = matrix(data["colors"], path, "colors", (3, 4))
        if len(colors) != n:
            raise ConvertError(path, f"'colors' has {len(colors)} rows for {n} vertices")
        mesh["colors"] = to_uint8_colors(colors)
    if data.get("uvs") is not None:
        uvs = numeric(data["uvs"], path, "uvs")
        if uvs.ndim == 2 and uvs.shape == (n, 2):
            mesh["uv_layout"] = "per-vertex"
        elif uvs.ndim == 3 and uvs.shape == (len(faces), 3, 2):
            mesh["uv_layout"] = "per-corner"
            uvs = uvs.reshape(-1, 2)
        else:
            raise ConvertError(path, f"'uvs' has shape {uvs.shape}, expected ({n},2) per vertex "
                                     f"or ({len(faces)},3,2) per face corner")
        if not np.all(np.isfinite(uvs)):
            raise ConvertError(path, "'uvs' holds NaN or infinite values")
        mesh["uvs"] = uvs.astype(np.float64)
    return mesh


def read_atlas(path):
    data = load_pickle(path, "texture atlas")
    if isinstance(data, dict):  # tolerate a dict holding one image array
        arrays = [v for v in data.values() if isinstance(v, np.ndarray) and v.ndim in (2, 3)]
        if len(arrays) != 1:
            raise ConvertError(path, "expected the atlas image as an (H,W,3) array, found a dict "
                                     f"with keys {', '.join(map(str, data.keys()))}")
        data = arrays[0]
    image = numeric(data, path, "atlas")
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] not in (1, 3, 4) or min(image.shape[:2]) == 0:
        raise ConvertError(path, f"atlas has shape {image.shape}, expected (H,W,3)")
    if image.shape[2] == 1:
        image = np.repeat(image, 3, axis=2)
    if image.dtype.kind == "f" and not np.all(np.isfinite(image)):
        raise ConvertError(path, "atlas holds NaN or infinite values")
    h, w = image.shape[:2]
    return to_uint8_colors(image.reshape(h * w, -1)).reshape(h, w, 3)


def read_labels(path, n_vertices, unknown_label):
    data = load_pickle(path, "scan labels")
    labels = numeric(require_key(data, "scan_labels", path, "scan labels"), path, "scan_labels")
    labels = labels.reshape(-1) if labels.ndim == 2 and 1 in labels.shape else labels
    if labels.ndim != 1:
        raise ConvertError(path, f"'scan_labels' has shape {labels.shape}, expected (V,)")
    if len(labels) != n_vertices:
        raise ConvertError(path, f"'scan_labels' has {len(labels)} labels but the scan mesh has "
                                 f"{n_vertices} vertices")
    if labels.dtype.kind == "f":
        if not np.all(np.isfinite(labels)) or np.any(labels != np.round(labels)):
            raise ConvertError(path, "'scan_labels' holds non-integer values")
    labels = labels.astype(np.int64)
    known = (labels >= 0) & (labels < len(DDRESS_LABELS))
    dama = np.zeros(len(labels), dtype=np.uint8)
    dama[known] = DDRESS_TO_DAMA[labels[known]]
    if not np.all(known):
        odd = ", ".join(str(v) for v in np.unique(labels[~known])[:8])
        if unknown_label is None:
            raise ConvertError(path, f"'scan_labels' holds ids outside 0..5 ({odd}; "
                                     f"0 skin .. 5 outer); map them with --unknown-label")
        dama[~known] = DAMA_LABELS.index(unknown_label)
    return labels, dama


def flat_param(value, path, key, size):
    array = numeric(value, path, key).astype(np.float64)
    shape = array.shape
    if array.ndim >= 2 and shape[0] == 1:
        array = array[0]  # the batch dimension
    if array.ndim >= 2 and shape[0] != 1 and size is None:
        raise ConvertError(path, f"'{key}' has shape {shape}, expected (N,) or (1,N)")
    flat = array.reshape(-1)
    if size == "hand":
        if flat.size == 0 or flat.size > 45 or (flat.size != 45 and array.ndim > 1):
            raise ConvertError(path, f"'{key}' has shape {shape}, expected (45,) axis-angle or "
                                     f"(K,) PCA coefficients, K < 45 (optionally (1,...))")
    elif size is not None and flat.size != size:
        raise ConvertError(path, f"'{key}' has shape {shape}, expected {size} values "
                                 f"(({size},) or (1,{size}))")
    if size is None and flat.size == 0:
        raise ConvertError(path, f"'{key}' is empty")
    if not np.all(np.isfinite(flat)):
        raise ConvertError(path, f"'{key}' holds NaN or infinite values")
    return flat.astype(np.float32)


def read_smplx(path):
    data = load_pickle(path, "SMPL-X fit")
    if not isinstance(data, dict):
        raise ConvertError(path, f"expected a dict (SMPL-X fit), found {type(data).__name__}")
    params, zeros = {}, []
    for key, size, required in SMPLX_FIELDS:
        if key not in data or data[key] is None:
            if required:
                keys = ", ".join(sorted(map(str, data.keys())))
                raise ConvertError(path, f"missing key '{key}' (SMPL-X fit; keys: {keys})")
            params[key] = np.zeros(ZERO_DEFAULT[key], dtype=np.float32)
            zeros.append(key)
            continue
        params[key] = flat_param(data[key], path, key, size)
    gender = data.get("gender")
    if isinstance(gender, np.ndarray) and gender.dtype.kind in "US":
        gender = str(gender.reshape(-1)[0]) if gender.size else None
    if isinstance(gender, bytes):
        gender = gender.decode("latin1")
    return params, zeros, normal_gender(gender)


def normal_gender(value):
    if not isinstance(value, str):
        return None
    g = value.strip().lower()
    return {"m": "male", "f": "female", "n": "neutral"}.get(g, g) if g in (
        "m", "f", "n", "male", "female", "neutral") else None


# ----------------------------------------------------------------------------------------------
# Labels


def face_labels(vertex_dama, faces):
    """Majority of the three corner labels; three different ones -> the outermost (TIE_RANK)."""
    a, b, c = (vertex_dama[faces[:, k]] for k in range(3))
    out = np.where((a == b) | (a == c), a, np.where(b == c, b, 0)).astype(np.uint8)
    tie = (a != b) & (a != c) & (b != c)
    if np.any(tie):
        corners = np.stack([a[tie], b[tie], c[tie]], axis=1)
        best = np.argmax(TIE_RANK[corners], axis=1)
        out[tie] = corners[np.arange(len(corners)), best]
    return out, int(np.count_nonzero(tie))


# ----------------------------------------------------------------------------------------------
# Writing


def png_bytes(rgb):
    """8-bit RGB PNG: IHDR, one zlib IDAT of filter-0 rows, IEND, each chunk with its CRC."""
    h, w, _ = rgb.shape
    raw = np.zeros((h, 1 + 3 * w), dtype=np.uint8)  # filter byte 0 ("None") per row
    raw[:, 1:] = rgb.reshape(h, 3 * w)

    def chunk(kind, payload):
        return (struct.pack(">I", len(payload)) + kind + payload
                + struct.pack(">I", zlib.crc32(kind + payload) & 0xFFFFFFFF))

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)  # 8 bits, colour type 2 (RGB)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr)
            + chunk(b"IDAT", zlib.compress(raw.tobytes(), 6)) + chunk(b"IEND", b""))


def rows_text(fmt, array):
    if len(array) == 0:
        return ""
    return (fmt * len(array)) % tuple(array.reshape(-1).tolist())


def write_obj(folder, mesh, texture, vertex_colors):
    v, f = mesh["vertices"], mesh["faces"]
    parts = ["# 4D-DRESS scan converted by scripts/convert_4ddress.py (metres, +y up)\n"]
    if texture is not None:
        parts.append("mtllib mesh.mtl\n")
    if vertex_colors is not None:
        parts.append(rows_text("v %.6f %.6f %.6f %.4f %.4f %.4f\n",
                               np.hstack([v, vertex_colors.astype(np.float64) / 255.0])))
    else:
        parts.append(rows_text("v %.6f %.6f %.6f\n", v))
    if texture is not None:
        parts.append(rows_text("vt %.6f %.6f\n", mesh["uvs"]))
        parts.append("usemtl scan\n")
        if mesh["uv_layout"] == "per-vertex":
            corners = np.stack([f, f], axis=2) + 1
        else:
            vt = np.arange(3 * len(f), dtype=np.int64).reshape(-1, 3)
            corners = np.stack([f, vt], axis=2) + 1
        parts.append(rows_text("f %d/%d %d/%d %d/%d\n", corners))
    else:
        parts.append(rows_text("f %d %d %d\n", f + 1))
    (folder / "mesh.obj").write_text("".join(parts))
    if texture is not None:
        (folder / "mesh.mtl").write_text(
            "# scripts/convert_4ddress.py\nnewmtl scan\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\n"
            "d 1\nillum 1\nmap_Kd texture.png\n")
        (folder / "texture.png").write_bytes(png_bytes(texture))


def write_ply(folder, mesh, colors, ascii_format):
    v, f = mesh["vertices"], mesh["faces"]
    header = ["ply", "format ascii 1.0" if ascii_format else "format binary_little_endian 1.0",
              "comment 4D-DRESS scan converted by scripts/convert_4ddress.py (metres, +y up)",
              f"element vertex {len(v)}", "property float x", "property float y",
              "property float z", "property uchar red", "property uchar green",
              "property uchar blue", f"element face {len(f)}",
              "property list uchar int vertex_indices", "end_header"]
    head = ("\n".join(header) + "\n").encode("ascii")
    if ascii_format:
        body = rows_text("%.6f %.6f %.6f %d %d %d\n",
                         np.hstack([v, colors.astype(np.float64)])).encode("ascii")
        body += rows_text("3 %d %d %d\n", f).encode("ascii")
    else:
        vert = np.zeros(len(v), dtype=[("p", "<f4", 3), ("c", "u1", 3)])
        vert["p"], vert["c"] = v, colors
        face = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", 3)])
        face["n"], face["i"] = 3, f
        body = vert.tobytes() + face.tobytes()
    (folder / "mesh.ply").write_bytes(head + body)


def sample_atlas(atlas, uvs):
    """Nearest texel of the (bottom-up stored) atlas at per-vertex uvs: row int(v*H)."""
    h, w = atlas.shape[:2]
    col = np.clip(np.floor(uvs[:, 0] * w).astype(np.int64), 0, w - 1)
    row = np.clip(np.floor(uvs[:, 1] * h).astype(np.int64), 0, h - 1)
    return atlas[row, col]


# ----------------------------------------------------------------------------------------------
# Command line


class OneLineParser(argparse.ArgumentParser):
    def error(self, message):
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        sys.exit(2)


def parse_args(argv):
    p = OneLineParser(prog="convert_4ddress.py",
                      description="4D-DRESS frame -> mesh, per-face labels and body.npz for "
                                  "`dama import` (see the module docstring for the layout).")
    p.add_argument("--take", type=Path, help="a take folder (<subject>/<Inner|Outer>/Take<k>)")
    p.add_argument("--frame", help="frame number (11 or 00011) within --take")
    p.add_argument("--mesh", type=Path, help="Meshes_pkl/mesh-fXXXXX.pkl")
    p.add_argument("--atlas", type=Path,
                   help="Meshes_pkl/atlas-fXXXXX.pkl (default: the mesh's sibling, if present)")
    p.add_argument("--labels", type=Path, help="Semantic/labels/label-fXXXXX.pkl")
    p.add_argument("--smplx", type=Path, help="SMPLX/mesh-fXXXXX_smplx.pkl")
    p.add_argument("--basic-info", type=Path,
                   help="basic_info.pkl, for the gender (default with --take: the take's)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--gender", choices=["neutral", "male", "female"],
                   help="body.npz gender (default: the fit's, else basic_info's, else neutral)")
    p.add_argument("--format", choices=["auto", "obj", "ply"], default="auto",
                   help="auto: OBJ+MTL+PNG with uvs and an atlas, else PLY with vertex colours")
    p.add_argument("--ply-ascii", action="store_true", help="write the PLY as ASCII")
    p.add_argument("--no-vertex-colors", action="store_true",
                   help="OBJ: do not append the scan's vertex colours to the v lines")
    p.add_argument("--unknown-label", choices=DAMA_LABELS,
                   help="dama label for 4D-DRESS ids outside 0..5 (default: an error)")
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty --out")
    args = p.parse_args(argv)
    if args.take is not None:
        if args.frame is None:
            p.error("--take needs --frame")
        frame = args.frame.strip()
        if not frame.isdigit():
            p.error(f"--frame {args.frame!r} is not a frame number")
        frame = f"{int(frame):05d}"
        args.frame = frame
        t = args.take
        args.mesh = args.mesh or t / "Meshes_pkl" / f"mesh-f{frame}.pkl"
        args.labels = args.labels or t / "Semantic" / "labels" / f"label-f{frame}.pkl"
        args.smplx = args.smplx or t / "SMPLX" / f"mesh-f{frame}_smplx.pkl"
        if args.basic_info is None and (t / "basic_info.pkl").is_file():
            args.basic_info = t / "basic_info.pkl"
    elif args.frame is not None:
        p.error("--frame needs --take")
    missing = [n for n in ("mesh", "labels", "smplx") if getattr(args, n) is None]
    if missing:
        p.error("give --take DIR --frame N, or " + ", ".join("--" + n for n in missing))
    if args.atlas is None:
        sibling = args.mesh.with_name(args.mesh.name.replace("mesh-f", "atlas-f", 1))
        if sibling != args.mesh and sibling.is_file():
            args.atlas = sibling
    return args


def check_out(out, overwrite):
    if out.exists() or out.is_symlink():
        if not out.is_dir():
            raise ConvertError(out, "exists and is not a folder")
        if any(out.iterdir()) and not overwrite:
            raise ConvertError(out, "exists and is not empty (give --overwrite to replace it)")


def convert(args):
    out = args.out
    check_out(out, args.overwrite)
    mesh = read_mesh(args.mesh)
    n_v, n_f = len(mesh["vertices"]), len(mesh["faces"])
    vertex_ids, vertex_dama = read_labels(args.labels, n_v, args.unknown_label)
    params, zeros, fit_gender = read_smplx(args.smplx)
    atlas = None
    fmt = args.format
    if args.atlas is not None and (fmt != "ply" or mesh["colors"] is None):
        atlas = read_atlas(args.atlas)
    if fmt == "auto":
        if mesh["uvs"] is not None and atlas is not None:
            fmt = "obj"
        elif mesh["colors"] is not None:
            fmt = "ply"
            if mesh["uvs"] is not None:
                warn(f"{args.mesh}: has uvs but no atlas was found; writing vertex colours (PLY)")
        else:
            fmt = "obj"
            warn(f"{args.mesh}: no atlas and no vertex colours; writing an untextured OBJ")
    texture, ply_colors = None, None
    if fmt == "obj" and mesh["uvs"] is not None and atlas is not None:
        texture = atlas[::-1]  # stored bottom-up -> the image as viewed (OBJ v=0 is the bottom)
    elif fmt == "obj" and args.format == "obj" and (mesh["uvs"] is None or atlas is None):
        what = "uvs" if mesh["uvs"] is None else "an atlas (--atlas)"
        raise ConvertError(args.mesh, f"--format obj needs {what} for the texture")
    if fmt == "ply":
        if mesh["colors"] is not None:
            ply_colors = mesh["colors"]
        elif mesh["uvs"] is not None and atlas is not None and mesh["uv_layout"] == "per-vertex":
            ply_colors = sample_atlas(atlas, mesh["uvs"])
        else:
            raise ConvertError(args.mesh, "--format ply needs vertex 'colors' or per-vertex uvs "
                                          "with an atlas")
    labels, ties = face_labels(vertex_dama, mesh["faces"])

    gender_source = "--gender"
    gender = args.gender
    if gender is None and fit_gender is not None:
        gender, gender_source = fit_gender, str(args.smplx)
    if gender is None and args.basic_info is not None:
        info = load_pickle(args.basic_info, "take info")
        g = normal_gender(info.get("gender") if isinstance(info, dict) else None)
        if g is not None:
            gender, gender_source = g, str(args.basic_info)
    if gender is None:
        gender, gender_source = "neutral", "default"
    for key in zeros:
        warn(f"{args.smplx}: no '{key}'; written as {ZERO_DEFAULT[key]} zeros")

    lo, hi = mesh["vertices"].min(axis=0), mesh["vertices"].max(axis=0)
    height = float(hi[1] - lo[1])
    if not 0.5 <= height <= 2.5:
        warn(f"{args.mesh}: the scan spans {height:.3g} along y; dama expects metres with +y up "
             f"(a person: 0.5 .. 2.5)")

    mesh_name = "mesh.obj" if fmt == "obj" else "mesh.ply"
    hands = {k: ("axis-angle 45" if params[k].size == 45 else f"pca {params[k].size}")
             for k in ("left_hand_pose", "right_hand_pose")}
    model_file = f"SMPLX_{gender.upper()}.npz"
    command = (f"dama import --mesh {out / mesh_name} --parts {out / 'labels.npy'} --body smplx "
               f"--model-path {model_file} --body-params {out / 'body.npz'} --out DATA")
    histogram = {name: int(np.count_nonzero(labels == i)) for i, name in enumerate(DAMA_LABELS)}
    vertex_hist = {name: int(np.count_nonzero(vertex_ids == i))
                   for i, name in enumerate(DDRESS_LABELS)}
    report = {
        "tool": "scripts/convert_4ddress.py",
        "dataset": "4D-DRESS (Wang et al., CVPR 2024)",
        "sources": {k: (str(Path(v).resolve()) if v is not None else None) for k, v in
                    (("mesh", args.mesh), ("atlas", args.atlas if atlas is not None else None),
                     ("labels", args.labels), ("smplx", args.smplx),
                     ("basic_info", args.basic_info))},
        "take": str(args.take.resolve()) if args.take is not None else None,
        "frame": args.frame,
        "outputs": {"mesh": mesh_name, "material": "mesh.mtl" if texture is not None else None,
                    "texture": "texture.png" if texture is not None else None,
                    "labels": "labels.npy", "body": "body.npz"},
        "vertices": n_v,
        "faces": n_f,
        "uvs": mesh["uv_layout"],
        "vertex_colors": mesh["colors"] is not None,
        "texture_size": [int(atlas.shape[1]), int(atlas.shape[0])] if texture is not None else None,
        "face_labels": histogram,
        "vertex_labels_4ddress": vertex_hist,
        "tie_faces": ties,
        "label_rule": "majority of the 3 vertex labels; 3 different: the outermost, "
                      "skin < hair < shoes < lower < upper < outer",
        "label_map": {DDRESS_LABELS[i]: DAMA_LABELS[DDRESS_TO_DAMA[i]] for i in range(6)},
        "unknown_label": args.unknown_label,
        "units": "metres (as released; no scaling)",
        "up_axis": "+y (as released; no rotation; basic_info 'rotation' not applied)",
        "bbox_min": [round(float(x), 6) for x in lo],
        "bbox_max": [round(float(x), 6) for x in hi],
        "uv_convention": "vt = the release's uvs (OBJ: v=0 is the image bottom); texture.png = "
                         "the atlas array flipped top-bottom (the release stores it bottom-up)",
        "body": {"model": "smplx", "gender": gender, "gender_source": gender_source,
                 "sizes": {k: int(v.size) for k, v in params.items()},
                 "hands": hands,
                 "flat_hand_mean": "unknown; smplx's default False (hand mean added) assumed",
                 "filled_with_zeros": zeros},
        "import_command": command,
    }

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        if fmt == "obj":
            write_obj(tmp, mesh, texture, None if args.no_vertex_colors else mesh["colors"])
        else:
            write_ply(tmp, mesh, ply_colors, args.ply_ascii)
        np.save(tmp / "labels.npy", labels)
        np.savez(tmp / "body.npz", **params, gender=np.array(gender))
        (tmp / "convert.json").write_text(json.dumps(report, indent=2) + "\n")
        os.chmod(tmp, 0o777 & ~current_umask())
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
            os.rename(out, old / "dir")
            os.rename(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, out)
    except OSError as e:
        shutil.rmtree(tmp, ignore_errors=True)
        raise ConvertError(e.filename or out, f"cannot write ({e.strerror or e})")
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise

    named = ", ".join(f"{k} {v}" for k, v in histogram.items() if v)
    print(f"{args.mesh.name}: {n_v} vertices, {n_f} faces -> {out / mesh_name}"
          + (f" (+ texture.png {atlas.shape[1]}x{atlas.shape[0]})" if texture is not None else ""))
    print(f"labels.npy: {named}; {ties} faces by the tie rule")
    print(f"body.npz: gender {gender} ({gender_source}), betas {params['betas'].size}, "
          f"hands {hands['left_hand_pose']}" + (f", zeros for {', '.join(zeros)}" if zeros else ""))
    print(f"next: {command}")


def current_umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        convert(args)
    except ConvertError as e:
        print(f"convert_4ddress: error: {str(e).replace(chr(10), ' ').replace(chr(13), ' ')}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
