"""dama.Body from Python: the same posed mesh as `dama body`, differentiable in the pose."""
import math
import os
import subprocess

import pytest
import torch

import dama

DAMA = os.environ.get("DAMA_EXECUTABLE", "dama")


@pytest.fixture(scope="module")
def body():
    return dama.Body("builtin")


def read_obj_vertices(path):
    rows = [line.split()[1:4] for line in open(path) if line.startswith("v ")]
    return torch.tensor([[float(x) for x in r] for r in rows])


def test_posed_body_equals_the_command_line(body, tmp_path):
    params = {"body_pose": torch.zeros(63), "global_orient": torch.tensor([0.0, 0.4, 0.0]),
              "transl": torch.tensor([0.1, 0.0, -0.2]), "betas": torch.tensor([0.5, -0.3])}
    params["body_pose"][3 * 15 + 2] = -1.0  # left shoulder
    dama.write_body_params(tmp_path / "p.npz", params)
    subprocess.run([DAMA, "--quiet", "body", "--params", str(tmp_path / "p.npz"), "--out",
                    str(tmp_path / "posed.obj")], check=True)
    cli = read_obj_vertices(tmp_path / "posed.obj")
    posed = body.pose(params)
    assert posed["vertices"].shape == cli.shape
    assert torch.allclose(posed["vertices"], cli, atol=2e-5)
    assert posed["faces"].shape == (body.num_faces, 3)
    assert posed["joints"].shape == (len(body.joint_names), 3)


def test_pose_is_differentiable(body):
    pose = torch.zeros(63, requires_grad=True)
    v = body.pose({"body_pose": pose})["vertices"]
    target = v.detach() + 0.01
    loss = ((v - target) ** 2).sum()
    loss.backward()
    assert pose.grad is not None and pose.grad.abs().sum() > 0
    # One coordinate against a central difference (float32 posing: a loose tolerance).
    k, h = 3 * 17 + 1, 1e-2
    def value(x):
        p = torch.zeros(63)
        p[k] = x
        return ((body.pose({"body_pose": p})["vertices"] - target) ** 2).sum().item()
    fd = (value(h) - value(-h)) / (2 * h)
    assert math.isclose(pose.grad[k].item(), fd, rel_tol=0.05, abs_tol=1e-3)


def test_bad_parameters_raise_dama_error(body):
    with pytest.raises(dama.Error, match="unknown body parameter 'bodypose'"):
        body.pose({"bodypose": torch.zeros(63)})
    with pytest.raises(dama.Error, match="body_pose"):
        body.pose({"body_pose": torch.zeros(62)})
    with pytest.raises(dama.Error, match="body_pose"):
        body.pose({"body_pose": torch.full((63,), float("nan"))})
    with pytest.raises(dama.Error, match="model"):
        dama.Body("smpl")
