"""The glb export opened where people use it: three.js's GLTFLoader in a real headless Chromium loads it,
plays its clip and renders it; the skeleton, the clip and a foot's path match the source motion.

three.js comes from the npm registry (``setup.sh`` runs ``python -m primal.web_libs``).
``PRIMAL_GLB_SCREENSHOT=path.png`` keeps the rendered frame (``reports/export/glb_threejs.png`` is one).
"""
from __future__ import annotations

import functools
import http.server
import os
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from browser import chromium, needs_chromium
from fakes import smooth_motion
from primal.body.models import MannequinBody
from primal.data.readers import Motion
from primal.web_libs import MODULES

THREE = MODULES / "three"
pytestmark = [
    pytest.mark.slow,
    needs_chromium,
    pytest.mark.skipif(not (THREE / "build" / "three.module.js").is_file(),
                       reason="three.js is not in .cache/web: python -m primal.web_libs"),
]
FRAMES, FPS = 30, 30.0

PAGE = """<!doctype html><html><body style="margin:0; overflow:hidden">
<script type="importmap">{"imports": {"three": "/three/build/three.module.js", "three/addons/": "/three/examples/jsm/"}}</script>
<script type="module">
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
const renderer = new THREE.WebGLRenderer({antialias: true, preserveDrawingBuffer: true});
renderer.setSize(640, 480);
document.body.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xf0f0f0);
scene.add(new THREE.HemisphereLight(0xffffff, 0x555555, 3));
const camera = new THREE.PerspectiveCamera(35, 640 / 480, 0.05, 100);
new GLTFLoader().load('/motion.glb', (gltf) => {
  scene.add(gltf.scene);
  let skinned = null;
  gltf.scene.traverse((o) => { if (o.isSkinnedMesh) skinned = o; });
  const clip = gltf.animations[0];
  const mixer = new THREE.AnimationMixer(gltf.scene);
  const action = mixer.clipAction(clip);
  action.setLoop(THREE.LoopOnce, 1);
  action.clampWhenFinished = true;           // the last key at t = duration, not the loop's first
  action.play();
  const foot = gltf.scene.getObjectByName('L_Foot');
  const times = Array.from(clip.tracks[0].times);
  const feet = times.map((t) => {
    mixer.setTime(t);
    gltf.scene.updateMatrixWorld(true);
    return foot.getWorldPosition(new THREE.Vector3()).toArray();
  });
  mixer.setTime(clip.duration / 2);
  gltf.scene.updateMatrixWorld(true);
  const pelvis = gltf.scene.getObjectByName('Pelvis').getWorldPosition(new THREE.Vector3());
  camera.position.set(pelvis.x + 2.6, pelvis.y + 0.3, pelvis.z + 2.6);
  camera.lookAt(pelvis.x, pelvis.y - 0.15, pelvis.z);
  renderer.render(scene, camera);
  window.result = {bones: skinned ? skinned.skeleton.bones.length : 0, duration: clip.duration,
                   frames: times.length, feet: feet, name: clip.name};
}, undefined, (e) => { window.result = {error: String(e)}; });
</script></body></html>
"""


def _serve(folder: Path):
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(folder))
    handler.log_message = lambda *a, **k: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def test_threejs_loads_plays_and_renders_the_glb(tmp_path):
    from primal.io.gltf_export import write_glb

    transl, pose, betas = smooth_motion(FRAMES, 3)
    transl[:, 0] += np.linspace(0.0, 0.6, FRAMES, dtype=np.float32)      # the body travels: the foot must follow
    m = Motion(transl, pose[:, 0], pose[:, 1:], np.zeros_like(betas), fps=FPS, source="walk.npz")
    write_glb(tmp_path / "motion.glb", m)
    (tmp_path / "index.html").write_text(PAGE)
    (tmp_path / "three").symlink_to(THREE, target_is_directory=True)
    server, driver = _serve(tmp_path), chromium(width=640, height=560)
    try:
        driver.get(f"http://127.0.0.1:{server.server_address[1]}/index.html")
        end, result = time.monotonic() + 60, None
        while result is None and time.monotonic() < end:
            result = driver.execute_script("return window.result || null;")
            time.sleep(0.2)
        assert result is not None, "three.js never finished loading the glb"
        assert "error" not in result, result
        shot = tmp_path / "glb_threejs.png"
        driver.save_screenshot(str(shot))
    finally:
        driver.quit()
        server.shutdown()
    assert result["bones"] == 54                                           # the mannequin's skin: 22 body + hands, jaw, eyes
    assert result["frames"] == FRAMES and result["duration"] == pytest.approx((FRAMES - 1) / FPS, abs=1e-4)
    with torch.no_grad():
        body = MannequinBody()
        src = body.joints(torch.zeros(10), torch.from_numpy(m.transl), torch.from_numpy(m.root_orient),
                          torch.from_numpy(m.body_pose)).numpy()[:, 10]   # the left foot of the source motion
    feet = np.asarray(result["feet"])
    assert np.abs(feet - src).max() < 0.01                                 # within 1 cm every frame
    assert np.linalg.norm(feet[-1] - feet[0]) > 0.3                        # and it travelled with the body
    assert shot.stat().st_size > 10_000
    keep = os.environ.get("PRIMAL_GLB_SCREENSHOT")
    if keep:
        Path(keep).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, keep)
