"""Per-call overhead of dama.rasterize from Python against the same call timed in C++.

    PYTHONPATH=build/python python3 bench/bench_python_rasterize.py [--splats 20000] [--res 256]

Both time the forward pass on the same tensors in the same process: the C++ side loops inside
the extension (dama._dama._time_rasterize), the Python side calls dama.rasterize. Also prints the
module's import time (a fresh interpreter, `import dama`, torch included and alone).
"""
import argparse
import os
import subprocess
import sys
import time

import torch

import dama


def scene(count, res, seed=0):
    g = torch.Generator().manual_seed(seed)
    means = torch.rand(count, 3, generator=g) * torch.tensor([1.0, 1.8, 0.6]) + torch.tensor(
        [-0.5, -0.9, 1.7])
    quats = torch.nn.functional.normalize(torch.randn(count, 4, generator=g), dim=1)
    scales = torch.rand(count, 2, generator=g) * 0.01 + 0.003
    opacities = torch.rand(count, generator=g) * 0.5 + 0.3
    features = torch.rand(count, 3, generator=g)
    f = res * 1.1
    camera = dama.Camera(K=[[f, 0, res / 2], [0, f, res / 2], [0, 0, 1]],
                         world_to_camera=torch.eye(4), width=res, height=res)
    return (means, quats, scales, opacities, features), camera


def import_seconds(statement):
    code = f"import time; t = time.perf_counter(); {statement}; print(time.perf_counter() - t)"
    runs = [float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                 check=True).stdout) for _ in range(3)]
    return min(runs)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--splats", type=int, default=20000)
    parser.add_argument("--res", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--threads", type=int, default=os.cpu_count(),
                        help="torch threads (default: every core, as the dama command uses)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    tensors, camera = scene(args.splats, args.res)
    for _ in range(3):
        dama.rasterize(*tensors, camera)  # warm-up
    # Interleaved rounds, the best of each side: a busy machine slows both alike.
    cpp, py = float("inf"), float("inf")
    for _ in range(5):
        cpp = min(cpp, dama._dama._time_rasterize(*tensors, camera, repeats=args.repeats))
        start = time.perf_counter()
        for _ in range(args.repeats):
            dama.rasterize(*tensors, camera)
        py = min(py, (time.perf_counter() - start) / args.repeats)
    print(f"rasterize forward, {args.splats} splats, {args.res}x{args.res}, "
          f"{torch.get_num_threads()} threads:")
    print(f"  C++ {1e3 * cpp:.2f} ms/call, Python {1e3 * py:.2f} ms/call, "
          f"overhead {1e3 * (py - cpp):.3f} ms ({100 * (py - cpp) / cpp:.1f} %)")
    torch_s = import_seconds("import torch")
    dama_s = import_seconds("import dama")
    print(f"import time: import dama {dama_s:.2f} s (import torch alone {torch_s:.2f} s)")


if __name__ == "__main__":
    main()
