"""`reactor bench model`: MARRS speed per size, printed as JSON.

Per size: streaming latency per token and per pushed frame (p50, p99; medians over
--runs fresh streams, every run listed), the thread CPU time per token (what the token
costs, without the time other processes held the core), offline samples
per second at batch 1 and 64 (60-frame clips; a clip's wall and thread CPU time), FLOPs
per streamed token (torch's flop counter) and the achieved fraction of the machine's measured fp32 matmul throughput
(by wall time, and by CPU time: the token's CPU time against the matmul's), and the
torch calls (ops and tensor methods) one streamed token makes eagerly. Streams run the
captured token step and offline clips the captured sampler (`marrs.model.capture`, each
built before timing) unless --eager; `captured` says whether the step was built,
`graph_ops_per_token` counts the aten ops it runs per token (the FLOPs and the eager
calls are counted on an eager stream: the arithmetic is the same).
Weights are random unless --model points at a checkpoint (speed does not depend on them).
With several --model, their streams also run interleaved token by token in one process
(`paired`): figures side by side under the same load, and their ratios to the first.
"""

from __future__ import annotations

import argparse
import json
import time


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("model", help="MARRS streaming latency, offline throughput, FLOPs",
                       description=__doc__.split("\n\n")[1])
    p.add_argument("--sizes", default="nano", help="comma-separated sizes (default: nano)")
    p.add_argument("--model", action="append", default=[], metavar="PATH[,KEY=VALUE...]",
                   help="checkpoint folder to time instead of --sizes; KEY=VALUE overrides a sampling "
                        "option of its config (steps, temperature, method, iterations, blend), "
                        "e.g. marrs/weights/nano,steps=3. Repeatable: with two or more, their streams "
                        "also run interleaved token by token in one process (`paired`: each token's "
                        "CPU time beside the others' under the same load, ratios to the first)")
    p.add_argument("--threads", type=int, default=2, help="torch threads (default: 2)")
    p.add_argument("--tokens", type=int, default=240, help="streamed tokens to time per run (default: 240)")
    p.add_argument("--runs", type=int, default=3,
                   help="streaming runs, each a fresh reactor; the JSON gives every run's p50/p99 "
                        "and their medians (default: 3)")
    p.add_argument("--repeats", type=int, default=5, help="offline repetitions (default: 5)")
    p.add_argument("--batches", default="1,64", help="offline batch sizes (default: 1,64)")
    p.add_argument("--frames", type=int, default=60, help="offline clip length (default: 60)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--eager", action="store_true",
                   help="without the captured token step and offline sampler (every op from Python)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from marrs.model import MARRS, checkpoint, model_config
    from marrs.model.bench import bench_one, matmul_gflops, paired

    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    peak = matmul_gflops(device)
    peak_cpu = matmul_gflops(device, clock=time.thread_time) if device.type == "cpu" else peak
    models = []
    if args.model:
        models = [checkpoint.load_spec(spec, device=device)[0] for spec in args.model]
    else:
        for name in args.sizes.split(","):
            torch.manual_seed(0)
            models.append(MARRS(model_config(name.strip())).to(device).eval())
    results = []
    with torch.inference_mode():
        for m in models:
            results.append(bench_one(m, args, peak, peak_cpu))
        pair = paired(models, args.model, args) if len(args.model) > 1 else None
    from marrs.hardware import describe

    out = {"hardware": describe(), "threads": torch.get_num_threads(), "device": str(device),
           "matmul_gflops": round(peak, 2), "matmul_gflops_cpu": round(peak_cpu, 2), "results": results}
    if pair is not None:
        out["paired"] = pair
    print(json.dumps(out, indent=2))
    return 0
