#!/usr/bin/python3
"""Writes a short SMPL-X motion in AMASS's npz layout (z-up world, 30 fps): from the rest pose the
arms come down, the elbows bend, the torso turns and one knee lifts. For trying `dama animate`
without downloading AMASS. Usage: scripts/example_motion.py OUT.npz [--frames 60]"""
import argparse

import numpy as np

# SMPL-X joint ids (REFERENCE.md §D).
SPINE1, SPINE2, LEFT_HIP, LEFT_KNEE = 3, 6, 1, 4
LEFT_SHOULDER, RIGHT_SHOULDER, LEFT_ELBOW, RIGHT_ELBOW = 16, 17, 18, 19


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("out")
    parser.add_argument("--frames", type=int, default=60)
    args = parser.parse_args()
    t = np.linspace(0.0, 1.0, args.frames)
    ease = 0.5 - 0.5 * np.cos(np.pi * t)  # 0 → 1
    wave = np.sin(2 * np.pi * t)  # 0 → 1 → −1 → 0
    poses = np.zeros((args.frames, 165))
    poses[:, 0] = np.pi / 2  # upright in AMASS's z-up world

    def joint(j, axis, values):
        poses[:, 3 * j + axis] = values

    joint(LEFT_SHOULDER, 2, -1.1 * ease)
    joint(RIGHT_SHOULDER, 2, 1.1 * ease)
    joint(LEFT_ELBOW, 1, 1.6 * ease)
    joint(RIGHT_ELBOW, 1, -1.6 * ease)
    joint(SPINE1, 1, 0.25 * wave)
    joint(SPINE2, 1, 0.25 * wave)
    joint(LEFT_HIP, 0, -0.9 * np.maximum(wave, 0))
    joint(LEFT_KNEE, 0, 1.2 * np.maximum(wave, 0))
    trans = np.zeros((args.frames, 3))
    trans[:, 1] = -0.2 * t  # a small step forward (−y in AMASS's frame is the body's front here)
    np.savez(args.out, poses=poses, trans=trans, betas=np.zeros(16), mocap_frame_rate=np.array(30.0),
             gender=np.array("neutral"), surface_model_type=np.array("smplx"))


if __name__ == "__main__":
    main()
