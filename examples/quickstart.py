"""dama from Python in one page: a synthetic subject, a reconstruction with its loss curve, a
render of a test view against its photo, and every metric.

    python3 examples/quickstart.py --out dama_quickstart            # `fast` preset, 256², minutes
    python3 examples/quickstart.py --out /tmp/q --preset test --tiny  # seconds (what CI runs)
"""
import argparse
import math
import os

import torch

import dama


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="dama_quickstart")
    parser.add_argument("--subject", type=int, default=0)
    parser.add_argument("--preset", default="fast", choices=["test", "fast", "paper"])
    parser.add_argument("--tiny", action="store_true", help="64² images, a few iterations")
    args = parser.parse_args()

    data = os.path.join(args.out, "data")
    avatar_dir = os.path.join(args.out, "avatar")
    config = None
    if args.tiny:
        config = {"resolution": 64, "stage1": {"iterations": 20, "body_iterations": 10},
                  "stage3": {"iterations_per_layer": 10, "joint_iterations": 10}}
    if not os.path.exists(data):
        dama.synth(args.subject, data, res=64 if args.tiny else 256,
                   train_views=4 if args.tiny else 20, test_views=2 if args.tiny else 12)

    dataset = dama.read_dataset(data)
    train = dataset.split_indices("train")
    image, alpha = dataset.image(train[0], alpha=True)
    print(f"{dataset}: labels {dataset.labels}; view 0 is {tuple(image.shape)}, "
          f"{(dataset.mask(train[0]) > 0).float().mean():.0%} of it the subject")

    curve = []  # (stage, iteration, loss) from the reconstruction's progress

    def progress(stage, done, total, values):
        if "loss" in values:
            curve.append((stage, done, values["loss"]))

    if not os.path.exists(os.path.join(avatar_dir, "avatar.json")):
        summary = dama.reconstruct(data, avatar_dir, preset=args.preset, config=config,
                                   progress=progress)
        print(f"reconstructed {summary['gaussians']} Gaussians in "
              f"{sum(summary['stage_seconds'].values()):.0f} s")

    avatar = dama.Avatar.load(avatar_dir)
    view = dataset.views[dataset.split_indices("test")[0]]
    render = avatar.render(view.camera)
    photo = dataset.image(dataset.split_indices("test")[0])
    psnr = -10 * math.log10(torch.mean((render["rgb"] - photo) ** 2).item())
    dama.write_png(os.path.join(args.out, "render.png"), torch.cat([photo, render["rgb"]], 1))
    print(f"{avatar}: test view {view.name} PSNR {psnr:.2f} dB "
          f"(photo | render in {args.out}/render.png)")

    metrics = dama.evaluate(avatar_dir, data)
    print(f"PSNR {metrics['psnr']:.2f} dB, SSIM {metrics['ssim']:.4f}, mIoU {metrics['miou']:.4f}, "
          f"penetration {metrics['penetration_exact']['rate_percent']:.2f} %")

    if curve:
        try:
            import matplotlib
            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:
            print("matplotlib is not installed: no loss plot")
            return
        fig, ax = plt.subplots(figsize=(7, 4))
        for stage in dict.fromkeys(s for s, _, _ in curve):
            points = [(i, loss) for s, i, loss in curve if s == stage]
            ax.plot(*zip(*points), label=stage)
        ax.set_xlabel("iteration")
        ax.set_ylabel("loss")
        ax.set_yscale("log")
        ax.legend(fontsize=7)
        fig.savefig(os.path.join(args.out, "loss.png"), dpi=100, bbox_inches="tight")
        print(f"loss curve: {args.out}/loss.png")


if __name__ == "__main__":
    main()
