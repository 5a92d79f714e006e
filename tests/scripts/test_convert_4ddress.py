"""scripts/convert_4ddress.py on tiny pickles laid out like the 4D-DRESS release: two subdivided
boxes (uvs into a 16x16 atlas) plus loose triangles for the label tie rule, per-vertex labels and a
per-frame SMPL-X fit."""
import collections
import json
import pickle
import struct
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "convert_4ddress.py"
PYTHON = "/usr/bin/python3"
ATLAS = 16
MARK_ROW, MARK_COL = 2, 9  # atlas array index (as stored) of the one pure-red texel
DAMA = ["background", "skin", "hair", "shoes", "upper", "lower", "outer"]
# Loose triangles: 4D-DRESS vertex labels (0 skin 1 hair 2 shoe 3 upper 4 lower 5 outer) -> dama.
TIE_CASES = [((0, 3, 5), 6), ((0, 1, 2), 3), ((4, 3, 0), 4), ((1, 0, 4), 5), ((3, 3, 5), 4),
             ((2, 4, 2), 3), ((5, 4, 3), 6)]


# ----------------------------------------------------------------------------------------------
# Fixtures in the release's layout


def box(lo, hi, first_chart, n=3):
    """A box whose 6 sides are (n+1)^2 grids of their own vertices, uvs at texel centres of a 4x4
    cell of the atlas per side (chart k -> cell k % 4, k // 4)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    verts, faces, uvs = [], [], []
    sides = [(0, 1, 2, 0), (0, 1, 2, 1), (0, 2, 1, 0), (0, 2, 1, 1), (1, 2, 0, 0), (1, 2, 0, 1)]
    t = np.linspace(0.0, 1.0, n + 1)
    for k, (a, b, c, end) in enumerate(sides):
        base = len(verts)
        cx, cy = (first_chart + k) % 4, (first_chart + k) // 4
        for j in range(n + 1):
            for i in range(n + 1):
                p = lo.copy()
                p[a] = lo[a] + t[i] * (hi[a] - lo[a])
                p[b] = lo[b] + t[j] * (hi[b] - lo[b])
                p[c] = hi[c] if end else lo[c]
                verts.append(p)
                uvs.append(((4 * cx + 0.5 + i) / ATLAS, (4 * cy + 0.5 + j) / ATLAS))
        for j in range(n):
            for i in range(n):
                q = base + j * (n + 1) + i
                faces += [(q, q + 1, q + n + 2), (q, q + n + 2, q + n + 1)]
    return np.array(verts), np.array(faces), np.array(uvs)


def scene():
    """Vertices, faces, uvs, 4D-DRESS vertex labels, vertex colours."""
    rng = np.random.default_rng(7)
    v1, f1, t1 = box((-0.2, 0.0, -0.15), (0.2, 0.9, 0.15), 0)
    v2, f2, t2 = box((-0.25, 0.9, -0.15), (0.25, 1.7, 0.15), 6)
    verts, faces, uvs = [v1, v2], [f1, f2 + len(v1)], [t1, t2]
    labels = [rng.integers(0, 6, len(v1) + len(v2))]
    n = len(v1) + len(v2)
    for k, (corner_labels, _) in enumerate(TIE_CASES):
        verts.append(np.array([[0.5 + 0.1 * k, 1.0, 0.0], [0.55 + 0.1 * k, 1.0, 0.0],
                               [0.5 + 0.1 * k, 1.05, 0.0]]))
        faces.append(np.array([[n, n + 1, n + 2]]))
        uvs.append(np.array([[(MARK_COL + 0.5) / ATLAS, (MARK_ROW + 0.5) / ATLAS],
                             [(12 + 0.5) / ATLAS, (13 + 0.5) / ATLAS],
                             [(14 + 0.5) / ATLAS, (12 + 0.5) / ATLAS]]))
        labels.append(np.array(corner_labels))
        n += 3
    verts = np.concatenate(verts).astype(np.float32)
    colors = rng.integers(0, 256, (len(verts), 4)).astype(np.uint8)
    colors[:, 3] = 255
    return verts, np.concatenate(faces).astype(np.int64), np.concatenate(uvs).astype(np.float32), \
        np.concatenate(labels).astype(np.int64), colors


def atlas_array():
    rng = np.random.default_rng(3)
    atlas = rng.integers(0, 200, (ATLAS, ATLAS, 3)).astype(np.uint8)  # never pure red
    atlas[MARK_ROW, MARK_COL] = (255, 0, 0)
    return atlas


def smplx_params(batch=False):
    rng = np.random.default_rng(11)
    sizes = {"betas": 10, "expression": 10, "global_orient": 3, "body_pose": 63, "jaw_pose": 3,
             "leye_pose": 3, "reye_pose": 3, "left_hand_pose": 12, "right_hand_pose": 12,
             "transl": 3}
    params = {k: rng.normal(0.0, 0.3, n).astype(np.float32) for k, n in sizes.items()}
    if batch:
        params = {k: v.astype(np.float64)[None] for k, v in params.items()}
        params["body_pose"] = params["body_pose"].reshape(1, 21, 3)
    return params


def dump(path, obj):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        pickle.dump(obj, f)


def make_take(root, frame="00011", mesh_extra=None, drop_mesh_keys=(), labels=None, smplx=None,
              with_atlas=True, gender="female"):
    take = root / "00122" / "Outer" / "Take9"
    verts, faces, uvs, vlabels, colors = scene()
    mesh = {"vertices": verts, "faces": faces, "colors": colors, "normals": np.zeros_like(verts),
            "uvs": uvs}
    mesh.update(mesh_extra or {})
    for key in drop_mesh_keys:
        mesh.pop(key)
    dump(take / "Meshes_pkl" / f"mesh-f{frame}.pkl", mesh)
    if with_atlas:
        dump(take / "Meshes_pkl" / f"atlas-f{frame}.pkl", atlas_array())
    dump(take / "Semantic" / "labels" / f"label-f{frame}.pkl",
         {"scan_labels": vlabels if labels is None else labels})
    dump(take / "SMPLX" / f"mesh-f{frame}_smplx.pkl", smplx_params() if smplx is None else smplx)
    dump(take / "basic_info.pkl", {"scan_frames": [frame], "rotation": np.eye(3),
                                   "offset": np.zeros(3), "gender": gender})
    return take


def run(*args):
    return subprocess.run([PYTHON, str(SCRIPT), *map(str, args)], capture_output=True, text=True,
                          timeout=60)


# ----------------------------------------------------------------------------------------------
# Readers of what the script writes


def read_obj(path):
    v, vt, faces, corners_vt, statements = [], [], [], [], collections.Counter()
    for line in path.read_text().splitlines():
        w = line.split()
        if not w or w[0].startswith("#"):
            continue
        statements[w[0]] += 1
        if w[0] == "v":
            v.append([float(x) for x in w[1:]])
        elif w[0] == "vt":
            vt.append([float(x) for x in w[1:3]])
        elif w[0] == "f":
            assert len(w) == 4, line
            refs = [c.split("/") for c in w[1:]]
            faces.append([int(r[0]) - 1 for r in refs])
            corners_vt.append([int(r[1]) - 1 if len(r) > 1 and r[1] else -1 for r in refs])
        elif w[0] in ("mtllib", "usemtl"):
            statements[w[0] + " " + w[1]] += 1
    return np.array(v), np.array(vt), np.array(faces), np.array(corners_vt), statements


def read_png(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, chunks = 8, []
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        kind, payload = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        (crc,) = struct.unpack(">I", data[pos + 8 + n:pos + 12 + n])
        assert crc == zlib.crc32(kind + payload) & 0xFFFFFFFF, kind
        chunks.append((kind, payload))
        pos += 12 + n
    assert chunks[0][0] == b"IHDR" and chunks[-1][0] == b"IEND"
    w, h, depth, ctype, _, _, interlace = struct.unpack(">IIBBBBB", chunks[0][1])
    assert (depth, ctype, interlace) == (8, 2, 0)
    raw = zlib.decompress(b"".join(p for k, p in chunks if k == b"IDAT"))
    rows = np.frombuffer(raw, np.uint8).reshape(h, 1 + 3 * w)
    assert np.all(rows[:, 0] == 0), "filter type 0 on every row"
    return rows[:, 1:].reshape(h, w, 3)


def read_ply(path):
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    counts = {w[1]: int(w[2]) for w in (line.split() for line in header) if w[0] == "element"}
    assert "property uchar red" in header and "property uchar blue" in header
    nv, nf = counts["vertex"], counts["face"]
    if "format binary_little_endian 1.0" in header:
        vert = np.frombuffer(data, dtype=[("p", "<f4", 3), ("c", "u1", 3)], count=nv, offset=end)
        face = np.frombuffer(data, dtype=[("n", "u1"), ("i", "<i4", 3)], count=nf,
                             offset=end + vert.nbytes)
        assert np.all(face["n"] == 3) and end + vert.nbytes + face.nbytes == len(data)
        return vert["p"], vert["c"], face["i"]
    assert "format ascii 1.0" in header
    lines = data[end:].decode("ascii").splitlines()
    vs = np.array([[float(x) for x in line.split()] for line in lines[:nv]])
    fs = np.array([[int(x) for x in line.split()] for line in lines[nv:nv + nf]])
    assert np.all(fs[:, 0] == 3)
    return vs[:, :3], vs[:, 3:6].astype(np.uint8), fs[:, 1:]


def reference_face_labels(vertex_labels, faces):
    """The documented rule, written out: majority of the corners, else the outermost."""
    order = ["skin", "hair", "shoes", "lower", "upper", "outer"]  # inner -> outer
    out = []
    for face in faces:
        names = [DAMA[vertex_labels[i] + 1] for i in face]
        (name, count), = collections.Counter(names).most_common(1)
        out.append(DAMA.index(name) if count >= 2 else DAMA.index(max(names, key=order.index)))
    return np.array(out)


def leftovers(parent, name):
    return sorted(p.name for p in parent.iterdir() if p.name.startswith(f".{name}.")) \
        if parent.exists() else []


# ----------------------------------------------------------------------------------------------
# Tests


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    root = tmp_path_factory.mktemp("ddress")
    take = make_take(root)
    out = root / "converted" / "frame11"
    r = run("--take", take, "--frame", 11, "--out", out)
    assert r.returncode == 0, r.stderr
    return take, out, r


def test_take_layout_writes_textured_obj(converted):
    take, out, r = converted
    assert sorted(p.name for p in out.iterdir()) == ["body.npz", "convert.json", "labels.npy",
                                                     "mesh.mtl", "mesh.obj", "texture.png"]
    assert leftovers(out.parent, out.name) == []
    verts, faces, uvs, _, colors = scene()
    v, vt, f, fvt, statements = read_obj(out / "mesh.obj")
    assert v.shape == (len(verts), 6) and f.shape == faces.shape  # x y z r g b
    assert np.allclose(v[:, :3], verts, atol=1e-6)
    assert np.allclose(v[:, 3:], colors[:, :3] / 255.0, atol=1e-4)
    assert np.array_equal(f, faces)
    assert np.array_equal(fvt, faces)  # per-vertex uvs: vt index = v index
    assert np.allclose(vt, uvs, atol=1e-6)  # the release's uvs unchanged
    assert statements["mtllib mesh.mtl"] == 1 and statements["usemtl scan"] == 1
    mtl = (out / "mesh.mtl").read_text().splitlines()
    assert "newmtl scan" in mtl and "Kd 1 1 1" in mtl and "map_Kd texture.png" in mtl
    report = json.loads((out / "convert.json").read_text())
    assert report["vertices"] == len(verts) and report["faces"] == len(faces)
    assert report["sources"]["mesh"] == str((take / "Meshes_pkl" / "mesh-f00011.pkl").resolve())
    assert report["sources"]["atlas"].endswith("atlas-f00011.pkl")
    assert report["texture_size"] == [ATLAS, ATLAS]
    assert report["units"].startswith("metres") and report["up_axis"].startswith("+y")
    assert "dama import --mesh" in r.stdout and "--parts" in report["import_command"]


def test_obj_uvs_sample_the_atlas_texel_with_v_flipped(converted):
    _, out, _ = converted
    texture = read_png(out / "texture.png")
    atlas = atlas_array()
    assert texture.shape == atlas.shape
    _, vt, f, fvt, _ = read_obj(out / "mesh.obj")

    def sample(uv):  # OBJ convention: v = 0 is the image's bottom row
        return texture[int((1.0 - uv[1]) * ATLAS), int(uv[0] * ATLAS)]

    marked = fvt[len(f) - len(TIE_CASES), 0]  # first corner of the first loose triangle
    assert np.allclose(vt[marked], ((MARK_COL + 0.5) / ATLAS, (MARK_ROW + 0.5) / ATLAS))
    assert tuple(sample(vt[marked])) == (255, 0, 0)
    assert tuple(texture[ATLAS - 1 - MARK_ROW, MARK_COL]) == (255, 0, 0)
    assert np.count_nonzero(np.all(texture == (255, 0, 0), axis=2)) == 1
    # Every uv (all at texel centres) sees in texture.png the texel the release's reader sees:
    # the stored atlas at row int(v * H).
    for uv in vt:
        assert np.array_equal(sample(uv), atlas[int(uv[1] * ATLAS), int(uv[0] * ATLAS)])


def test_labels_majority_and_tie_rule(converted):
    _, out, _ = converted
    _, faces, _, vlabels, _ = scene()
    labels = np.load(out / "labels.npy")
    assert labels.dtype == np.uint8 and labels.shape == (len(faces),)
    assert np.array_equal(labels, reference_face_labels(vlabels, faces))
    assert labels[-len(TIE_CASES):].tolist() == [want for _, want in TIE_CASES]
    assert set(np.unique(labels)) <= set(range(1, 7))
    report = json.loads((out / "convert.json").read_text())
    assert report["face_labels"] == {name: int(np.count_nonzero(labels == i))
                                     for i, name in enumerate(DAMA)}
    corner = vlabels[faces]
    ties = (corner[:, 0] != corner[:, 1]) & (corner[:, 0] != corner[:, 2]) & \
        (corner[:, 1] != corner[:, 2])
    assert report["tie_faces"] == int(np.count_nonzero(ties))
    assert report["tie_faces"] >= len(TIE_CASES) - 2  # 5 of the loose triangles are ties


def test_body_npz_keys_shapes_values(converted):
    _, out, _ = converted
    want = smplx_params()
    with np.load(out / "body.npz") as body:
        assert set(body.files) == set(want) | {"gender"}
        for key, value in want.items():
            assert body[key].dtype == np.float32 and body[key].shape == value.shape, key
            assert np.array_equal(body[key], value), key
        assert str(body["gender"]) == "female"  # from basic_info.pkl
    report = json.loads((out / "convert.json").read_text())
    assert report["body"]["hands"]["left_hand_pose"] == "pca 12"
    assert report["body"]["filled_with_zeros"] == []


def test_explicit_files_batched_fit_and_gender(tmp_path):
    take = make_take(tmp_path, smplx=smplx_params(batch=True))
    out = tmp_path / "out"
    out.mkdir()  # an existing empty folder is fine
    r = run("--mesh", take / "Meshes_pkl" / "mesh-f00011.pkl",
            "--labels", take / "Semantic" / "labels" / "label-f00011.pkl",
            "--smplx", take / "SMPLX" / "mesh-f00011_smplx.pkl", "--out", out, "--gender", "male")
    assert r.returncode == 0, r.stderr
    assert (out / "texture.png").is_file()  # the atlas found next to the mesh
    want = smplx_params()
    with np.load(out / "body.npz") as body:
        for key, value in want.items():
            assert body[key].dtype == np.float32 and body[key].shape == value.shape, key
            assert np.allclose(body[key], value, atol=1e-7), key
        assert str(body["gender"]) == "male"


def test_missing_face_params_are_zeros(tmp_path):
    params = smplx_params()
    for key in ("jaw_pose", "expression", "right_hand_pose"):
        del params[key]
    take = make_take(tmp_path, smplx=params)
    r = run("--take", take, "--frame", "00011", "--out", tmp_path / "out")
    assert r.returncode == 0, r.stderr
    assert "jaw_pose" in r.stderr
    with np.load(tmp_path / "out" / "body.npz") as body:
        assert body["jaw_pose"].shape == (3,) and not body["jaw_pose"].any()
        assert body["right_hand_pose"].shape == (45,) and body["left_hand_pose"].shape == (12,)


@pytest.mark.parametrize("ascii_format", [False, True])
def test_colour_only_scan_writes_ply(tmp_path, ascii_format):
    take = make_take(tmp_path, drop_mesh_keys=("uvs",), with_atlas=False)
    out = tmp_path / "out"
    r = run("--take", take, "--frame", 11, "--out", out, *(["--ply-ascii"] if ascii_format else []))
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["body.npz", "convert.json", "labels.npy",
                                                     "mesh.ply"]
    verts, faces, _, vlabels, colors = scene()
    v, c, f = read_ply(out / "mesh.ply")
    assert len(v) == len(verts) and np.allclose(v, verts, atol=1e-6)
    assert np.array_equal(c, colors[:, :3]) and np.array_equal(f, faces)
    assert np.array_equal(np.load(out / "labels.npy"), reference_face_labels(vlabels, faces))


def test_ply_colours_from_the_atlas(tmp_path):
    take = make_take(tmp_path, drop_mesh_keys=("colors",))
    r = run("--take", take, "--frame", 11, "--out", tmp_path / "out", "--format", "ply")
    assert r.returncode == 0, r.stderr
    _, c, _ = read_ply(tmp_path / "out" / "mesh.ply")
    _, _, uvs, _, _ = scene()
    assert tuple(c[len(c) - 3 * len(TIE_CASES)]) == (255, 0, 0)
    atlas = atlas_array()
    assert np.array_equal(c, atlas[(uvs[:, 1] * ATLAS).astype(int), (uvs[:, 0] * ATLAS).astype(int)])


def bad_missing_mesh_key(tmp_path):
    take = make_take(tmp_path, drop_mesh_keys=("faces",))
    return ["--take", take, "--frame", 11], "mesh-f00011.pkl", "missing key 'faces'"


def bad_label_count(tmp_path):
    vlabels = scene()[3]
    take = make_take(tmp_path, labels=vlabels[:-5])
    return ["--take", take, "--frame", 11], "label-f00011.pkl", "vertices"


def bad_smplx_key(tmp_path):
    params = smplx_params()
    del params["body_pose"]
    take = make_take(tmp_path, smplx=params)
    return ["--take", take, "--frame", 11], "mesh-f00011_smplx.pkl", "missing key 'body_pose'"


def bad_smplx_shape(tmp_path):
    params = smplx_params()
    params["global_orient"] = np.zeros((2, 3), np.float32)  # two frames, not one
    take = make_take(tmp_path, smplx=params)
    return ["--take", take, "--frame", 11], "mesh-f00011_smplx.pkl", "global_orient"


def bad_missing_file(tmp_path):
    take = make_take(tmp_path)
    return ["--take", take, "--frame", 12], "mesh-f00012.pkl", "missing file"


def bad_unknown_label(tmp_path):
    vlabels = scene()[3].copy()
    vlabels[0] = 6  # 'sock'
    take = make_take(tmp_path, labels=vlabels)
    return ["--take", take, "--frame", 11], "label-f00011.pkl", "--unknown-label"


@pytest.mark.parametrize("case", [bad_missing_mesh_key, bad_label_count, bad_smplx_key,
                                  bad_smplx_shape, bad_missing_file, bad_unknown_label])
def test_bad_inputs_exit_2_naming_the_file(tmp_path, case):
    args, file_name, problem = case(tmp_path)
    out = tmp_path / "out"
    r = run(*args, "--out", out)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert file_name in lines[0] and problem in lines[0], lines[0]
    assert not out.exists() and leftovers(tmp_path, "out") == []


def test_existing_output_is_refused_then_overwritten(tmp_path):
    take = make_take(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    r = run("--take", take, "--frame", 11, "--out", out)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(out) in lines[0] and "--overwrite" in lines[0], r.stderr
    assert [p.name for p in out.iterdir()] == ["keep.txt"] and leftovers(tmp_path, "out") == []
    r = run("--take", take, "--frame", 11, "--out", out, "--overwrite")
    assert r.returncode == 0, r.stderr
    assert not (out / "keep.txt").exists() and (out / "mesh.obj").is_file()
    assert leftovers(tmp_path, "out") == []
