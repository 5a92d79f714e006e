#!/usr/bin/env python3
"""Counts the libtorch operations that each optimisation loop of a reconstruction runs per
iteration: the leaves of the autograd profiler's call tree, less the ops that only make views or
read a scalar. On a GPU each of them is (about) one kernel launch and a few microseconds of host
time, whatever the resolution, so the counts bound what a loop can reach there: the device does
not help a loop that is launch-bound.

The reconstruction runs on the CPU through the Python module (scripts/setup.sh installs it for
/usr/bin/python3); the progress callback marks the end of every iteration, and the ops between
two marks of a loop are that iteration's (the first iteration of each loop, which carries its
set-up, is left out). Scalar reads (`.item()`: on a GPU each waits for the device to finish
the queued work) are counted apart, with the number of values the loop reports to the progress
callback, which reads them every iteration only because a callback observes them.

  /usr/bin/python3 scripts/count_ops.py DATA [--preset P] [--config JSON] [--json FILE]

--config overrides the preset as `dama reconstruct --config` does, e.g. fewer iterations and a
smaller resolution: the counts per iteration do not depend on either.
"""
import argparse
import collections
import json
import os
import sys
import tempfile

import torch

import dama

# Ops that launch no kernel on a GPU: views, allocations without a fill, scalar reads.
NO_LAUNCH = {
    "aten::view", "aten::reshape", "aten::_reshape_alias", "aten::_unsafe_view", "aten::alias",
    "aten::as_strided", "aten::detach", "detach", "aten::t", "aten::mT", "aten::select",
    "aten::slice", "aten::narrow", "aten::unsqueeze", "aten::squeeze", "aten::expand",
    "aten::expand_as", "aten::view_as", "aten::permute", "aten::transpose", "aten::movedim",
    "aten::flatten", "aten::unflatten", "aten::unfold", "aten::diagonal", "aten::unbind",
    "aten::split", "aten::split_with_sizes", "aten::chunk", "aten::empty", "aten::empty_like",
    "aten::empty_strided", "aten::resize_", "aten::set_", "aten::lift", "aten::lift_fresh",
    "aten::is_nonzero", "aten::item", "aten::_local_scalar_dense", "aten::result_type",
    "aten::resolve_conj", "aten::resolve_neg",
}
MARK = "dama_iteration|"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("data")
    parser.add_argument("--preset", default="test")
    parser.add_argument("--config", default=None, help="a JSON object overriding the preset")
    parser.add_argument("--json", default=None, help="write the counts here too")
    args = parser.parse_args()
    try:
        config = json.loads(args.config) if args.config else None
    except json.JSONDecodeError as e:
        parser.error("--config is not JSON: %s" % e)

    value_counts = {}

    def progress(stage, done, total, values):
        value_counts[stage] = len(values)
        with torch.autograd.profiler.record_function("%s%s|%d" % (MARK, stage, done)):
            pass

    with tempfile.TemporaryDirectory(prefix="dama_count_ops_") as out:
        with torch.autograd.profiler.profile() as prof:
            try:
                dama.reconstruct(args.data, os.path.join(out, "avatar"), preset=args.preset,
                                 config=config, device="cpu", progress=progress)
            except dama.Error as e:
                print("count_ops: %s" % e, file=sys.stderr)
                return 2

    loops = collections.OrderedDict()  # stage → [iterations, Counter of op names, scalar reads]
    pending = collections.Counter()
    reads = 0
    last = {}
    for e in sorted(prof.function_events, key=lambda e: e.time_range.start):
        if e.name.startswith(MARK):
            stage, done = e.name[len(MARK):].rsplit("|", 1)
            done, before = int(done), last.get(stage, 0)
            last[stage] = done
            if before > 0 and done > before:
                loop = loops.setdefault(stage, [0, collections.Counter(), 0])
                loop[0] += done - before
                loop[1].update(pending)
                loop[2] += reads
            pending = collections.Counter()
            reads = 0
        elif e.name == "aten::_local_scalar_dense":
            reads += 1
        elif not e.cpu_children and e.name not in NO_LAUNCH:
            pending[e.name] += 1

    report = {}
    for stage, (iterations, ops, scalar_reads) in loops.items():
        per_iteration = sum(ops.values()) / iterations
        top = [[name, round(n / iterations, 1)] for name, n in ops.most_common(10)]
        report[stage] = {"iterations": iterations, "ops_per_iteration": per_iteration, "top": top,
                         "scalar_reads_per_iteration": scalar_reads / iterations,
                         "progress_values": value_counts.get(stage, 0)}
        print("%-32s %6d iterations %8.1f ops per iteration (%s); %g scalar reads (%d progress "
              "values)" % (stage, iterations, per_iteration,
                           ", ".join("%s %g" % (name, n) for name, n in top[:5]),
                           scalar_reads / iterations, value_counts.get(stage, 0)))
    if args.json:
        with open(args.json + ".tmp", "w") as f:
            json.dump(report, f, indent=1)
        os.replace(args.json + ".tmp", args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
