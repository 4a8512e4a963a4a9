"""Benchmark: where the time of one pretraining step goes, and its overhead over the bare network.

One optimizer step of :class:`primal.train.module.MotorModule` is split into phases, each timed
by process CPU time with one torch thread (default: stable while other jobs share the cores) or
by wall clock (``--clock wall``; on CUDA always wall clock, synchronised per phase):

  data      B x ``WindowDataset[i]`` from a fake prepared store + ``default_collate`` (what the
            DataLoader does with ``num_workers=0``)
  canon     ``canonical_batch``: shape noise, FK of frame 0, canonical frame, FK of the window
  noise     t ~ U{0..T-1}, eps, q(x_t | x0)
  forward   the denoiser forward
  losses    ``diffusion_losses`` (L_simple + FK + FKV: the FK of the predicted params)
  backward  ``loss.backward()`` (through the denoiser and the FK)
  optim     AdamW step + zero_grad + EMA update

and compared with a *bare* step: the same denoiser's forward + MSE + backward on a ready batch.
``ratio = full step / bare forward+backward`` (target <= 1.3), from the phase medians; ``ratio_min``
from the fastest step of each kind; ``ratio_added = 1 + (data + canon + noise + losses + optim) /
bare`` with the losses' forward + backward timed on their own (a ready prediction): the estimate
least disturbed by noise in the big forward/backward phases (at paper size they vary by more than
the whole overhead). Lightning's own per-step overhead (logging, callbacks) is not included.

Sizes: ``paper`` = conf/model/*.yaml at batch 256 (conf/profile/paper.yaml), ``cpu`` = the model
sizes of conf/profile/cpu.yaml at batch 64. Writes reports/benchmarks/train_step.json.

  python benchmarks/train_step.py                      # both sizes, both models (~2-4 min on 2 cores)
  python benchmarks/train_step.py --sizes cpu --steps 20
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "src"), str(ROOT / "tests")]

import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402
import yaml  # noqa: E402
from torch.utils.data import default_collate  # noqa: E402

from fakes import write_fake_store  # noqa: E402  (tests/fakes.py: smooth random sequences)
from primal.data.dataset import WindowDataset, canonical_batch  # noqa: E402
from primal.data.store import MotionStore  # noqa: E402
from primal.io_utils import write_json  # noqa: E402
from primal.models.factory import num_parameters  # noqa: E402
from primal.train.losses import diffusion_losses  # noqa: E402
from primal.train.module import MotorModule, step_seed  # noqa: E402

PHASES = ("data", "canon", "noise", "forward", "losses", "backward", "optim")
BODY = {"kind": "mannequin", "model_path": None, "num_betas": 16}
HORIZON = 15


def load_yaml(rel: str) -> dict:
    return yaml.safe_load((ROOT / rel).read_text())


def size_configs() -> dict[str, dict]:
    """{'paper': {'model': {...}, 'batch': 256}, 'cpu': {...}} from the Hydra config files."""
    cpu = load_yaml("conf/profile/cpu.yaml")
    paper = load_yaml("conf/profile/paper.yaml")
    return {
        "paper": {"overrides": paper.get("model", {}), "batch": int(paper["train"]["batch_size"])},
        "cpu": {"overrides": cpu.get("model", {}), "batch": int(cpu["train"]["batch_size"])},
    }


def model_config(kind: str, overrides: dict) -> dict:
    cfg = {k: v for k, v in load_yaml(f"conf/model/{kind}.yaml").items()}
    cfg.update(overrides)
    cfg.update(kind=kind, horizon=HORIZON)
    return cfg


CLOCKS = {"cpu": time.process_time, "wall": time.perf_counter}


class Clock:
    """Phase timer: process CPU time (``cpu``, robust to other jobs on a shared machine when
    torch runs one thread) or wall clock (``wall``); synchronises CUDA before reading."""

    kind = "cpu"

    def __init__(self, device: torch.device) -> None:
        self.cuda = device.type == "cuda"
        self.now = CLOCKS["wall" if self.cuda else Clock.kind]
        self.t = self.now()

    def lap(self) -> float:
        if self.cuda:
            torch.cuda.synchronize()
        now = self.now()
        dt, self.t = now - self.t, now
        return dt


def full_step(module: MotorModule, opt: torch.optim.Optimizer, ds: WindowDataset, step: int, batch: int,
              device: torch.device) -> dict[str, float]:
    """One training step exactly as ``MotorModule.training_step`` + the optimizer/EMA, phase by phase."""
    cfg = module.cfg
    clock = Clock(device)
    items = [ds[i] for i in range(step * batch, (step + 1) * batch)]
    b = {k: v.to(device) for k, v in default_collate(items).items()}
    out = {"data": clock.lap()}
    torch.manual_seed(step_seed(cfg.seed, step))
    g = torch.Generator().manual_seed(step_seed(cfg.seed, step) + 1)
    x0, betas = canonical_batch(b, module.body, cfg.shape_noise, g, vel_scale=cfg.vel_scale)
    out["canon"] = clock.lap()
    t = torch.randint(0, cfg.num_timesteps, (x0.shape[0],), generator=g).to(device)
    noise = torch.randn(x0.shape, generator=g).to(x0)
    x_t = module.schedule.add_noise(x0, noise, t)
    out["noise"] = clock.lap()
    x0_hat = module.model(x_t, t, x0[:, 0])
    out["forward"] = clock.lap()
    losses = diffusion_losses(x0_hat, x0, betas, module.body, cfg.loss, vel_scale=cfg.vel_scale)
    out["losses"] = clock.lap()
    losses["loss"].backward()
    out["backward"] = clock.lap()
    opt.step()
    opt.zero_grad(set_to_none=True)
    module.ema.update(module.model, step)
    out["optim"] = clock.lap()
    return out


def bare_step(module: MotorModule, x_t: torch.Tensor, t: torch.Tensor, x0: torch.Tensor,
              device: torch.device) -> dict[str, float]:
    """The denoiser alone: forward + MSE + backward on a ready batch (no optimizer)."""
    clock = Clock(device)
    x0_hat = module.model(x_t, t, x0[:, 0])
    fwd = clock.lap()
    F.mse_loss(x0_hat, x0).backward()
    bwd = clock.lap()
    module.model.zero_grad(set_to_none=True)
    return {"forward": fwd, "backward": bwd}


def loss_step(module: MotorModule, x0_hat: torch.Tensor, x0: torch.Tensor, betas: torch.Tensor,
              device: torch.device) -> float:
    """The training losses alone, forward + backward to a ready prediction (what they add to a step)."""
    x = x0_hat.detach().requires_grad_(True)
    clock = Clock(device)
    diffusion_losses(x, x0, betas, module.body, module.cfg.loss, vel_scale=module.cfg.vel_scale)["loss"].backward()
    return clock.lap()


def median(rows: list[dict[str, float]]) -> dict[str, float]:
    return {k: statistics.median(r[k] for r in rows) for k in rows[0]}


def bench_one(kind: str, size: str, spec: dict, ds: WindowDataset, steps: int, warmup: int,
              device: torch.device) -> dict:
    torch.manual_seed(0)
    mcfg = model_config(kind, spec["overrides"])
    module = MotorModule(mcfg, {"max_steps": 1000}, dict(BODY)).to(device)
    module.train()
    opt = module.configure_optimizers()
    batch = spec["batch"]
    full, bare = [], []
    # a fixed ready batch for the bare step (same shapes as the full step's)
    b = {k: v.to(device) for k, v in default_collate([ds[i] for i in range(batch)]).items()}
    with torch.no_grad():
        x0, _ = canonical_batch(b, module.body, 1.0, torch.Generator().manual_seed(0))
    t = torch.randint(0, module.cfg.num_timesteps, (batch,), generator=torch.Generator().manual_seed(1)).to(device)
    x_t = module.schedule.add_noise(x0, torch.randn_like(x0), t)
    # interleave full and bare steps so background load hits both alike
    with torch.no_grad():
        betas = b["betas"] + torch.randn(b["betas"].shape, generator=torch.Generator().manual_seed(2))
        x0_hat = module.model(x_t, t, x0[:, 0])
    loss_fb = []
    for i in range(warmup + steps):
        f = full_step(module, opt, ds, i, batch, device)
        r = bare_step(module, x_t, t, x0, device)
        lf = loss_step(module, x0_hat, x0, betas, device)
        if i >= warmup:
            full.append(f)
            bare.append(r)
            loss_fb.append(lf)
    fm, bm = median(full), median(bare)
    step_s = sum(fm.values())
    bare_s = bm["forward"] + bm["backward"]
    # what the step adds to the network, each part timed on its own (robust to noise in the big phases)
    added = {"data": fm["data"], "canon": fm["canon"], "noise": fm["noise"],
             "losses_fwd_bwd": statistics.median(loss_fb), "optim": fm["optim"]}
    # the least-disturbed step of each kind (other jobs only ever add time)
    step_min, bare_min = min(sum(f.values()) for f in full), min(sum(r.values()) for r in bare)
    return {
        "kind": kind, "size": size, "batch": batch, "parameters": num_parameters(module.model),
        "model": {k: mcfg[k] for k in ("d_model", "depth", "heads", "ff", "dropout")},
        "steps_timed": steps, "warmup": warmup,
        "phases_s": fm, "step_s": step_s, "bare_s": bare_s, "bare_phases_s": bm,
        "samples_per_s": batch / step_s, "bare_samples_per_s": batch / bare_s,
        "ratio": step_s / bare_s, "step_min_s": step_min, "bare_min_s": bare_min, "ratio_min": step_min / bare_min,
        "added_s": added, "ratio_added": 1.0 + sum(added.values()) / bare_s,
        "overhead_s": {"data+canon+noise": fm["data"] + fm["canon"] + fm["noise"],
                       "losses+extra_backward": fm["losses"] + fm["backward"] - bm["backward"],
                       "forward_diff": fm["forward"] - bm["forward"], "optim": fm["optim"]},
    }


def table(results: list[dict]) -> str:
    head = ["model", "size", "B", "params", *PHASES, "step", "bare f+b", "samples/s", "ratio", "ratio (min)",
            "ratio (added)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        ph = r["phases_s"]
        cells = [r["kind"], r["size"], str(r["batch"]), f"{r['parameters'] / 1e6:.2f} M",
                 *(f"{1e3 * ph[p]:.1f}" for p in PHASES), f"{1e3 * r['step_s']:.1f}", f"{1e3 * r['bare_s']:.1f}",
                 f"{r['samples_per_s']:.0f}", f"{r['ratio']:.2f}", f"{r['ratio_min']:.2f}",
                 f"{r['ratio_added']:.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + ("\n(times in ms per step, medians over timed steps; ratio = step / bare forward+backward, "
                               "target <= 1.3; ratio (min) = fastest full step / fastest bare step; ratio (added) = 1 + (data + canon "
                               "+ noise + losses forward+backward timed alone + optim) / bare)")


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="paper,cpu")
    ap.add_argument("--kinds", default="incontext,adaln")
    ap.add_argument("--steps", type=int, default=0, help="timed steps per case (0: 3 at paper size, 15 at cpu)")
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--threads", type=int, default=0,
                    help="torch threads (default: 1 with --clock cpu, torch's default with --clock wall)")
    ap.add_argument("--clock", choices=sorted(CLOCKS), default="cpu",
                    help="cpu: process CPU time (default; stable on a loaded machine); wall: wall clock")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default=str(ROOT / "reports/benchmarks/train_step.json"))
    args = ap.parse_args(argv)
    Clock.kind = args.clock
    threads = args.threads or (1 if args.clock == "cpu" else 0)
    if threads:
        torch.set_num_threads(threads)
    device = torch.device(args.device)
    specs = size_configs()
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        store = write_fake_store(Path(tmp) / "store", sequences=8, frames=300)
        ds = WindowDataset(MotionStore(store / "train"), HORIZON, seed=0, length=10**9)
        results = []
        for size in args.sizes.split(","):
            steps = args.steps or (3 if size == "paper" else 15)
            for kind in args.kinds.split(","):
                t0 = time.perf_counter()
                r = bench_one(kind, size, specs[size], ds, steps, args.warmup, device)
                r["wall_s"] = time.perf_counter() - t0
                results.append(r)
                print(f"{kind}/{size}: step {1e3 * r['step_s']:.1f} ms, ratio {r['ratio']:.2f} (min {r['ratio_min']:.2f}, "
                      f"added {r['ratio_added']:.2f}) "
                      f"({r['wall_s']:.0f} s)", flush=True)
    report = {
        "benchmark": "train_step", "device": str(device), "torch": torch.__version__,
        "threads": torch.get_num_threads(), "clock": args.clock, "cpu_count": os.cpu_count(), "machine": platform.machine(),
        "loadavg_before": load_before, "loadavg_after": os.getloadavg(), "target_ratio": 1.3,
        "results": results,
    }
    print(table(results) + f" [{args.clock} clock]")
    print(f"load average before {load_before[0]:.2f}, after {report['loadavg_after'][0]:.2f} "
          f"({os.cpu_count()} cores, {torch.get_num_threads()} torch threads)")
    write_json(args.out, report)
    print(f"wrote {args.out}")
    return report


if __name__ == "__main__":
    main()
