"""dama.rasterize from Python: autograd against finite differences, tensors shared, errors."""
import pytest
import torch

import dama


def tiny_scene(dtype=torch.float64):
    """Three face-on-ish surfels in front of a 12×10 camera looking down +z."""
    camera = dama.Camera(K=[[14.0, 0, 6.0], [0, 14.0, 5.0], [0, 0, 1]],
                         world_to_camera=torch.eye(4), width=12, height=10)
    means = torch.tensor([[0.0, 0.0, 2.0], [0.12, -0.05, 2.3], [-0.1, 0.08, 2.6]], dtype=dtype)
    quats = torch.tensor([[1.0, 0.1, 0.0, 0.0], [0.95, 0.0, 0.2, 0.1], [1.0, 0.0, 0.0, 0.3]],
                         dtype=dtype)
    scales = torch.tensor([[0.15, 0.1], [0.12, 0.2], [0.2, 0.15]], dtype=dtype)
    opacities = torch.tensor([0.6, 0.5, 0.7], dtype=dtype)
    features = torch.tensor([[1.0, 0.2, 0.1], [0.1, 0.9, 0.3], [0.2, 0.3, 1.0]], dtype=dtype)
    return camera, [means, quats, scales, opacities, features]


def test_gradients_match_finite_differences():
    camera, inputs = tiny_scene()
    inputs = [t.clone().requires_grad_(True) for t in inputs]
    background = torch.tensor([0.3, 0.4, 0.5], dtype=torch.float64)

    def render(means, quats, scales, opacities, features):
        out = dama.rasterize(means, quats, scales, opacities, features, camera,
                             background=background)
        return out["features"], out["alpha"], out["depth"], out["normals"]

    assert torch.autograd.gradcheck(render, inputs, eps=1e-6, atol=1e-6, rtol=1e-4)


def test_render_is_visible_and_deterministic():
    camera, inputs = tiny_scene(torch.float32)
    a = dama.rasterize(*inputs, camera)
    b = dama.rasterize(*inputs, camera)
    assert a["features"].shape == (10, 12, 3)
    assert a["alpha"].shape == (10, 12, 1)
    assert a["alpha"].max() > 0.5
    assert torch.equal(a["features"], b["features"])


def test_retained_heap_gives_the_same_render():
    camera, inputs = tiny_scene(torch.float32)
    before = dama.rasterize(*inputs, camera)
    dama.retain_freed_memory()
    for _ in range(3):  # freed buffers are now reused rather than fresh zero pages
        after = dama.rasterize(*inputs, camera)
        for name in ("features", "alpha", "depth", "normals"):
            assert torch.equal(before[name], after[name])


def test_tensors_cross_without_a_copy():
    camera, inputs = tiny_scene(torch.float32)
    for t in inputs:
        assert dama._dama._data_ptr(t) == t.data_ptr()
    avatar_like = dama.rasterize(*inputs, camera)["features"]
    assert dama._dama._data_ptr(avatar_like) == avatar_like.data_ptr()


def test_bad_input_raises_dama_error_naming_the_field():
    camera, inputs = tiny_scene(torch.float32)
    inputs[0] = inputs[0][:, :2]
    with pytest.raises(dama.Error, match="splats.means"):
        dama.rasterize(*inputs, camera)
    assert issubclass(dama.Error, ValueError)
    with pytest.raises(dama.Error, match="Camera.K"):
        dama.Camera(K=[[1.0, 0.0], [0.0, 1.0]], world_to_camera=torch.eye(4), width=4, height=4)
    with pytest.raises(dama.Error):
        dama.Camera(K=torch.eye(3) * float("nan"), world_to_camera=torch.eye(4), width=4,
                    height=4)
