"""The bad-input catalogue: broken inputs made from valid ones, run through the subcommands that
read them. Each must exit 2 with one line `dama: error: <file or option>: <what>` naming the
problem, within seconds, and leave no output behind (no new folder, no temporary file, an
existing output untouched). A new case is one line of CASES.

Run: DAMA_EXECUTABLE=build/apps/dama/dama python3 -m pytest tests/bad_inputs  (CTest does this,
in shards: DAMA_SHARD=k/n).
"""
import hashlib
import io
import json
import os
import shutil
import struct
import subprocess
import zipfile

import numpy as np
import pytest

DAMA = os.environ.get("DAMA_EXECUTABLE", "dama")
TIMEOUT_S = 60
# An instrumented dama (scripts/sanitize.sh) runs many times slower: every timeout scales.
TIMEOUT_SCALE = float(os.environ.get("DAMA_TEST_TIMEOUT_SCALE", "1"))


def dama(*args, timeout=TIMEOUT_S):
    return subprocess.run([DAMA, "--quiet", *map(str, args)], capture_output=True,
                          timeout=timeout * TIMEOUT_SCALE)


@pytest.fixture(scope="module")
def fixtures(tmp_path_factory):
    """A tiny dataset and a tiny avatar reconstructed from it, both valid."""
    root = tmp_path_factory.mktemp("fixtures")
    r = dama("synth", "--subject", 0, "--res", 32, "--train-views", 2, "--test-views", 1,
             "--samples", 200, "--body-faces", 12000, "--out", root / "data")
    assert r.returncode == 0, r.stderr
    (root / "cfg.json").write_text(json.dumps(
        {"resolution": 32, "builtin_faces": 12000, "stage1": {"iterations": 5, "body_iterations": 3},
         "stage3": {"iterations_per_layer": 3, "joint_iterations": 3}}))
    r = dama("reconstruct", "--preset", "test", "--config", root / "cfg.json", "--data",
             root / "data", "--out", root / "avatar", timeout=300)
    assert r.returncode == 0, r.stderr
    return root


# --- ways to break files -------------------------------------------------------------------

def npy(array=None, header=None, body=b""):
    """An .npy file's bytes, from an array or from a literal header dict (and raw data)."""
    if header is None:
        out = io.BytesIO()
        np.save(out, array)
        return out.getvalue()
    h = header.encode()
    h += b" " * (64 - (10 + len(h) + 1) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(h)) + h + body


def npz(path, **members):
    with zipfile.ZipFile(path, "w") as z:
        for key, value in members.items():
            z.writestr(key + ".npy", value if isinstance(value, bytes) else npy(value))


def huge(descr, shape):
    return npy(header=f"{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}")


def edit_json(path, change):
    value = json.loads(path.read_text())
    change(value)
    path.write_text(json.dumps(value))


def truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def random_bytes(path, n=400):
    path.write_bytes(np.random.default_rng(len(str(path))).bytes(n))


def first(folder):
    return sorted(folder.iterdir())[0]


def last(folder):
    return sorted(folder.iterdir())[-1]


def motion(path, poses=np.zeros((3, 165)), trans=np.zeros((3, 3)), rate=np.array(30.0), **more):
    members = {"trans": trans, "mocap_frame_rate": rate, **more}
    if poses is not None:
        members["poses"] = poses
    np.savez(path, **members)
    return path


def edit_layer(avatar, change):
    path = last(avatar / "layers")
    arrays = dict(np.load(path))
    change(arrays)
    np.savez(path.with_suffix(""), **arrays)


def write_mask(data, fill, pixel=None):
    """Overwrites every mask with an 8-bit grey PNG of `fill` (and `pixel` = (row, col, value))."""
    import zlib
    for path in sorted((data / "masks").iterdir()):
        w, h = struct.unpack(">II", path.read_bytes()[16:24])
        m = np.full((h, w), fill, np.uint8)
        if pixel is not None:
            m[pixel[0], pixel[1]] = pixel[2]
        raw = b"".join(b"\x00" + row.tobytes() for row in m)

        def chunk(kind, body):
            return (struct.pack(">I", len(body)) + kind + body +
                    struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF))
        path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)) +
                         chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def train_image(c):
    return c.data / "images" / "train_000.png"


# --- the catalogue -------------------------------------------------------------------------
# (name, prepare(case) -> command arguments, expected text in the error line)
# case.data / case.avatar are private copies of the fixtures (made on first use); case.dir is
# the case's own folder; case.out is an output path that must not exist afterwards.

def rec(c, *extra):
    return ["reconstruct", "--preset", "test", "--data", c.data, "--out", c.out, *extra]


def cfg(c, text):
    (c.dir / "c.json").write_text(text)
    return rec(c, "--config", c.dir / "c.json")


def cam(c, change):
    edit_json(c.data / "scene.json", lambda s: change(s["cameras"][0]))
    return rec(c)


def anim(c, m, *extra):
    return ["animate", "--avatar", c.avatar, "--motion", m, "--out", c.out, "--res", 32,
            "--no-video", *extra]


def with_avatar_json(c, change, command="layers"):
    edit_json(c.avatar / "avatar.json", change)
    return [command, "--avatar", c.avatar]


def layer_names(c):
    return [l["name"] for l in json.loads((c.avatar / "avatar.json").read_text())["layers"]]


# A tetrahedron 1.7 m tall named as a body part: a valid subject mesh for `dama import`.
OBJ_BODY = "o Body\nv 0 0 0\nv 0.4 0 0\nv 0 0 0.3\nv 0 1.7 0\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n"


def imp(c, text, *extra, mesh="s.obj"):
    """dama import of c.dir/<mesh> (written from `text` unless None)."""
    if text is not None:
        (c.dir / mesh).write_text(text)
    return ["import", "--mesh", c.dir / mesh, "--out", c.out, "--res", 32, "--train-views", 2,
            "--test-views", 1, "--samples", 100, *extra]


PLY_HEAD = ("ply\nformat ascii 1.0\nelement vertex {n}\nproperty float x\nproperty float y\n"
            "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
            "end_header\n")

CASES = [
    # dataset: scene.json
    ("scene.json missing", lambda c: (os.remove(c.data / "scene.json"), rec(c))[1], "file not found"),
    ("scene.json empty", lambda c: ((c.data / "scene.json").write_text(""), rec(c))[1], "invalid JSON"),
    ("scene.json truncated", lambda c: (truncate(c.data / "scene.json"), rec(c))[1], "invalid JSON"),
    ("scene.json random bytes", lambda c: (random_bytes(c.data / "scene.json"), rec(c))[1], "scene.json"),
    ("scene.json not an object", lambda c: ((c.data / "scene.json").write_text("[1, 2]"), rec(c))[1], "scene.json"),
    ("cameras not a list", lambda c: (edit_json(c.data / "scene.json", lambda s: s.update(cameras=5)), rec(c))[1], "'cameras'"),
    ("cameras empty", lambda c: (edit_json(c.data / "scene.json", lambda s: s.update(cameras=[])), rec(c))[1], "cameras"),
    ("unsupported version", lambda c: (edit_json(c.data / "scene.json", lambda s: s.update(version=7)), rec(c))[1], "version"),
    ("unknown label list", lambda c: (edit_json(c.data / "scene.json", lambda s: s.update(labels=["background", "cape"])), rec(c))[1], "label"),
    ("camera width is a float", lambda c: cam(c, lambda k: k.update(width=32.5)), "integer number of pixels"),
    ("camera width zero", lambda c: cam(c, lambda k: k.update(width=0)), "cameras[0]"),
    ("camera K is a string", lambda c: cam(c, lambda k: k["K"][0].__setitem__(0, "NaN")), "K"),
    ("camera K not 3x3", lambda c: cam(c, lambda k: k.update(K=[[1, 0], [0, 1]])), "K"),
    ("camera zero focal length", lambda c: cam(c, lambda k: k["K"][0].__setitem__(0, 0)), "cameras[0]"),
    ("camera infinite value", lambda c: cam(c, lambda k: k["K"][0].__setitem__(0, 1e308 * 10)), "scene.json"),
    ("camera non-rigid rotation", lambda c: cam(c, lambda k: k["world_to_camera"][0].__setitem__(0, 2.0)), "rigid"),
    ("camera mirrored rotation", lambda c: cam(c, lambda k: [k["world_to_camera"][0].__setitem__(j, -v) for j, v in enumerate(k["world_to_camera"][0][:3])]), "cameras[0]"),
    ("camera without name", lambda c: cam(c, lambda k: k.pop("name")), "name"),
    ("duplicate camera names", lambda c: (edit_json(c.data / "scene.json", lambda s: s["cameras"][1].update(name=s["cameras"][0]["name"])), rec(c))[1], "duplicate camera name"),
    ("unknown split", lambda c: cam(c, lambda k: k.update(split="validation")), "split"),
    ("no training views", lambda c: (edit_json(c.data / "scene.json", lambda s: [k.update(split="test") for k in s["cameras"]]), rec(c))[1], "training split is empty"),
    ("training view without mask", lambda c: cam(c, lambda k: k.pop("mask")), "needs a mask"),
    ("image path climbs out", lambda c: cam(c, lambda k: k.update(image="../x.png")), "must be a path inside"),
    ("image path absolute", lambda c: cam(c, lambda k: k.update(image=str(c.data / k["image"]))), "must be a path inside"),
    ("image symlink out of the dataset", lambda c: (shutil.move(train_image(c), c.dir / "elsewhere.png"), os.symlink(c.dir / "elsewhere.png", train_image(c)), rec(c))[2], "leads outside"),
    ("mask path climbs out", lambda c: cam(c, lambda k: k.update(mask="../m.png")), "must be a path inside"),
    ("body params path climbs out", lambda c: (edit_json(c.data / "scene.json", lambda s: s["body"].update(params="../body.npz")), rec(c))[1], "must be a path inside"),
    ("unknown body model", lambda c: (edit_json(c.data / "scene.json", lambda s: s["body"].update(model="smpl")), rec(c))[1], "smpl"),
    # dataset: images and masks
    ("image missing", lambda c: (os.remove(train_image(c)), rec(c))[1], "not found"),
    ("image empty", lambda c: (train_image(c).write_bytes(b""), rec(c))[1], "images/train_000.png"),
    ("image truncated", lambda c: (truncate(train_image(c)), rec(c))[1], "images/train_000.png"),
    ("image random bytes", lambda c: (random_bytes(train_image(c)), rec(c))[1], "images/train_000.png"),
    ("image is a folder", lambda c: (os.remove(train_image(c)), os.mkdir(train_image(c)), rec(c))[2], "images/train_000.png"),
    ("image size mismatch", lambda c: cam(c, lambda k: (k.update(width=48), k["K"][0].__setitem__(2, 24.0))), "is 32x32, but camera"),
    ("mask missing", lambda c: (os.remove(first(c.data / "masks")), rec(c))[1], "not found"),
    ("mask truncated", lambda c: (truncate(first(c.data / "masks")), rec(c))[1], "masks/test_000.png"),
    ("mask is RGB", lambda c: (shutil.copy(first(c.data / "images"), first(c.data / "masks")), rec(c))[1], "single-channel"),
    ("mask unknown label", lambda c: (write_mask(c.data, 4, (0, 0, 77)), rec(c))[1], "label id 77"),
    ("masks all background", lambda c: (write_mask(c.data, 0), rec(c))[1], "mask"),
    # dataset: body.npz
    ("body.npz missing", lambda c: (os.remove(c.data / "body.npz"), rec(c))[1], "not found"),
    ("body.npz empty", lambda c: ((c.data / "body.npz").write_bytes(b""), rec(c))[1], "body.npz"),
    ("body.npz random bytes", lambda c: (random_bytes(c.data / "body.npz"), rec(c))[1], "not a readable npz"),
    ("body.npz truncated", lambda c: (truncate(c.data / "body.npz"), rec(c))[1], "body.npz"),
    ("body.npz absurd shape", lambda c: (npz(c.data / "body.npz", betas=huge("<f4", "(1000000000000, 3)")), rec(c))[1], "more data than"),
    ("body.npz object array", lambda c: (npz(c.data / "body.npz", betas=npy(header="{'descr': '|O', 'fortran_order': False, 'shape': (10,), }", body=b"\x80" * 80)), rec(c))[1], "object array"),
    ("body.npz string array", lambda c: (npz(c.data / "body.npz", body_pose=np.array(["a"] * 63)), rec(c))[1], "string array"),
    ("body.npz NaN pose", lambda c: (npz(c.data / "body.npz", body_pose=np.full(63, np.nan, np.float32)), rec(c))[1], "non-finite"),
    ("body.npz infinite shape", lambda c: (npz(c.data / "body.npz", betas=np.array([np.inf], np.float32)), rec(c))[1], "non-finite"),
    ("body.npz wrong size", lambda c: (npz(c.data / "body.npz", body_pose=np.zeros(62, np.float32)), rec(c))[1], "63 values"),
    ("body.npz complex dtype", lambda c: (npz(c.data / "body.npz", body_pose=np.zeros(63, np.complex64)), rec(c))[1], "body_pose"),
    ("body.npz without arrays", lambda c: (zipfile.ZipFile(c.data / "body.npz", "w").writestr("readme.txt", "hi"), rec(c))[1], "none of the body parameters"),
    ("body.npz negative dimension", lambda c: (npz(c.data / "body.npz", betas=npy(header="{'descr': '<f4', 'fortran_order': False, 'shape': (-3,), }")), rec(c))[1], "body.npz"),
    ("body.npz bad npy magic", lambda c: (npz(c.data / "body.npz", betas=b"NOTNUMPY" * 8), rec(c))[1], "magic"),
    # reconstruct: configuration and options
    ("config unknown key", lambda c: cfg(c, '{"stage3": {"nope": 1}}'), "unknown configuration key 'stage3.nope'"),
    ("config wrong type", lambda c: cfg(c, '{"seed": "abc"}'), "invalid configuration value"),
    ("config not an object", lambda c: cfg(c, "[1]"), "must be a JSON object"),
    ("config NaN literal", lambda c: cfg(c, '{"stage3": {"lr_position": NaN}}'), "invalid JSON"),
    ("config negative iterations", lambda c: cfg(c, '{"stage3": {"iterations_per_layer": -5}}'), "finite number ≥ 0"),
    ("config negative rate", lambda c: cfg(c, '{"stage1": {"lr_position": -0.1}}'), "stage1.lr_position"),
    ("config no copies per face", lambda c: cfg(c, '{"stage3": {"copies_garment": 0}}'), "copies_garment"),
    ("config subdivide 9", lambda c: cfg(c, '{"subdivide": 9}'), "'subdivide' must be in 0..3"),
    ("config resolution 100000", lambda c: cfg(c, '{"resolution": 100000}'), "'resolution'"),
    ("config zero checkpoints", lambda c: cfg(c, '{"checkpoint_every": 0}'), "checkpoint_every"),
    ("config opacity 1", lambda c: cfg(c, '{"stage3": {"initial_opacity": 1.0}}'), "initial_opacity"),
    ("config file missing", lambda c: rec(c, "--config", c.dir / "none.json"), "none.json"),
    ("unknown preset", lambda c: ["reconstruct", "--preset", "slow", "--data", c.data, "--out", c.out], "unknown preset 'slow'"),
    ("unknown mean parameterisation", lambda c: rec(c, "--mean-param", "wobbly"), "'mean_param' must be"),
    ("unknown method", lambda c: rec(c, "--method", "nerf"), "'method' must be"),
    ("unknown device", lambda c: rec(c, "--device", "gpu"), "--device: 'gpu' is not a device: cpu, cuda, cuda:N or auto"),
    ("device index not a number", lambda c: rec(c, "--device", "cuda:first"), "'cuda:first' is not a device"),
    ("out inside the dataset", lambda c: ["reconstruct", "--preset", "test", "--data", c.data, "--out", c.data / "avatar"], "inside"),
    ("data missing", lambda c: ["reconstruct", "--data", c.dir / "none", "--out", c.out], "none"),
    # avatars
    ("avatar.json missing", lambda c: (os.remove(c.avatar / "avatar.json"), ["layers", "--avatar", c.avatar])[1], "file not found"),
    ("avatar.json truncated", lambda c: (truncate(c.avatar / "avatar.json"), ["layers", "--avatar", c.avatar])[1], "invalid JSON"),
    ("avatar version", lambda c: with_avatar_json(c, lambda a: a.update(version=99)), "unsupported avatar version"),
    ("avatar layers not a list", lambda c: with_avatar_json(c, lambda a: a.update(layers={})), "'layers' must be an array"),
    ("avatar layer file absolute", lambda c: with_avatar_json(c, lambda a: a["layers"][0].update(file=str(c.avatar / a["layers"][0]["file"]))), "must be a path inside"),
    ("avatar layer file climbs out", lambda c: with_avatar_json(c, lambda a: a["layers"][0].update(file="../x.npz")), "must be a path inside"),
    ("avatar layer file missing", lambda c: with_avatar_json(c, lambda a: a["layers"][0].update(file="layers/none.npz")), "none.npz"),
    ("avatar unknown label", lambda c: with_avatar_json(c, lambda a: a["layers"][0].update(label="cape")), "unknown label 'cape'"),
    ("avatar unknown mean_param", lambda c: with_avatar_json(c, lambda a: a["layers"][0].update(mean_param="x")), "layers[0].mean_param"),
    ("avatar duplicate layer names", lambda c: with_avatar_json(c, lambda a: a["layers"].append(dict(a["layers"][0]))), "duplicate layer name"),
    ("avatar subdivide 12", lambda c: with_avatar_json(c, lambda a: a["body"].update(subdivide=12)), "body.subdivide"),
    ("avatar body faces 10", lambda c: with_avatar_json(c, lambda a: a["body"].update(builtin_faces=10)), "builtin_faces"),
    ("avatar unknown body model", lambda c: with_avatar_json(c, lambda a: a["body"].update(model="smpl")), "smpl"),
    ("avatar body params climb out", lambda c: with_avatar_json(c, lambda a: a["body"].update(params="../body.npz")), "must be a path inside"),
    ("avatar body.npz NaN", lambda c: (npz(c.avatar / "body.npz", transl=np.array([np.nan, 0, 0], np.float32)), ["layers", "--avatar", c.avatar])[1], "non-finite"),
    ("layer truncated", lambda c: (truncate(last(c.avatar / "layers")), ["layers", "--avatar", c.avatar])[1], "not a readable npz"),
    ("layer face ids out of range", lambda c: (edit_layer(c.avatar, lambda z: z.update(face_id=z["face_id"] + 10**7)), ["layers", "--avatar", c.avatar])[1], "anchors to faces"),
    ("layer negative face id", lambda c: (edit_layer(c.avatar, lambda z: z["face_id"].__setitem__(0, -1)), ["eval", "--avatar", c.avatar, "--data", c.fixtures / "data", "--out", c.out])[1], "anchors to faces"),
    ("layer NaN colours", lambda c: (edit_layer(c.avatar, lambda z: z["color"].fill(np.nan)), ["layers", "--avatar", c.avatar])[1], "non-finite"),
    ("layer absurd shape", lambda c: (npz(last(c.avatar / "layers"), face_id=huge("<i8", "(1000000000000,)")), ["layers", "--avatar", c.avatar])[1], "more data than"),
    ("layer arrays disagree", lambda c: (edit_layer(c.avatar, lambda z: z.update(color=z["color"][:-1])), ["layers", "--avatar", c.avatar])[1], "disagree"),
    ("layer missing array", lambda c: (edit_layer(c.avatar, lambda z: z.pop("offset_raw")), ["layers", "--avatar", c.avatar])[1], "offset_raw"),
    ("layers remove every layer", lambda c: ["layers", "--avatar", c.avatar, "--remove", ",".join(layer_names(c)), "--out", c.out], "last layer"),
    ("layers remove unknown", lambda c: ["layers", "--avatar", c.avatar, "--remove", "cape", "--out", c.out], "no layer 'cape'"),
    ("layers order repeated", lambda c: ["layers", "--avatar", c.avatar, "--order", "skin,skin", "--out", c.out], "named twice"),
    ("layers edit without out", lambda c: ["layers", "--avatar", c.avatar, "--order", "skin"], "--out"),
    ("layers gap NaN", lambda c: ["layers", "--avatar", c.avatar, "--order", "skin", "--gap-mm", "nan", "--out", c.out], "--gap-mm"),
    # eval
    ("eval without test views", lambda c: (edit_json(c.data / "scene.json", lambda s: [k.update(split="train") for k in s["cameras"]]), ["eval", "--avatar", c.avatar, "--data", c.data, "--out", c.out])[1], "no test views"),
    ("eval ground truth NaN point", lambda c: (c.data.joinpath("gt", "samples_full.ply").write_bytes(nan_first_vertex(c.data / "gt" / "samples_full.ply")), ["eval", "--avatar", c.avatar, "--data", c.data, "--out", c.out])[1], "non-finite coordinate"),
    ("eval unknown device", lambda c: ["eval", "--avatar", c.avatar, "--data", c.data, "--device", "metal", "--out", c.out], "'metal' is not a device"),
    ("eval LPIPS model missing", lambda c: ["eval", "--avatar", c.avatar, "--data", c.data, "--lpips-model", c.dir / "none.pt", "--out", c.out], "none.pt"),
    # mesh
    ("mesh unknown layer", lambda c: ["mesh", "--avatar", c.avatar, "--layers", "cape", "--out", c.out], "no layer 'cape'"),
    ("mesh inflate NaN", lambda c: ["mesh", "--avatar", c.avatar, "--inflate-mm", "nan", "--out", c.out], "--inflate-mm"),
    ("mesh unknown pose", lambda c: ["mesh", "--avatar", c.avatar, "--pose", "sideways", "--out", c.out], "--pose"),
    # animate and motions
    ("motion missing", lambda c: anim(c, c.dir / "none.npz"), "none.npz"),
    ("motion without poses", lambda c: anim(c, motion(c.dir / "m.npz", poses=None)), "no 'poses'"),
    ("motion poses wrong width", lambda c: anim(c, motion(c.dir / "m.npz", poses=np.zeros((3, 100)))), "100 values per frame"),
    ("motion trans mismatched", lambda c: anim(c, motion(c.dir / "m.npz", trans=np.zeros((5, 3)))), "'trans'"),
    ("motion trans not (T, 3)", lambda c: anim(c, motion(c.dir / "m.npz", trans=np.zeros(16))), "16 values; expected (T, 3)"),
    ("motion frame rate empty", lambda c: anim(c, motion(c.dir / "m.npz", rate=np.array([]))), "one number"),
    ("motion frame rate zero", lambda c: anim(c, motion(c.dir / "m.npz", rate=np.array(0.0))), "positive"),
    ("motion NaN pose", lambda c: anim(c, motion(c.dir / "m.npz", poses=np.full((3, 165), np.nan))), "non-finite"),
    ("motion absurd shape", lambda c: (npz(c.dir / "m.npz", poses=huge("<f8", "(100000000000, 165)"), trans=np.zeros((3, 3)), mocap_frame_rate=np.array(30.0)), anim(c, c.dir / "m.npz"))[1], "more data than"),
    ("frames 5:1", lambda c: anim(c, motion(c.dir / "m.npz"), "--frames", "5:1"), "--frames"),
    ("frames not numbers", lambda c: anim(c, motion(c.dir / "m.npz"), "--frames", "a:b"), "--frames"),
    ("animate res 0", lambda c: anim(c, motion(c.dir / "m.npz"), "--res", 0), "--res"),
    ("animate res 100000", lambda c: anim(c, motion(c.dir / "m.npz"), "--res", 100000), "--res"),
    ("animate fps -30", lambda c: anim(c, motion(c.dir / "m.npz"), "--fps", -30), "--fps"),
    ("animate unknown up axis", lambda c: anim(c, motion(c.dir / "m.npz"), "--up", "x"), "--up"),
    ("animate unknown camera", lambda c: anim(c, motion(c.dir / "m.npz"), "--data", c.fixtures / "data", "--camera", "nope"), "no camera named 'nope'"),
    ("animate unknown device", lambda c: anim(c, motion(c.dir / "m.npz"), "--device", "gpu"), "--device: 'gpu' is not a device"),
    ("animate out is a file", lambda c: (c.dir.joinpath("file").write_text("x"), ["animate", "--avatar", c.avatar, "--motion", motion(c.dir / "m.npz"), "--out", c.dir / "file", "--res", 32, "--no-video"])[1], "file"),
    # transfer
    ("transfer unknown layer", lambda c: ["transfer", "--from", c.avatar, "--layer", "cape", "--to", c.fixtures / "avatar", "--out", c.out], "no layer 'cape'"),
    ("transfer target missing", lambda c: ["transfer", "--from", c.avatar, "--layer", "skin", "--to", c.dir / "none", "--out", c.out], "none"),
    ("transfer previews is a file", lambda c: (c.dir.joinpath("file").write_text("x"), ["transfer", "--from", c.avatar, "--layer", layer_names(c)[-1], "--to", c.fixtures / "avatar", "--out", c.out, "--previews", c.dir / "file", "--no-refine"])[1], "file"),
    ("transfer res 100000", lambda c: ["transfer", "--from", c.avatar, "--layer", layer_names(c)[-1], "--to", c.fixtures / "avatar", "--out", c.out, "--res", 100000], "--res"),
    ("transfer unknown device", lambda c: ["transfer", "--from", c.avatar, "--layer", layer_names(c)[-1], "--to", c.fixtures / "avatar", "--out", c.out, "--device", "cuda:x"], "'cuda:x' is not a device"),
    ("layers unknown device", lambda c: ["layers", "--avatar", c.avatar, "--out", c.out, "--refine", layer_names(c)[-1], "--device", "tpu"], "'tpu' is not a device"),
    ("transfer out exists", lambda c: ["transfer", "--from", c.avatar, "--layer", layer_names(c)[-1], "--to", c.fixtures / "avatar", "--out", c.fixtures / "avatar", "--no-refine"], "exists already"),
    # info
    ("info missing path", lambda c: ["info", c.dir / "nothing"], "not found"),
    ("info corrupt PNG", lambda c: (c.dir.joinpath("x.png").write_bytes(first(c.fixtures / "data" / "images").read_bytes()[:60]), ["info", c.dir / "x.png"])[1], "x.png"),
    ("info npy absurd shape", lambda c: (c.dir.joinpath("x.npy").write_bytes(huge("<f4", "(1000000000000, 3)")), ["info", c.dir / "x.npy"])[1], "more data than"),
    ("info npy truncated", lambda c: (c.dir.joinpath("x.npy").write_bytes(npy(np.zeros((100, 3), np.float32))[:200]), ["info", c.dir / "x.npy"])[1], "x.npy"),
    ("info npz random bytes", lambda c: (random_bytes(c.dir / "x.npz"), ["info", c.dir / "x.npz"])[1], "x.npz"),
    ("info PLY lying vertex count", lambda c: (c.dir.joinpath("x.ply").write_text(PLY_HEAD.format(n=100) + "0 0 0\n1 0 0\n"), ["info", c.dir / "x.ply"])[1], "x.ply"),
    ("info PLY index out of range", lambda c: (c.dir.joinpath("x.ply").write_text(PLY_HEAD.format(n=3) + "0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n"), ["info", c.dir / "x.ply"])[1], "refers to vertex 7"),
    ("info PLY random bytes", lambda c: (random_bytes(c.dir / "x.ply"), ["info", c.dir / "x.ply"])[1], "x.ply"),
    ("info OBJ index out of range", lambda c: (c.dir.joinpath("x.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"), ["info", c.dir / "x.obj"])[1], "refers to vertex 9"),
    ("info OBJ random bytes", lambda c: (random_bytes(c.dir / "x.obj"), ["info", c.dir / "x.obj"])[1], "x.obj"),
    ("info unknown file type", lambda c: (c.dir.joinpath("x.stl").write_text("solid"), ["info", c.dir / "x.stl"])[1], "unknown file type"),
    ("info folder of nothing", lambda c: ["info", c.dir], "neither scene.json"),
    # body
    ("body params NaN", lambda c: (npz(c.dir / "p.npz", global_orient=np.array([np.nan, 0, 0], np.float32)), ["body", "--params", c.dir / "p.npz", "--out", c.dir / "o.ply"])[1], "non-finite"),
    ("body params JSON typo", lambda c: (c.dir.joinpath("p.json").write_text('{"bodypose": [0, 0, 0]}'), ["body", "--params", c.dir / "p.json", "--out", c.dir / "o.ply"])[1], "unknown body parameter 'bodypose'"),
    ("body params JSON strings", lambda c: (c.dir.joinpath("p.json").write_text('{"transl": ["a", 0, 0]}'), ["body", "--params", c.dir / "p.json", "--out", c.dir / "o.ply"])[1], "must hold numbers"),
    ("body params unknown extension", lambda c: (c.dir.joinpath("p.txt").write_text("0"), ["body", "--params", c.dir / "p.txt", "--out", c.dir / "o.ply"])[1], ".npz or .json"),
    ("body SMPL-X model missing", lambda c: ["body", "--body", "smplx", "--model-path", c.dir / "none.npz", "--out", c.dir / "o.ply"], "SMPL-X model not found"),
    ("body SMPL-X model random bytes", lambda c: (random_bytes(c.dir / "SMPLX_NEUTRAL.npz"), ["body", "--body", "smplx", "--model-path", c.dir / "SMPLX_NEUTRAL.npz", "--out", c.dir / "o.ply"])[1], "SMPLX_NEUTRAL.npz"),
    ("body out unknown extension", lambda c: ["body", "--out", c.dir / "o.stl"], ".ply or .obj"),
    ("body motion frame out of range", lambda c: ["body", "--motion", motion(c.dir / "m.npz"), "--frame", 99, "--out", c.dir / "o.ply"], "frame"),
    # montage
    ("montage unknown extension", lambda c: ["montage", "--cols", 1, "--out", c.dir / "m.gif", first(c.fixtures / "data" / "images")], ".png, .jpg or .jpeg"),
    ("montage missing image", lambda c: ["montage", "--cols", 1, "--out", c.dir / "m.png", c.dir / "none.png"], "none.png"),
    ("montage scale 1000", lambda c: ["montage", "--cols", 1, "--scale", 1000, "--out", c.dir / "m.png", first(c.fixtures / "data" / "images")], "--scale"),
    ("montage zero columns", lambda c: ["montage", "--cols", 0, "--out", c.dir / "m.png", first(c.fixtures / "data" / "images")], "cols"),
    # synth
    ("synth over a dataset", lambda c: ["synth", "--subject", 1, "--res", 32, "--out", c.data], "exists already"),
    ("synth into an avatar", lambda c: ["synth", "--subject", 1, "--res", 32, "--out", c.avatar], "exists already"),
    ("synth res 0", lambda c: ["synth", "--subject", 0, "--res", 0, "--out", c.out], "--res"),
    ("synth res 100000", lambda c: ["synth", "--subject", 0, "--res", 100000, "--out", c.out], "--res"),
    ("synth unknown subject", lambda c: ["synth", "--subject", 99, "--out", c.out], "subject 99"),
    ("synth negative samples", lambda c: ["synth", "--subject", 0, "--res", 32, "--samples", -1, "--out", c.out], "--samples"),
    # import
    ("import mesh missing", lambda c: imp(c, None), "file not found"),
    ("import mesh random bytes", lambda c: (random_bytes(c.dir / "s.glb"), imp(c, None, mesh="s.glb"))[1], "s.glb"),
    ("import OBJ named .glb", lambda c: imp(c, OBJ_BODY, mesh="s.glb"), "assimp cannot read it"),
    ("import mesh of unknown extension", lambda c: imp(c, OBJ_BODY, mesh="s.xyz"), "assimp reads no '.xyz' files"),
    ("import mesh without extension", lambda c: imp(c, OBJ_BODY, mesh="s"), "needs an extension"),
    ("import mesh without triangles", lambda c: imp(c, "o Body\nv 0 0 0\nv 0 1.7 0\nl 1 2\n"), "s.obj"),
    ("import NaN vertex", lambda c: imp(c, OBJ_BODY.replace("v 0 1.7 0", "v nan 1.7 0")), "not all finite"),
    ("import unrecognisable part names", lambda c: imp(c, OBJ_BODY.replace("o Body", "o Thing")), "no name that says what they are: Thing"),
    ("import parts map invalid JSON", lambda c: ((c.dir / "p.json").write_text("[{"), imp(c, OBJ_BODY, "--parts", c.dir / "p.json"))[1], "p.json"),
    ("import parts map unknown label", lambda c: ((c.dir / "p.json").write_text('[{"node": "*", "label": "cape"}]'), imp(c, OBJ_BODY, "--parts", c.dir / "p.json"))[1], "unknown label"),
    ("import parts map unknown key", lambda c: ((c.dir / "p.json").write_text('[{"nodes": "*", "label": "skin"}]'), imp(c, OBJ_BODY, "--parts", c.dir / "p.json"))[1], "unknown key 'nodes'"),
    ("import face labels wrong count", lambda c: ((c.dir / "l.npy").write_bytes(npy(np.ones(7, np.uint8))), imp(c, OBJ_BODY, "--parts", c.dir / "l.npy"))[1], "7 labels for 4 faces"),
    ("import face label unknown", lambda c: ((c.dir / "l.npy").write_bytes(npy(np.array([1, 1, 9, 1], np.uint8))), imp(c, OBJ_BODY, "--parts", c.dir / "l.npy"))[1], "face 2 has label 9"),
    ("import units unknown", lambda c: imp(c, OBJ_BODY.replace("1.7", "5")), "cannot tell the units"),
    ("import unknown up axis", lambda c: imp(c, OBJ_BODY, "--up", "w"), "--up"),
    ("import unknown body model", lambda c: imp(c, OBJ_BODY, "--body", "smpl"), "--body"),
    ("import smplx without model path", lambda c: imp(c, OBJ_BODY, "--body", "smplx"), "--model-path"),
    ("import scale NaN", lambda c: imp(c, OBJ_BODY, "--scale", "nan"), "--scale"),
    ("import negative fit iterations", lambda c: imp(c, OBJ_BODY, "--fit-iterations", -5), "--fit-iterations"),
    ("import body template of 10 faces", lambda c: imp(c, OBJ_BODY, "--body-faces", 10), "--body-faces"),
    # global options and usage
    ("threads 0", lambda c: ["--threads", 0, "info", c.fixtures / "data"], "--threads"),
    ("seed not a number", lambda c: ["synth", "--seed", "abc", "--out", c.out], "--seed"),
    ("unknown subcommand", lambda c: ["frobnicate"], "unknown subcommand 'frobnicate'"),
    ("unknown option", lambda c: ["info", "--wat", c.fixtures / "data"], "--wat"),
    ("missing required option", lambda c: ["reconstruct", "--data", c.fixtures / "data"], "--out"),
]

# Inputs that crashed a reader under scripts/fuzz.sh, kept as regression cases (fuzz_regressions/
# cases.json: the file, the dama arguments with {file}, {out} and {avatar}, the message expected).
REGRESSIONS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fuzz_regressions")


def regression_case(entry):
    def prepare(c):
        target = c.dir / entry["file"]
        shutil.copy(os.path.join(REGRESSIONS, entry["file"]), target)
        avatar = str(c.avatar) if any("{avatar}" in a for a in entry["args"]) else ""
        return [a.replace("{file}", str(target)).replace("{out}", str(c.out)).replace("{avatar}", avatar)
                for a in entry["args"]]
    return ("fuzz regression " + entry["file"], prepare, entry["expect"])


with open(os.path.join(REGRESSIONS, "cases.json")) as f:
    CASES += [regression_case(e) for e in json.load(f)]


def nan_first_vertex(path):
    data = path.read_bytes()
    start = data.index(b"end_header\n") + len(b"end_header\n")
    assert b"binary_little_endian" in data[:start]
    return data[:start] + struct.pack("<f", float("nan")) + data[start + 4:]


class Case:
    def __init__(self, fixtures, folder):
        self.fixtures, self.dir = fixtures, folder
        self.out = folder / "out"
        self._data = self._avatar = None

    @property
    def data(self):
        if self._data is None:
            self._data = self.dir / "data"
            shutil.copytree(self.fixtures / "data", self._data)
        return self._data

    @property
    def avatar(self):
        if self._avatar is None:
            self._avatar = self.dir / "avatar"
            shutil.copytree(self.fixtures / "avatar", self._avatar)
        return self._avatar


def tree_digest(folder, content=lambda name, data: data):
    """Names and contents of every file under `folder` (with dot files: temporaries); `content`
    may rewrite a file's bytes before they are hashed."""
    h = hashlib.sha256()
    for root, dirs, files in sorted(os.walk(folder)):
        dirs.sort()
        for name in sorted(files):
            p = os.path.join(root, name)
            h.update(os.path.relpath(p, folder).encode())
            if not os.path.islink(p):
                h.update(content(name, open(p, "rb").read()))
    return h.hexdigest()


def shard(cases):
    k, n = map(int, os.environ.get("DAMA_SHARD", "0/1").split("/"))
    return [c for i, c in enumerate(cases) if i % n == k]


def test_the_catalogue_is_large_and_names_are_unique():
    assert len(CASES) >= 80
    assert len({name for name, _, _ in CASES}) == len(CASES)


@pytest.mark.parametrize("name,prepare,expected", shard(CASES), ids=[c[0] for c in shard(CASES)])
def test_bad_input(fixtures, tmp_path, name, prepare, expected):
    case = Case(fixtures, tmp_path)
    args = prepare(case)
    before = tree_digest(tmp_path)
    fixtures_before = tree_digest(fixtures)
    result = dama(*args)
    stderr = result.stderr.decode("utf-8", "replace").strip().splitlines()
    assert result.returncode == 2, f"exit {result.returncode}: {stderr[-3:]}"
    assert len(stderr) == 1, stderr
    assert stderr[0].startswith("dama: error: "), stderr[0]
    assert expected in stderr[0], stderr[0]
    assert not case.out.exists(), "an output was written"
    assert tree_digest(tmp_path) == before, "files changed beside the inputs (partial output?)"
    assert tree_digest(fixtures) == fixtures_before
