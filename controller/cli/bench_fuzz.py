"""`reactor bench fuzz`: hostile datagrams at the actor stream's decoder and receiver, JSON.

Seeded datagrams over both wire formats and all kinds (controller/sources/fuzz.py), about
70% of them mutated: first --packets straight through the decoder (every one must be
accepted or rejected with a reason: `crashes` counts anything else), then --udp of them
sent to a live receiver on 127.0.0.1 followed by one e-stop (every datagram counted, the
receiver alive, the e-stop obeyed). Datagrams the kernel drops on a full socket buffer
(a loaded machine) never reach the receiver: they are read from /proc/net/snmp and
reported as `kernel_drops`.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fuzz", help="fuzz the actor stream's decoder and receiver (JSON)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--packets", type=int, default=1_000_000, help="datagrams through the decoder (default 1000000)")
    p.add_argument("--udp", type=int, default=100_000, help="datagrams through a live receiver (default 100000)")
    p.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")
    p.add_argument("--out", help="also write the JSON here")
    p.set_defaults(func=run)


def run(args) -> int:
    from tqdm import tqdm

    from controller.sources import fuzz
    from marrs.hardware import describe

    t0 = time.perf_counter()
    gen = tqdm(itertools.islice(fuzz.packets(args.seed), args.packets), total=args.packets,
               desc="decoder", unit="pkt", mininterval=2.0)
    decoded = fuzz.decode_all(gen)
    t1 = time.perf_counter()
    gen = tqdm(itertools.islice(fuzz.packets(args.seed + 1), args.udp), total=args.udp,
               desc="receiver", unit="pkt", mininterval=2.0)
    received = fuzz.through_receiver(gen)
    t2 = time.perf_counter()
    lost = received["uncounted"] if received["kernel_drops"] is None else received["uncounted_beyond_kernel_drops"]
    ok = (decoded["crashes"] == 0 and lost == 0 and received["receiver_alive"]
          and received["fault"] is None and received["estop_after_obeyed"])
    report = {"hardware": describe(threads=1), "seed": args.seed, "ok": ok,
              "decoder": {"packets": args.packets, "seconds": round(t1 - t0, 1), **decoded},
              "receiver": {"seconds": round(t2 - t1, 1), **received}}
    text = json.dumps(report, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    return 0 if ok else 1
