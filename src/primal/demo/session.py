"""A running demo: controls, producer, player, recorder, the viser server and its page, wired up."""
from __future__ import annotations

import ipaddress
from collections.abc import Mapping, Sequence
from pathlib import Path

from primal.demo.controls import Controls, GoalWeights, Settings
from primal.demo.recording import Recorder
from primal.demo.scene import DemoPage
from primal.demo.stream import InitFn, Player, Producer, Stats
from primal.rollout.generator import Rollout


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def chain_conditioners(extensions: Sequence):
    """One rollout ``conditioner`` applying every extension's in turn (None without extensions)."""
    fns = [e.conditioner for e in extensions]
    if not fns:
        return None

    def conditioner(model, frame, index):
        for fn in fns:
            model = fn(model, frame, index)
        return model
    return conditioner


class DemoSession:
    """``start()`` serves the page and starts generating; ``stop()`` ends it (saving a recording
    that ``record_path`` asked for). ``record``: record from the first frame."""

    def __init__(self, rollout: Rollout, init_fn: InitFn, impulses: Mapping, settings: Settings | None = None,
                 weights: GoalWeights | None = None, host: str = "127.0.0.1", port: int = 8080,
                 ahead: int | str = "auto", auto_k: bool = False, min_k: int = 2, seed: int = 0,
                 follow: bool = True, record_path: str | Path | None = None, record: bool = False,
                 extensions: Sequence = (), meta: Mapping | None = None, replan: bool = True) -> None:
        import viser

        self.extensions = list(extensions)  # adaptor controls (primal.demo.extensions)
        self.controls = Controls(impulses, settings, weights, max_steps=int(rollout.sampler.num_train_timesteps))
        self.stats = Stats()
        self.producer = Producer(rollout, self.controls, init_fn, stats=self.stats, seed=seed, ahead=ahead,
                                 auto_k=auto_k, min_k=min_k, conditioner=chain_conditioners(extensions),
                                 replan=replan)
        self.player = Player(self.producer.buffer, self.controls, self.stats)
        self.recorder = Recorder(rollout.body)
        self.controls.listeners.append(self.recorder.event)
        self.player.on_frame.append(self.recorder.frame)
        self.host = host
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.meta = dict(meta or {})
        self.page = DemoPage(self.server, self.controls, self.producer, self.player, self.recorder,
                             record_path=record_path, follow=follow, extensions=extensions,
                             save_meta=lambda: dict(self.meta))
        if record:
            self.producer.on_reset.append(
                lambda epoch, betas: self.page.toggle_recording() if epoch == 0 and not self.recorder.active else None)

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.server.get_port()}"

    def start(self) -> "DemoSession":
        self.producer.start()
        self.player.start()
        return self

    def stop(self) -> Path | None:
        """Stop generating and serving; returns the saved recording when one was running."""
        self.player.stop()
        self.producer.stop()
        saved = self.page.toggle_recording() if self.recorder.active else None
        self.page.close()
        self.server.stop()
        return saved

