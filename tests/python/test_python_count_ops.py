"""scripts/count_ops.py: every optimisation loop of a short reconstruction, with its iterations
(less the first, which carries the loop's set-up), its libtorch operations per iteration and
its scalar reads."""
import json
import pathlib
import subprocess
import sys

import dama

SCRIPT = pathlib.Path(__file__).resolve().parents[2] / "scripts" / "count_ops.py"
CONFIG = {"resolution": 64, "builtin_faces": 12000,
          "stage1": {"iterations": 8, "body_iterations": 6},
          "stage3": {"iterations_per_layer": 4, "joint_iterations": 4}}


def test_counts_the_operations_of_every_loop(tmp_path):
    data = tmp_path / "data"
    dama.synth(0, data, res=64, train_views=4, test_views=1, fit_noise_deg=0, fit_noise_shape=0,
               fit_noise_transl=0, samples=3000, body_faces=12000)
    out = tmp_path / "ops.json"
    printed = subprocess.run([sys.executable, str(SCRIPT), str(data), "--preset", "test",
                              "--config", json.dumps(CONFIG), "--json", str(out)],
                             check=True, capture_output=True, text=True).stdout
    loops = json.loads(out.read_text())
    assert loops["stage 1: body fit"]["iterations"] == 5
    assert loops["stage 1: label lifting"]["iterations"] == 7
    layer_loops = [name for name in loops if name.startswith("stage 3: layer ")]
    assert layer_loops
    for name in layer_loops:
        assert loops[name]["iterations"] == 3
    for name, loop in loops.items():
        # A rasterization, its backward and an Adam step are far more than 100 operations.
        assert loop["ops_per_iteration"] > 100, name
        assert loop["top"][0][1] > 1, name
        # The only scalars a step reads are the progress values, and those only because a
        # callback observes them (on a GPU every other read would wait on the device).
        assert loop["progress_values"] >= 1, name
        assert loop["scalar_reads_per_iteration"] == loop["progress_values"], name
        assert name in printed


def test_a_missing_dataset_is_named_and_exits_2(tmp_path):
    run = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path / "none")],
                         capture_output=True, text=True)
    assert run.returncode == 2
    assert str(tmp_path / "none" / "scene.json") in run.stderr
