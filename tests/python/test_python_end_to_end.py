"""synth → reconstruct → evaluate from Python, against the command line on the same inputs;
an interrupted reconstruction resumes to the same avatar; bad input raises dama.Error."""
import json
import os
import subprocess

import pytest
import torch

import dama

DAMA = os.environ.get("DAMA_EXECUTABLE", "dama")
# A short `test` preset run at the data's 64²: what matters here is that both sides agree.
CONFIG = {"resolution": 64, "checkpoint_every": 5, "builtin_faces": 12000,
          "stage1": {"iterations": 60, "body_iterations": 10},
          "stage3": {"iterations_per_layer": 10, "joint_iterations": 10}}


def cli(*args):
    subprocess.run([DAMA, "--quiet", *map(str, args)], check=True)


def same_metrics(a, b):
    """Equal, up to the last bits of floating-point sums (parallel reductions)."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same_metrics(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(same_metrics(x, y) for x, y in zip(a, b))
    if isinstance(a, float):
        return a == pytest.approx(b, rel=1e-9, abs=1e-12)
    return a == b


def layer_bytes(avatar_dir):
    layers = os.path.join(avatar_dir, "layers")
    return {f: open(os.path.join(layers, f), "rb").read() for f in sorted(os.listdir(layers))}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2e")
    data = root / "data"
    report = dama.synth(0, data, res=64, train_views=4, test_views=2, fit_noise_deg=0,
                        fit_noise_shape=0, fit_noise_transl=0, samples=3000, body_faces=12000)
    assert report["garment_faces"] > 0
    stages = []
    summary = dama.reconstruct(data, root / "py", preset="test", config=CONFIG,
                               progress=lambda stage, done, total, values: stages.append(stage))
    (root / "config.json").write_text(json.dumps(CONFIG))
    cli("reconstruct", "--preset", "test", "--config", root / "config.json", "--data", data,
        "--out", root / "cli")
    return root, data, summary, stages


def test_reconstruction_equals_the_command_line(run):
    root, data, summary, stages = run
    assert summary["gaussians"] > 0
    assert any(s.startswith("stage 1") for s in stages)
    assert any(s.startswith("stage 3") for s in stages)
    assert layer_bytes(root / "py") == layer_bytes(root / "cli")


def test_metrics_and_renders_equal_the_command_line(run):
    root, data, _, _ = run
    metrics = dama.evaluate(root / "py", data)
    cli("eval", "--avatar", root / "py", "--data", data, "--out", root / "m.json", "--renders",
        root / "renders")
    assert same_metrics(metrics, json.loads((root / "m.json").read_text()))
    assert metrics["psnr"] > 10 and metrics["penetration_exact"]["rate_percent"] == 0

    dataset = dama.read_dataset(data)
    avatar = dama.Avatar.load(root / "py")
    test = dataset.split_indices("test")
    view = dataset.views[test[0]]
    rgb = avatar.render(view.camera)["rgb"]
    assert torch.equal(avatar.render(view.camera, device="cpu")["rgb"], rgb)
    dama.write_png(root / "py.png", rgb)
    assert (root / "py.png").read_bytes() == (root / "renders" / f"{view.name}_rgb.png").read_bytes()


def test_avatar_operations(run, tmp_path):
    root, data, _, _ = run
    avatar = dama.Avatar.load(root / "py")
    assert avatar.layers[0] == "skin" and len(avatar.layers) >= 2
    skin = avatar.layer("skin")
    assert dama._dama._data_ptr(skin["color"]) == avatar.layer("skin")["color"].data_ptr()
    check = avatar.check()
    assert check["body_penetration_exact"]["rate_percent"] == 0
    garment = avatar.layers[-1]
    report = avatar.remove(garment)
    assert garment not in avatar.layers and report["check"]["body_penetration_exact"]["rate_percent"] == 0
    params = avatar.body_params
    params["body_pose"] = params["body_pose"].clone()
    params["body_pose"][3 * 17 + 2] += 0.5  # left elbow
    moved = avatar.pose({"body_pose": params["body_pose"]})
    assert not torch.equal(moved.splats()["means"], avatar.splats()["means"])
    meshes = moved.mesh()
    assert meshes and all(m["vertices"].shape[1] == 3 for m in meshes)
    moved.save(tmp_path / "moved")
    assert dama.Avatar.load(tmp_path / "moved").layers == moved.layers


def test_interrupted_reconstruction_resumes_to_the_same_avatar(run):
    root, data, _, _ = run
    out = root / "interrupted"

    def stop_in_stage3(stage, done, total, values):
        if stage.startswith("stage 3") and done == 7:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        dama.reconstruct(data, out, preset="test", config=CONFIG, progress=stop_in_stage3)
    assert (out / "checkpoints").is_dir() and not (out / "avatar.json").exists()
    with pytest.raises(dama.Error, match="resume"):
        dama.reconstruct(data, out, preset="test", config=CONFIG)
    dama.reconstruct(data, out, preset="test", config=CONFIG, resume=True)
    assert layer_bytes(out) == layer_bytes(root / "py")


def test_bad_input_raises_dama_error_naming_it(run, tmp_path):
    root, data, _, _ = run
    with pytest.raises(dama.Error, match="missing"):
        dama.read_dataset(tmp_path / "missing")
    with pytest.raises(dama.Error, match="unknown configuration key 'stage3.nope'"):
        dama.reconstruct(data, tmp_path / "a", preset="test", config={"stage3": {"nope": 1}})
    with pytest.raises(dama.Error, match="preset"):
        dama.reconstruct(data, tmp_path / "a", preset="slow")
    with pytest.raises(dama.Error, match="'tpu' is not a device"):
        dama.reconstruct(data, tmp_path / "a", preset="test", device="tpu")
    assert not (tmp_path / "a").exists()
    avatar = dama.Avatar.load(root / "py")
    with pytest.raises(dama.Error, match="'gpu' is not a device"):
        avatar.render(dama.read_dataset(data).views[0].camera, device="gpu")
    with pytest.raises(dama.Error, match="'gpu' is not a device"):
        avatar.reorder(avatar.layers, refine=[avatar.layers[-1]], device="gpu")
    with pytest.raises(dama.Error, match="no layer 'cape'"):
        dama.Avatar.load(root / "py").layer("cape")
