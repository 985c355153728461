"""Benchmark: encode and decode cost per frame of the hilbus codec (E2E P11 included), p50/p99 in µs.

Run: python tools/bench_codec.py [--frames N]
"""

from __future__ import annotations

import argparse
import gc
import platform
import random
import statistics
import time

from hilbus.bus.codec import Codec, Decoded


def _percentiles(ns: list[int]) -> tuple[float, float]:
    ns = sorted(ns)
    return ns[len(ns) // 2] / 1e3, ns[min(len(ns) - 1, int(0.99 * len(ns)))] / 1e3


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "cpu ?"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20_000, help="frames per message (default %(default)s)")
    args = parser.parse_args()
    rng = random.Random(1)
    print(
        f"python {platform.python_version()} on {platform.machine()} ({_cpu()}); "
        f"{args.frames} frames per message; µs per frame"
    )
    print(f"{'message':<22} {'signals':>7} {'enc p50':>8} {'enc p99':>8} {'dec p50':>8} {'dec p99':>8}")
    all_enc, all_dec = [], []
    clock = time.perf_counter_ns
    for node, peer in (("PLANT", "ECU"), ("ECU", "PLANT")):
        tx, rx = Codec(node), Codec(peer)
        for name, spec in tx.tx.items():
            values = [{s: rng.uniform(spec.minimum[s], spec.maximum[s]) for s in spec.signals} for _ in range(256)]
            enc, dec, frames = [], [], []
            gc.disable()
            for i in range(args.frames):
                v = values[i & 255]
                t0 = clock()
                msg = tx.encode(name, v)
                enc.append(clock() - t0)
                frames.append(msg)
            for msg in frames:
                t0 = clock()
                out = rx.decode(msg)
                dec.append(clock() - t0)
                assert isinstance(out, Decoded)
            gc.enable()
            (e50, e99), (d50, d99) = _percentiles(enc), _percentiles(dec)
            all_enc += enc
            all_dec += dec
            print(f"{name:<22} {len(spec.signals):>7} {e50:>8.2f} {e99:>8.2f} {d50:>8.2f} {d99:>8.2f}")
    (e50, e99), (d50, d99) = _percentiles(all_enc), _percentiles(all_dec)
    print(f"{'all messages':<22} {'':>7} {e50:>8.2f} {e99:>8.2f} {d50:>8.2f} {d99:>8.2f}")
    print(f"mean encode {statistics.fmean(all_enc) / 1e3:.2f} µs, mean decode {statistics.fmean(all_dec) / 1e3:.2f} µs")


if __name__ == "__main__":
    main()
