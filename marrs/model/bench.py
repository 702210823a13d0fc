"""The figures of `reactor bench model`: per-token streaming time (wall and thread CPU),
offline clips, FLOPs and torch calls per token, the machine's matmul rate, and several
models' streams interleaved token by token (`paired`)."""

from __future__ import annotations

import time


def matmul_gflops(device, n: int = 1024, seconds: float = 0.5, clock=time.perf_counter) -> float:
    """fp32 matmul throughput by wall time, or with clock=time.thread_time by the thread's
    CPU time (on a shared machine: what the core gives while this thread holds it)."""
    import torch

    a = torch.randn(n, n, device=device)
    b = torch.randn(n, n, device=device)
    a @ b
    reps, t0 = 0, clock()
    while clock() - t0 < seconds:
        a @ b
        reps += 1
    if device.type == "cuda":
        torch.cuda.synchronize()
    return 2 * n ** 3 * reps / (clock() - t0) / 1e9


def _call_counter():
    """A torch function mode counting the torch calls (ops, tensor methods) made in it."""
    from torch.overrides import TorchFunctionMode

    class Counter(TorchFunctionMode):
        n = 0

        def __torch_function__(self, func, types, args=(), kwargs=None):
            self.n += 1
            return func(*args, **(kwargs or {}))

    return Counter()


def _pct(xs, q):
    import numpy as np

    return round(float(np.percentile(np.asarray(xs) * 1e3, q)), 3)


def bench_one(model, args, peak: float, peak_cpu: float) -> dict:
    import numpy as np
    from torch.utils.flop_counter import FlopCounterMode

    from marrs.model import count_parameters
    from marrs.model.sampling import generate
    from marrs.model.streaming import StreamingReactor

    rng = np.random.default_rng(0)
    r = model.r
    frames = args.tokens * r + 8 * r
    actor = (rng.normal(size=(frames, 56, 3)) * 0.05).astype(np.float32)
    actor[:, 55] = [0.0, 0.9, 0.0]
    runs, captured = [], None
    for k in range(args.runs):
        s = StreamingReactor(model, seed=k, reanchor_distance=None, capture=not args.eager)
        captured = s.captured
        for f in actor[: 8 * r]:  # warm-up
            s.push(f)
        per_frame, per_token, cpu_token = [], [], []
        for f in actor[8 * r:]:
            t0 = time.perf_counter()
            c0 = time.thread_time()  # the CPU interval inside the wall one
            out = s.push(f)
            dc = time.thread_time() - c0
            dt = time.perf_counter() - t0
            per_frame.append(dt)
            if len(out):
                per_token.append(dt)
                cpu_token.append(dc)
        runs.append({"token_p50": _pct(per_token, 50), "token_p99": _pct(per_token, 99),
                     "token_cpu_p50": _pct(cpu_token, 50), "token_cpu_p99": _pct(cpu_token, 99),
                     "frame_p50": _pct(per_frame, 50), "frame_p99": _pct(per_frame, 99)})
    e = StreamingReactor(model, seed=0, reanchor_distance=None, capture=False)
    for f in actor[: 8 * r]:
        e.push(f)
    with FlopCounterMode(display=False) as fc:
        for f in actor[:r]:
            e.push(f)
    flops = fc.get_total_flops()
    with _call_counter() as calls:  # the per-op overhead the time goes to
        for f in actor[r:2 * r]:
            e.push(f)
    med = {k: round(float(np.median([x[k] for x in runs])), 3) for k in runs[0]}
    p50 = med["token_p50"] / 1e3
    offline = {}
    clip = actor[: args.frames]
    for b in [int(x) for x in args.batches.split(",") if x]:
        batch = np.repeat(clip[None], b, 0)
        generate(model, batch, "offline", seed=0, capture=not args.eager)  # warm-up (builds the graph)
        times, cpu = [], []
        for k in range(args.repeats):
            t0 = time.perf_counter()
            c0 = time.thread_time()
            generate(model, batch, "offline", seed=k, capture=not args.eager)
            cpu.append(time.thread_time() - c0)
            times.append(time.perf_counter() - t0)
        offline[f"batch_{b}"] = {"samples_per_s": round(b / float(np.median(times)), 2),
                                 "clip_ms_p50": round(float(np.median(times)) * 1e3, 2),
                                 "clip_cpu_ms_p50": round(float(np.median(cpu)) * 1e3, 2)}
    o = model.cfg.sampling
    return {
        "size": model.cfg.name,
        "parameters": {"total": count_parameters(model), "generator": count_parameters(model.generator),
                       "vae": count_parameters(model.vae)},
        "sampling": {"method": o.method, "steps": o.steps, "temperature": o.temperature,
                     "iterations": o.iterations},
        "stream_token_ms": {"p50": med["token_p50"], "p99": med["token_p99"],
                            "budget": round(1e3 * r / model.cfg.fps, 1)},
        "stream_token_cpu_ms": {"p50": med["token_cpu_p50"], "p99": med["token_cpu_p99"]},
        "stream_frame_ms": {"p50": med["frame_p50"], "p99": med["frame_p99"]},
        "stream_runs": runs,
        "offline": offline,
        "flops_per_token": int(flops),
        "torch_calls_per_token": calls.n,
        "captured": captured is not None,
        "graph_ops_per_token": captured.op_count() if captured is not None else None,
        "achieved_gflops": round(flops / p50 / 1e9, 3),
        "matmul_fraction": round(flops / p50 / 1e9 / peak, 4),
        "matmul_fraction_cpu": round(flops / (med["token_cpu_p50"] / 1e3) / 1e9 / peak_cpu, 4),
    }


def paired(models, specs: list[str], args) -> dict:
    """The models' streams interleaved: every actor frame goes to each stream in turn, so
    each token's CPU and wall time are measured beside the others' under the same load;
    per model p50 / p99 and the ratio of each p50 / p99 to the first model's."""
    import numpy as np

    from marrs.model.streaming import StreamingReactor

    rng = np.random.default_rng(1)
    r = models[0].r
    actor = (rng.normal(size=(args.tokens * args.runs * r + 8 * r, 56, 3)) * 0.05).astype(np.float32)
    actor[:, 55] = [0.0, 0.9, 0.0]
    streams = [StreamingReactor(m, seed=0, reanchor_distance=None, capture=not args.eager) for m in models]
    cpu: list[list[float]] = [[] for _ in models]
    wall: list[list[float]] = [[] for _ in models]
    for k, f in enumerate(actor):
        for i, s in enumerate(streams):
            t0, c0 = time.perf_counter(), time.thread_time()
            out = s.push(f)
            dc, dt = time.thread_time() - c0, time.perf_counter() - t0
            if len(out) and k >= 8 * r:  # after the warm-up tokens
                cpu[i].append(dc)
                wall[i].append(dt)
    rows = []
    for i, spec in enumerate(specs):
        row = {"model": spec, "tokens": len(cpu[i]),
               "token_cpu_ms": {"p50": _pct(cpu[i], 50), "p99": _pct(cpu[i], 99)},
               "token_ms": {"p50": _pct(wall[i], 50), "p99": _pct(wall[i], 99)}}
        row["ratio_to_first"] = {f"{kind}_{q}": round(row[kind][q] / rows[0][kind][q], 3) if rows else 1.0
                                 for kind in ("token_cpu_ms", "token_ms") for q in ("p50", "p99")}
        rows.append(row)
    return {"interleaved": "token by token, one process", "rows": rows}
