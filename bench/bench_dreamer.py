"""Dreamer generation throughput of the default profile's dreamer, against torch's matmul rate here.

Generation is what the dream stage runs per panorama: E's semantic branch on A's view and G on
[f_B^T, f_A^S] (texture codes of B's few source views are shared by a whole room, so they are
left out). FLOPs are counted by torch's FlopCounterMode (2 per multiply-add). Matmul and
generation are timed alternately, so that load from other processes hits both alike.
"""
from __future__ import annotations

import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from pipeline.config import load_config
from stages.dreamer.model import Dreamer, for_generation

BATCH = 8


def _rate(fn, seconds: float) -> float:
    """Calls per second of fn, after a warm-up call."""
    fn()
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        fn()
        n += 1
    return n / (time.perf_counter() - start)


def run() -> list[dict]:
    cfg = load_config("default").dreamer  # the model and resolution `make augment` dreams with
    h, w = cfg.resolution
    torch.manual_seed(0)
    model = for_generation(Dreamer(cfg.net()))  # as load_dreamer gives it to the dream stage
    panos = torch.rand(BATCH, 3, h, w)
    if cfg.class_stats:  # a class map as the fourth channel: a few classes in horizontal bands
        panos = torch.cat([panos, (torch.arange(h) * 5 // h).float().view(1, 1, h, 1).expand(BATCH, 1, h, w)], 1)
    f_tex = model.E.texture(panos[:1]).detach().expand(BATCH, -1, -1, -1)

    @torch.no_grad()
    def generate():
        return model.G(f_tex, model.E.semantic(panos))

    with FlopCounterMode(display=False) as counter:
        generate()
    flops_per_pano = counter.get_total_flops() / BATCH

    n = 2048
    a, b = torch.randn(n, n), torch.randn(n, n)
    matmul_rates, gen_rates = [], []
    for _ in range(3):
        matmul_rates.append(_rate(lambda: a @ b, 1.0) * 2 * n**3)
        gen_rates.append(_rate(generate, 2.0) * BATCH)
    matmul = max(matmul_rates)
    panos_per_s = max(gen_rates)
    achieved = panos_per_s * flops_per_pano
    threads = torch.get_num_threads()
    return [
        {"name": "dreamer_generation_throughput", "value": round(panos_per_s, 2), "unit": "panoramas/s",
         "target": None, "note": f"default profile: {w}x{h}, sem stride {cfg.sem_stride}, {cfg.upsample} upsampling, batch {BATCH}, fp32, {threads} threads"},
        {"name": "dreamer_flops_per_pano", "value": round(flops_per_pano / 1e9, 3), "unit": "GFLOP",
         "target": None, "note": "E semantic branch + G, FlopCounterMode"},
        {"name": "dreamer_matmul_rate", "value": round(matmul / 1e9, 1), "unit": "GFLOP/s",
         "target": None, "note": f"torch fp32 {n}x{n} matmul, best of 3"},
        {"name": "dreamer_fraction_of_matmul", "value": round(achieved / matmul, 3), "unit": "fraction",
         "target": 0.4, "note": f"generation at {achieved / 1e9:.1f} GFLOP/s"},
    ]


if __name__ == "__main__":
    for row in run():
        print(row)
