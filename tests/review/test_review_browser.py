"""End to end in a real headless Chromium (Debian's package, driven by Playwright).

An expert corrects a frame with the keyboard, drags the arrow on another, removes a third, marks a
fourth and undoes it, uses a (scripted) gamepad on a fifth; a reload shows every decision kept;
`demosift clean --lcc --treatment expert --corrections ...` then applies them to the dataset.
"""

from __future__ import annotations

import json
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from review_data import ReviewServer, make_scored

from demosift.clean.corrections import load_corrections
from demosift.review.session import default_corrections_path

CHROMIUM = Path("/usr/bin/chromium")
pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not CHROMIUM.exists(),
        reason="needs Debian's chromium at /usr/bin/chromium (apt-get install chromium)",
    ),
]

# The gamepad stands in for a joystick through the page's own Gamepad API code path: headless
# Chromium has no device, so navigator.getGamepads is replaced by a scripted pad.
FAKE_GAMEPAD = """
window.__pad = {axes: [0, 0, 0, 0],
  buttons: Array.from({length: 16}, () => ({pressed: false, value: 0}))};
navigator.getGamepads = () => [{index: 0, id: "scripted pad", connected: true, mapping: "standard",
  axes: window.__pad.axes, buttons: window.__pad.buttons, timestamp: performance.now()}];
window.__connectPad = () => {
  const ev = new Event("gamepadconnected");
  ev.gamepad = navigator.getGamepads()[0];
  window.dispatchEvent(ev);
};
"""


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(
            executable_path=str(CHROMIUM),
            args=["--no-sandbox", "--disable-gpu", "--disable-background-networking"],
        )
        yield b
        b.close()


def wait_js(page, expression: str, timeout: float = 10.0) -> None:
    """Poll a JavaScript expression until it is truthy.

    (Playwright's wait_for_function evaluates strings inside the page, which the page's strict
    Content-Security-Policy forbids; page.evaluate is not subject to it.)
    """
    deadline = time.monotonic() + timeout
    while not page.evaluate(expression):
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {expression}")
        time.sleep(0.02)


def open_page(browser, url: str):
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.on("console", lambda m: errors.append(m.text) if "Content Security" in m.text else None)
    page.add_init_script(FAKE_GAMEPAD)
    page.goto(url)
    wait_js(page, "window.__review && window.__review.ready", timeout=20)
    return page, errors


def wait_saved(page) -> None:
    wait_js(page, "window.__review.idle()")
    assert page.evaluate("window.__review.errors") == []


def move_to(page, row_before: int) -> int:
    wait_js(page, f"window.__review.currentRow() !== {row_before}")
    return page.evaluate("window.__review.currentRow()")


def stored(path: Path) -> dict:
    return {k: (c.decision, c.action) for k, c in load_corrections(path).items()}


def test_expert_session_end_to_end(browser, tmp_path):
    scored = make_scored(tmp_path)
    db = default_corrections_path(scored.scores)
    server = ReviewServer(str(scored.scores))
    try:
        page, errors = open_page(browser, server.url)
        with server.client("test") as api:
            order = api.get("/api/flagged?limit=2000").json()
            frames = {row: api.get(f"/api/frames/{row}").json() for row in order["row"][:6]}
        key = {row: (f["episode"], f["frame"]) for row, f in frames.items()}

        # 1. keyboard: two coarse steps right, one fine step up, from the demonstrated control
        row1 = page.evaluate("window.__review.currentRow()")
        assert row1 == order["row"][0]  # highest error first
        page.keyboard.press("ArrowRight")
        page.keyboard.press("ArrowRight")
        page.keyboard.press("Shift+ArrowUp")
        wait_saved(page)
        demo = np.asarray(frames[row1]["demonstrated"])
        expected1 = np.clip(demo + [0.2, 0.02], -1, 1)
        decision, action = stored(db)[key[row1]]
        assert decision == "correct"
        np.testing.assert_allclose(action, expected1, atol=2e-4)

        # 2. drag the corrected arrow to (0.55, 0.55) on the next frame
        page.keyboard.press("n")
        row2 = move_to(page, row1)
        assert row2 == order["row"][1]
        box = page.locator("#pad").bounding_box()
        to_px = lambda u: 0.5 + u / 2.2  # noqa: E731 (the pad's viewBox spans -1.1..1.1)
        page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        page.mouse.down()
        for t in np.linspace(0, 1, 6)[1:]:
            page.mouse.move(
                box["x"] + box["width"] * to_px(0.55 * t),
                box["y"] + box["height"] * to_px(-0.55 * t),
            )
        page.mouse.up()
        wait_saved(page)
        decision, action = stored(db)[key[row2]]
        assert decision == "correct"
        np.testing.assert_allclose(action, [0.55, 0.55], atol=0.02)

        # 3. remove the third (R moves on to the next unreviewed frame by itself)
        page.keyboard.press("n")
        row3 = move_to(page, row2)
        page.keyboard.press("r")
        row4 = move_to(page, row3)
        wait_saved(page)
        assert stored(db)[key[row3]] == ("remove", None)

        # 4. keep as is, then undo: the frame is back to not reviewed, both journalled
        assert row4 == order["row"][3]
        page.keyboard.press("k")
        row5 = move_to(page, row4)
        wait_saved(page)
        assert key[row4] in stored(db)
        page.keyboard.press("u")
        wait_js(page, f"window.__review.currentRow() === {row4}")
        wait_saved(page)
        assert key[row4] not in stored(db)

        # 5. gamepad: hold the stick up-right, press A
        page.keyboard.press("n")
        assert move_to(page, row4) == row5
        page.evaluate("window.__connectPad()")
        page.evaluate("window.__pad.axes[0] = 0.5; window.__pad.axes[1] = -0.5")
        wait_js(page, "document.querySelector('#arrow-fix:not(.hidden)') !== null")
        saves = page.evaluate("window.__review.saves")
        page.evaluate("window.__pad.buttons[0].pressed = true")
        wait_js(page, f"window.__review.saves > {saves} && window.__review.idle()")
        page.evaluate("window.__pad.buttons[0].pressed = false; window.__pad.axes[0] = 0")
        page.evaluate("window.__pad.axes[1] = 0")
        wait_saved(page)
        decision, action = stored(db)[key[row5]]
        assert decision == "correct"
        np.testing.assert_allclose(action, [0.5, 0.5], atol=1e-3)

        latencies = page.evaluate("window.__review.latencies")
        assert len(latencies) >= 5
        print(f"\nkey press -> saved correction: {[round(x, 1) for x in latencies]} ms")

        # reload: all decisions are there, shown in the list and on the frame
        page.reload()
        wait_js(page, "window.__review && window.__review.ready", timeout=20)
        for row, status in ((row1, "correct"), (row2, "correct"), (row3, "remove")):
            item = page.locator(f'.item[data-row="{row}"]')
            assert status in item.get_attribute("class")
        assert "correct" not in page.locator(f'.item[data-row="{row4}"]').get_attribute("class")
        page.locator(f'.item[data-row="{row1}"]').click()
        wait_js(page, f"window.__review.currentRow() === {row1}")
        assert page.locator("#frame-decision").inner_text() == "corrected"
        shown = [
            float(v)
            for v in page.locator("#val-fix input").evaluate_all("els => els.map(e => e.value)")
        ]
        np.testing.assert_allclose(shown, expected1, atol=1e-3)
        progress = page.locator("#progress-text").inner_text()
        assert progress == f"4 of {len(order['row'])} reviewed"  # keyboard, drag, remove, pad

        # jump to episode
        page.fill("#jump-episode", "7")
        page.keyboard.press("Enter")
        wait_js(page, "document.querySelector('#frame-title').textContent.startsWith('episode 7 ')")
        page.screenshot(path=str(tmp_path / "review.png"))
        assert (tmp_path / "review.png").stat().st_size > 10_000
        assert errors == []
        page.close()
    finally:
        server.proc.send_signal(signal.SIGINT)
        server.proc.wait(20)

    corrections = stored(db)
    assert len(corrections) == 4
    apply_with_demosift_clean(scored, db, corrections, tmp_path / "cleaned.npz")


def apply_with_demosift_clean(scored, db: Path, corrections: dict, out: Path) -> None:
    """`demosift clean DATA --lcc --treatment expert --corrections DB -o OUT`, then check OUT.

    ``--scores`` passes the scores file that was reviewed, so the frames the clean run treats
    are the frames the expert decided (and no policy is retrained).
    """
    from demosift.data.io import load

    probe = subprocess.run(
        [sys.executable, "-m", "demosift", "clean", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    if probe.returncode != 0 or "--corrections" not in probe.stdout:
        pytest.skip("`demosift clean --lcc --treatment expert --corrections` is not written yet")
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "demosift",
            "clean",
            str(scored.data),
            "--lcc",
            "--treatment",
            "expert",
            "--corrections",
            str(db),
            "--scores",  # the reviewed scores: the frames decided are the frames treated
            str(scored.scores),
            "--threshold",  # the scores' own rule (make_scored flags the top 5%)
            "q0.95",
            "-o",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    before = load(scored.data)
    after = load(out)
    removed = [
        before.flat_index(e, f).item() for (e, f), (d, _) in corrections.items() if d == "remove"
    ]
    keep_rows = np.setdiff1d(np.arange(before.n_frames), removed)
    assert after.n_frames == before.n_frames - len(removed)
    # the clean run treated the frames the expert reviewed
    flagged = scored.report.is_issue[keep_rows]
    np.testing.assert_array_equal(after.annotations["low_confidence"], flagged)
    np.testing.assert_array_equal(after.annotations["original_actions"], before.actions[keep_rows])
    new_row = {int(r): i for i, r in enumerate(keep_rows)}
    for (e, f), (decision, action) in corrections.items():
        if decision == "correct":
            np.testing.assert_allclose(
                after.actions[new_row[before.flat_index(e, f).item()]], action
            )
    assert json.dumps(after.provenance)  # a record of what changed and why


def test_two_tabs_correcting_at_once(browser, tmp_path):
    scored = make_scored(tmp_path)
    db = default_corrections_path(scored.scores)
    server = ReviewServer(str(scored.scores))
    try:
        a, errors_a = open_page(browser, server.url)
        b, errors_b = open_page(browser, server.url)
        row = a.evaluate("window.__review.currentRow()")
        assert b.evaluate("window.__review.currentRow()") == row  # both resume at the top
        with server.client("test") as api:
            frame = api.get(f"/api/frames/{row}").json()
        demo = np.asarray(frame["demonstrated"])
        a.keyboard.press("ArrowRight")
        wait_saved(a)
        b.keyboard.press("ArrowLeft")  # b has not seen a's write yet: it starts from u_H too
        wait_saved(b)
        key = (frame["episode"], frame["frame"])
        _, action = stored(db)[key]
        np.testing.assert_allclose(action, np.clip(demo - [0.1, 0], -1, 1), atol=2e-4)
        # tab a learns of b's later write from the journal and shows it
        wait_js(
            a,
            f"(window.__review.decisionOf({row}) || {{action: [9]}}).action[0] === {action[0]}",
        )
        conn = sqlite3.connect(db)
        clients = [c for (c,) in conn.execute("SELECT client FROM journal ORDER BY id")]
        conn.close()
        assert len(clients) == 2 and clients[0] != clients[1]  # both writes journalled
        assert errors_a == errors_b == []
    finally:
        server.stop()


def test_page_with_1500_flagged_frames(browser, tmp_path):
    scored = make_scored(
        tmp_path, n_episodes=300, length=100, image_size=None, flag_fraction=0.05, n_folds=5
    )
    server = ReviewServer(str(scored.scores))
    try:
        page, errors = open_page(browser, server.url)
        n = page.evaluate(
            "window.__review.ready && document.querySelector('#list-inner').style.height"
        )
        assert n == f"{1500 * 24}px"
        assert page.locator(".item").count() < 100  # the list draws only what is in view
        print(f"\npage ready after {page.evaluate('window.__review.readyMs'):.0f} ms")
        page.locator("#list-scroll").evaluate("el => el.scrollTop = el.scrollHeight")
        wait_js(
            page, "[...document.querySelectorAll('.item .rank')].some(e => e.textContent == 1500)"
        )
        last = page.locator(".item").last
        assert last.locator(".rank").inner_text() == "1500"
        last.click()
        wait_js(
            page, "document.querySelector('#frame-title').textContent.endsWith('#1500 of 1500')"
        )
        wait_js(page, "document.querySelector('#frame-img').naturalWidth > 0")
        size = page.evaluate("document.querySelector('#frame-img').naturalWidth")
        assert size == 256  # a state plot stands in for the image
        assert errors == []
        page.close()
    finally:
        server.stop()
