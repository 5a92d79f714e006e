"""dama: layered, body-anchored 2D Gaussian avatars, from Python.

A thin layer over dama's C++ library (the same code as the ``dama`` command line): tensors cross
as ``torch.Tensor`` without copies, ``rasterize`` and ``Body.pose`` are differentiable through
``torch.autograd``, bad input raises ``dama.Error`` (a ``ValueError``) with the command line's
message. See docs/python.md.
"""
import torch  # registers the tensor types the extension module returns

from ._dama import (  # noqa: F401
    NUM_SUBJECTS,
    Avatar,
    Body,
    Camera,
    Dataset,
    DatasetView,
    Error,
    evaluate,
    import_subject,
    look_at,
    rasterize,
    set_log_level,
    read_body_params,
    read_dataset,
    read_image,
    reconstruct,
    retain_freed_memory,
    synth,
    write_body_params,
    write_png,
)

__all__ = [
    "Avatar", "Body", "Camera", "Dataset", "DatasetView", "Error", "NUM_SUBJECTS", "evaluate",
    "import_subject", "look_at", "rasterize", "read_body_params", "read_dataset", "read_image", "reconstruct",
    "retain_freed_memory", "set_log_level", "synth", "write_body_params", "write_png",
]
