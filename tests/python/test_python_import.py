"""dama.import_subject: the same dataset as `dama import` on the same mesh; bad input raises
dama.Error naming it."""
import json
import os
import subprocess

import pytest

import dama

DAMA = os.environ.get("DAMA_EXECUTABLE", "dama")
SMALL = {"res": 64, "train_views": 4, "test_views": 2, "samples": 2000, "body_faces": 12000,
         "fit_iterations": 20}


@pytest.fixture(scope="module")
def subject(tmp_path_factory):
    root = tmp_path_factory.mktemp("import")
    dama.synth(0, root / "synth", res=64, train_views=2, test_views=1, samples=1000,
               body_faces=12000, export_glb=True)
    return root, root / "synth" / "subject.glb"


def tree_bytes(root):
    out = {}
    for d, _, files in os.walk(root):
        for f in files:
            path = os.path.join(d, f)
            out[os.path.relpath(path, root)] = open(path, "rb").read()
    return out


def test_import_equals_the_command_line(subject):
    root, glb = subject
    report = dama.import_subject(glb, root / "py", **SMALL)
    assert report["parts"] >= 4
    assert "trousers" in report["part_table"].lower()
    assert report["body_params"]["betas"].numel() > 0
    assert not report["fit_poor"], report["fit_verdict"]
    args = ["--res", 64, "--train-views", 4, "--test-views", 2, "--samples", 2000,
            "--body-faces", 12000, "--fit-iterations", 20]
    subprocess.run([DAMA, "--quiet", "import", "--mesh", glb, "--out", root / "cli",
                    *map(str, args)], check=True)
    py, cli = tree_bytes(root / "py"), tree_bytes(root / "cli")
    assert py.keys() == cli.keys()
    for name in py:
        if name == "fit.json":  # holds the fit's wall time
            a, b = json.loads(py[name]), json.loads(cli[name])
            a.pop("seconds"), b.pop("seconds")
            assert a == b
            for key in ("body_outside_clothing_percent", "body_outside_skin_percent"):
                assert report[key] == pytest.approx(a[key]), key
        else:
            assert py[name] == cli[name], name
    assert len(dama.read_dataset(root / "py").views) == 6


def test_bad_input_raises_dama_error_naming_it(subject, tmp_path):
    root, glb = subject
    with pytest.raises(dama.Error, match="none.glb"):
        dama.import_subject(tmp_path / "none.glb", tmp_path / "out")
    with pytest.raises(dama.Error, match="--fit-iterations"):
        dama.import_subject(glb, tmp_path / "out", fit_iterations=-1)
    with pytest.raises(dama.Error, match="--res"):
        dama.import_subject(glb, tmp_path / "out", res=8)
    assert not (tmp_path / "out").exists()
