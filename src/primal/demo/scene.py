"""The viser page: the mannequin on a floor (Y up), the controls, a follow camera and a stats panel."""
from __future__ import annotations

import math
import statistics
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from primal.demo.controls import Controls
from primal.demo.stream import Frame, Player, Producer, Stats

CAMERA_OFFSET = np.array([2.2, 1.1, 3.2])  # initial camera position relative to the pelvis (m)
FLOOR, FLOOR_STEP = 40.0, 2.0              # floor size and section size (m)
PAD = {"←": 90.0, "↑": 0.0, "→": -90.0, "↓": 180.0}  # camera-relative yaw of each pad button (deg)
HOTKEYS = {"W": "↑", "A": "←", "D": "→", "S": "↓"}


def camera_yaw(position, look_at) -> float:
    """World yaw (deg, 0 = +z, 90 = +x) of a camera's horizontal viewing direction."""
    f = np.asarray(look_at, float) - np.asarray(position, float)
    return math.degrees(math.atan2(f[0], f[2])) if abs(f[0]) + abs(f[2]) > 1e-9 else 0.0


def wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def mannequin_pose(frame: Frame, rest: dict) -> dict:
    """mannequin-x pose parameters of a played frame (SMPL-X: root = pelvis_rotation, transl)."""
    return {**rest, "pelvis_rotation": frame.pose[0], "body_pose": frame.pose[1:],
            "global_translation": frame.transl}


def stats_markdown(stats: Stats, controls: Controls, buffered: int, ahead: int, now: float,
                   runtime: str = "torch") -> str:
    """The stats panel: segment compute time (K, runtime), real-time factor, control latency, warnings."""
    c = list(stats.compute)[-5:]
    lat = sorted(controls.latencies()[-50:])
    k = stats.k[-1] if stats.k else controls.settings.num_steps
    lines = [f"**segment** {1e3 * statistics.median(c):.0f} ms (K={k}, {runtime})" if c else "**segment** -",
             f"**real time** x{stats.real_time_factor():.2f}" if c else "**real time** -",
             (f"**control latency** p50 {statistics.median(lat):.2f} s, "
              f"p95 {lat[min(len(lat) - 1, int(0.95 * len(lat)))]:.2f} s") if lat else "**control latency** -",
             f"buffer {buffered} frames (ahead {ahead})"]
    if stats.error:  # always one status line: the panel keeps its height (the buttons below stay put)
        lines.append(f"**error:** {stats.error} (press Reset)")
    elif stats.is_behind(now):
        lines.append("**behind real time:** lower K, or enable auto K")
    else:
        lines.append("keeping up with real time")
    return "  \n".join(lines)


class DemoPage:
    """Builds the GUI and scene on ``server`` and shows the player's frames."""

    def __init__(self, server, controls: Controls, producer: Producer, player: Player, recorder=None,
                 record_path: str | Path | None = None, follow: bool = True, extensions: Sequence = (),
                 save_meta: Callable[[], dict] | None = None) -> None:
        from mannequin import Mannequin, add_to_scene

        self.server, self.controls, self.producer, self.player = server, controls, producer, player
        self.recorder, self.record_path = recorder, Path(record_path) if record_path else None
        self.save_meta = save_meta or dict
        self._Mannequin, self._add_to_scene = Mannequin, add_to_scene
        self.body = None
        self._rest: dict = {}
        self.world_offset = np.zeros(3)  # scene = world + offset (extensions: map clicked points back)
        server.scene.set_up_direction("+y")
        # the follow camera moves the world instead of the camera: the user keeps orbiting freely
        self.world = server.scene.add_frame("/world", show_axes=False)
        self.floor = server.scene.add_grid("/world/floor", width=FLOOR, height=FLOOR, plane="xz", cell_size=0.5,
                                           section_size=FLOOR_STEP, plane_color=(235, 235, 235), plane_opacity=1.0,
                                           shadow_opacity=0.2)
        server.initial_camera.look_at = (0.0, 0.9, 0.0)
        server.initial_camera.position = CAMERA_OFFSET + (0.0, 0.9, 0.0)
        producer.on_reset.append(self._new_body)
        player.on_frame.append(self.show)
        self._build_gui(follow)
        for ext in extensions:
            ext.add_gui(server, controls, self)
        self._stop = threading.Event()
        self._status = threading.Thread(target=self._status_loop, name="primal-demo-status", daemon=True)
        self._status.start()

    # --- scene ---------------------------------------------------------------------------------
    def _new_body(self, epoch: int, betas) -> None:
        shape = np.zeros(10, np.float32)
        b = np.asarray(betas.detach().cpu(), np.float32).reshape(-1)[:10]
        shape[: b.size] = b
        if self.body is not None:
            self.body.remove()
        model = self._Mannequin("convex", shape=shape)
        self._rest = model.rest_pose()
        self.body = self._add_to_scene(self.server.scene, "/world/body", model)

    def show(self, frame: Frame) -> None:
        """Pose the mannequin; when following, shift the world so the pelvis stays above the scene origin."""
        if self.body is None:
            return
        px, pz = float(frame.joints[0, 0]), float(frame.joints[0, 2])
        self.world_offset = np.array([-px, 0.0, -pz]) if self.follow.value else np.zeros(3)
        with self.server.atomic():
            self.body.set_pose(mannequin_pose(frame, self._rest))
            self.world.position = self.world_offset
            # the floor moves in whole sections with the body, so it never ends under it
            self.floor.position = (round(px / FLOOR_STEP) * FLOOR_STEP, 0.0, round(pz / FLOOR_STEP) * FLOOR_STEP)

    # --- GUI -----------------------------------------------------------------------------------
    def _build_gui(self, follow: bool) -> None:
        gui, c, s = self.server.gui, self.controls, self.controls.settings
        self.panel = gui.add_markdown("starting...")
        with gui.add_folder("Steer"):
            steer = gui.add_checkbox("Steer (goals)", s.steer, hint="off: the model moves freely")
            speed = gui.add_slider("Speed (m/s)", 0.0, 3.0, 0.1, s.speed)
            direction = gui.add_slider("Direction (deg)", -180.0, 180.0, 5.0, s.direction,
                                       hint="world yaw: 0 = +z, 90 = +x")
            pad = gui.add_button_group("Go (camera-relative)", list(PAD))
            face = gui.add_checkbox("Face movement", s.face_movement)
            facing = gui.add_slider("Facing (deg)", -180.0, 180.0, 5.0, s.facing, disabled=s.face_movement)
        steer.on_update(lambda e: c.update(steer=steer.value))
        speed.on_update(lambda e: c.update(speed=speed.value))
        direction.on_update(lambda e: c.update(direction=direction.value))
        face.on_update(lambda e: (c.update(face_movement=face.value), setattr(facing, "disabled", face.value)))
        facing.on_update(lambda e: c.update(facing=facing.value))

        def go(symbol: str, client) -> None:
            cam = client.camera if client is not None else self.server.initial_camera
            yaw = wrap_deg(camera_yaw(cam.position, cam.look_at) + PAD[symbol])
            direction.value = round(yaw / 5.0) * 5.0  # fires direction's on_update
            if not steer.value:
                steer.value = True

        pad.on_click(lambda e: go(pad.value, e.client))
        with gui.add_folder("Impulses"):
            for i, name in enumerate(sorted(c.impulses)):
                b = gui.add_button(name.replace("_", " "), hint=f"impulse {name} (key {i + 1})" if i < 9 else None)
                b.on_click(lambda e, n=name: c.kick(n))
                if i < 9:
                    gui.add_command(f"Impulse: {name}", hotkey=str(i + 1)).on_trigger(lambda e, n=name: c.kick(n))
        with gui.add_folder("Generation"):
            k = gui.add_slider("K (denoising steps)", 1, min(50, c.max_steps), 1, s.num_steps)
            auto = gui.add_checkbox("Auto K", self.producer.auto_k, hint="lower K when behind real time")
            pause = gui.add_checkbox("Pause", False)
            reset = gui.add_button("Reset (new initial state)")
        k.on_update(lambda e: c.update(num_steps=int(k.value)) if int(k.value) != c.settings.num_steps else None)
        c.listeners.append(lambda ev: setattr(k, "value", ev.value["to"]) if ev.kind == "auto_k" else None)
        auto.on_update(lambda e: setattr(self.producer, "auto_k", auto.value))

        def set_pause(value: bool) -> None:
            self.player.paused = value
            c.note("pause", value)

        pause.on_update(lambda e: set_pause(pause.value))
        reset.on_click(lambda e: (c.note("reset"), self.producer.reset()))
        gui.add_command("Pause / play", hotkey="space").on_trigger(lambda e: setattr(pause, "value", not pause.value))
        gui.add_command("Reset", hotkey="R").on_trigger(lambda e: (c.note("reset"), self.producer.reset()))
        for key, symbol in HOTKEYS.items():
            gui.add_command(f"Go {symbol}", hotkey=key).on_trigger(lambda e, s_=symbol: go(s_, e.client))
        with gui.add_folder("View"):
            self.follow = gui.add_checkbox("Follow camera", follow)
        if self.recorder is not None:
            with gui.add_folder("Record"):
                self.record_button = gui.add_button("Start recording")
                self.record_status = gui.add_markdown(f"to {self.record_path}" if self.record_path else "")
            self.record_button.on_click(lambda e: self.toggle_recording())

    def toggle_recording(self) -> Path | None:
        """Start, or stop and save (to ``record_path``, else ``outputs/demo_<time>.npz``)."""
        rec = self.recorder
        if not rec.active:
            rec.start(self.producer.betas)
            self.controls.note("record", "start")
            self.record_button.label = "Stop and save"
            self.record_status.content = "recording..."
            return None
        rec.stop()
        path = self.record_path or Path("outputs") / time.strftime("demo_%Y%m%d_%H%M%S.npz")
        self.record_button.label = "Start recording"
        try:
            rec.save(path, self.save_meta())
        except (OSError, ValueError) as e:
            self.record_status.content = f"**not saved:** {e}"
            return None
        self.record_status.content = f"saved {len(rec)} frames to `{path}`"
        return path

    def _status_loop(self) -> None:
        while not self._stop.wait(0.5):
            self.panel.content = stats_markdown(self.player.stats, self.controls, len(self.producer.buffer),
                                                self.producer.ahead_frames(), time.perf_counter(),
                                                self.producer.rollout.runtime)

    def close(self) -> None:
        self._stop.set()
        self._status.join(timeout=2)
