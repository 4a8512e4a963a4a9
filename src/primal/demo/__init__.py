"""``primal demo``: a live rollout in the browser, steered in real time (docs/demo.md).

controls    the user's live settings (goals, impulses, K) and their events, snapshotted per segment
stream      producer (segments ahead of playback, through ``Rollout.segments``) and 30 fps player
recording   what was shown -> AMASS-layout npz + control events json
scene       the viser page: mannequin on a floor, GUI, follow camera, stats panel
session     all of them wired to a viser server (``DemoSession``)
extensions  where adaptor-driven controls (target click, action selector) plug in
cli         ``primal demo key=value ...`` (conf/demo.yaml)
headless    headless Chromium (selenium) for the page tests and the screenshot
"""
