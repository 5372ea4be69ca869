"""End to end in a real headless Chromium (Debian's package, driven by Playwright).

An expert corrects a frame with the keyboard, drags the arrow on another, removes a third, marks a
fourth and undoes it, uses a (scripted) gamepad on a fifth; a reload shows every decision kept;
`demosift clean --lcc --treatment expert --corrections ...` then applies them to the dataset.
Three tabs keep working while the server is killed (SIGKILL) and restarted on the same database;
a report with segments is reviewed segment by segment.

The browser is ``$DEMOSIFT_CHROMIUM`` when set (it must exist), else ``chromium`` on the PATH
(Debian's package installs /usr/bin/chromium); without one these tests are skipped and say so.
"""

from __future__ import annotations

import json
import os
import shutil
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


def find_chromium() -> str | None:
    """``$DEMOSIFT_CHROMIUM``, else ``chromium`` / ``chromium-browser`` on the PATH."""
    named = os.environ.get("DEMOSIFT_CHROMIUM")
    if named:
        if not Path(named).is_file():
            raise RuntimeError(f"DEMOSIFT_CHROMIUM={named} does not exist")
        return named
    return shutil.which("chromium") or shutil.which("chromium-browser")


CHROMIUM = find_chromium()
pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        CHROMIUM is None,
        reason="no chromium on the PATH and DEMOSIFT_CHROMIUM unset (apt-get install chromium)",
    ),
]
LAUNCH_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking"]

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
        b = p.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS)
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


def open_page(browser, url: str, context=None):
    """A tab on ``url``, ready; ``context`` puts it beside others (one localStorage)."""
    opener = browser if context is None else context
    page = opener.new_page(**({} if context else {"viewport": {"width": 1400, "height": 900}}))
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

        # a tab with a wrong token: its decision is never shown as saved, and it says why
        wrong, _ = open_page(browser, server.url.replace(server.token, "not-the-token"))
        shown = wrong.evaluate("window.__review.currentRow()")
        wrong.keyboard.press("ArrowDown")
        wait_js(wrong, f"window.__review.unsavedRows().includes({shown})")
        wait_js(
            wrong, "document.querySelector('#unsaved-list li .why').textContent.includes('token')"
        )
        assert wrong.locator("#frame-decision").inner_text() == "corrected · not saved yet"
        assert "ep " in wrong.locator("#unsaved-list li").first.inner_text()
        assert len(stored(db)) == 1  # nothing from the refused tab
        wrong.close()
    finally:
        server.stop()


def test_page_with_1500_flagged_frames(browser, tmp_path):
    scored = make_scored(
        tmp_path, n_episodes=300, length=100, image_size=None, flag_fraction=0.05, n_folds=5
    )
    server = ReviewServer(str(scored.scores))
    try:
        page, errors = open_page(browser, server.url)
        # the list is sized in the next animation frame after the last queue page arrives
        height = "document.querySelector('#list-inner').style.height"
        want = f"{1500 * 24}px"
        try:
            wait_js(page, f"{height} === '{want}'")
        except AssertionError:
            assert page.evaluate(height) == want  # show what it was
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


def wait_item(page, index: int, part: str, text: str) -> None:
    """Wait until the review list's item ``index`` shows ``text`` in its ``part`` (.st, .where).

    The list is drawn on the next animation frame, so a change shows a moment after the state.
    """
    item = f"document.querySelector('.item[data-item=\"{index}\"] {part}')"
    wait_js(page, f"{item} !== null && {item}.textContent === {json.dumps(text)}")


def wait_until(condition, timeout: float = 20.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def journal_of(db: Path) -> list[tuple]:
    conn = sqlite3.connect(db)
    try:
        return conn.execute(
            "SELECT episode, frame, decision, request FROM journal ORDER BY id"
        ).fetchall()
    finally:
        conn.close()


def test_tabs_keep_their_decisions_while_the_server_is_killed_and_restarted(browser, tmp_path):
    scored = make_scored(tmp_path)
    db = default_corrections_path(scored.scores)
    server = ReviewServer(str(scored.scores))
    restarted = None
    context = browser.new_context(viewport={"width": 1400, "height": 900})
    try:
        with server.client("test") as api:
            r = api.get("/api/flagged?limit=2000").json()["row"][:4]
            frames = {row: api.get(f"/api/frames/{row}").json() for row in r}
        key = {row: (f["episode"], f["frame"]) for row, f in frames.items()}
        a, errors_a = open_page(browser, server.url, context)
        b, errors_b = open_page(browser, f"{server.url}#row={r[2]}", context)
        c, errors_c = open_page(browser, f"{server.url}#row={r[3]}", context)
        assert [p.evaluate("window.__review.currentRow()") for p in (a, b, c)] == [r[0], r[2], r[3]]
        a.keyboard.press("ArrowRight")  # saved while the server is up
        wait_saved(a)
        wait_js(a, f"window.__review.cached({r[1]})")  # the next frame is at hand offline
        before = stored(db)
        assert list(before) == [key[r[0]]]

        os.kill(server.proc.pid, signal.SIGKILL)
        server.proc.wait(10)
        a.keyboard.press("r")  # remove r0 (replacing the saved correction), move on to r1
        wait_js(a, f"window.__review.currentRow() === {r[1]}")
        a.keyboard.press("k")  # keep r1
        b.keyboard.press("ArrowUp")  # correct r2
        c.keyboard.press("r")  # remove r3
        for page, rows in ((a, [r[0], r[1]]), (b, [r[2]]), (c, [r[3]])):
            want = json.dumps(sorted(rows), separators=(",", ":"))
            wait_js(page, f"JSON.stringify(window.__review.unsavedRows()) === '{want}'")
            wait_js(page, "!window.__review.serverUp()")
        # shown as decided but not saved, each lost frame named, the server's absence said
        assert b.locator("#frame-decision").inner_text() == "corrected · not saved yet"
        assert a.locator("#frame-decision").inner_text() == "kept as is · not saved yet"
        # each entry says why once the page's first retry has failed ("waiting" before it)
        wait_js(
            a,
            "[...document.querySelectorAll('#unsaved-list li')]"
            ".every(li => li.textContent.includes('server unreachable'))",
        )
        listed = a.locator("#unsaved-list li").all_inner_texts()
        assert len(listed) == 2
        for text, row in zip(listed, sorted([r[0], r[1]])):
            e, f = key[row]
            assert f"ep {e} · t {f}" in text and "server unreachable" in text, text
        assert "removed" in " ".join(listed) and "kept as is" in " ".join(listed)
        item = f"document.querySelector('.item[data-row=\"{r[1]}\"]')"
        wait_js(a, f"{item} && {item}.classList.contains('unsaved')")  # the list is drawn per frame
        banner = a.locator("#banner")
        assert banner.is_visible() and "not answering" in banner.inner_text()
        assert "2 decisions not saved yet" in banner.inner_text()
        a.screenshot(path=str(tmp_path / "offline.png"))
        assert stored(db) == before  # nothing reached the database, nothing shown as saved
        c.on("dialog", lambda d: d.accept())
        c.close(run_before_unload=True)  # its decision stays in this browser for the others
        kept = """Object.keys(localStorage).filter((k) => k.startsWith('demosift-review:'))
            .map((k) => JSON.parse(localStorage.getItem(k))).filter((d) => d.closed).length"""
        wait_js(a, f"({kept}) === 1")  # the closed tab left its record, marked closed

        t_restart = time.monotonic()
        restarted = ReviewServer(str(scored.scores), port=server.port)
        t_up = time.monotonic()
        assert restarted.token == server.token  # the token is kept with the corrections
        for page in (a, b):
            wait_js(page, "window.__review.unsavedRows().length === 0", timeout=30)
        t_saved = time.monotonic()
        # Another tab adopts the closed tab's record on its next retry (backoff up to 8 s x 1.2),
        # which a loaded machine's browser may run late: wait past two retries.
        wait_until(lambda: len(stored(db)) == 4, timeout=45, what="the closed tab's decision")
        print(
            f"\nrestart {t_up - t_restart:.1f} s, open tabs' decisions saved {t_saved - t_up:.1f} s"
            f" later, the closed tab's {time.monotonic() - t_up:.1f} s later"
        )
        demo2 = np.asarray(frames[r[2]]["demonstrated"])
        after = stored(db)
        assert after[key[r[0]]] == ("remove", None)
        assert after[key[r[1]]] == ("keep", None)
        assert after[key[r[3]]] == ("remove", None)
        assert after[key[r[2]]][0] == "correct"
        np.testing.assert_allclose(after[key[r[2]]][1], np.clip(demo2 + [0, 0.1], -1, 1), atol=2e-4)
        journal = journal_of(db)
        assert len(journal) == 5  # one write each, none lost, none twice
        requests = [req for *_, req in journal]
        assert None not in requests and len(set(requests)) == 5
        assert any("The server is back" in n for n in a.evaluate("window.__review.notes"))
        assert a.locator("#frame-decision").inner_text() == "kept as is"
        assert a.locator("#unsaved-panel").is_hidden()
        a.screenshot(path=str(tmp_path / "back.png"))
        wait_js(a, "document.querySelector('#progress-text').textContent.startsWith('4 of')")
        assert errors_a == errors_b == errors_c == []
    finally:
        context.close()
        server.stop()
        if restarted is not None:
            restarted.stop()


def test_segments_are_reviewed_in_the_browser(browser, tmp_path):
    scored = make_scored(tmp_path, segment_reach=2)
    segments = scored.segments
    db = default_corrections_path(scored.scores)
    server = ReviewServer(str(scored.scores))
    preds = scored.report.arrays["heldout_predictions"]
    try:
        page, errors = open_page(browser, server.url)
        n_frames = int((segments["stop"] - segments["start"]).sum())
        progress = page.locator("#progress-text")
        assert (
            progress.inner_text()
            == f"0 of {n_frames} frames · 0 of {len(segments)} segments reviewed"
        )
        spans = [(int(e), int(a - 40 * e), int(b - 40 * e)) for e, a, b, _ in segments]
        first = page.locator(".item").first
        e0, a0, b0 = spans[0]
        wait_item(page, 0, ".where", f"ep {e0} · t {a0}–{b0 - 1}")
        wait_item(page, 0, ".st", f"0/{b0 - a0}")
        assert first.locator(".score").inner_text() == f"{segments['score'][0]:.3f}"
        assert page.evaluate("window.__review.currentRow()") == segments["start"][0]
        assert page.locator("#strip .thumb.in-item").count() == b0 - a0
        assert page.locator("#segment-buttons").is_visible()
        page.screenshot(path=str(tmp_path / "segment.png"))

        # P: every frame of the segment gets its own held-out policy control
        page.keyboard.press("p")
        wait_saved(page)
        got = stored(db)
        for t in range(a0, b0):
            decision, action = got[(e0, t)]
            assert decision == "correct"
            np.testing.assert_allclose(action, np.clip(preds[40 * e0 + t], -1, 1), atol=2e-4)
        wait_js(
            page, f"document.querySelector('#progress-text').textContent.startsWith('{b0 - a0} of')"
        )
        assert progress.inner_text() == (
            f"{b0 - a0} of {n_frames} frames · 1 of {len(segments)} segments reviewed"
        )

        # the next segment: one frame removed alone, undone, then the whole segment removed
        e1, a1, b1 = spans[1]
        page.keyboard.press("Enter")
        wait_js(page, f"window.__review.currentRow() === {segments['start'][1]}")
        page.keyboard.press(".")
        wait_js(page, f"window.__review.currentRow() === {segments['start'][1] + 1}")
        page.keyboard.press("Shift+R")  # this frame only; the page goes to the segment's first
        wait_js(page, f"window.__review.currentRow() === {segments['start'][1]}")
        wait_saved(page)
        assert [k for k in stored(db) if k[0] == e1 and a1 <= k[1] < b1] == [(e1, a1 + 1)]
        wait_item(page, 1, ".st", f"1/{b1 - a1}")
        page.keyboard.press("u")
        wait_saved(page)
        assert (e1, a1 + 1) not in stored(db)
        page.keyboard.press("r")  # the whole segment
        wait_js(page, f"window.__review.currentRow() === {segments['start'][2]}")
        wait_saved(page)
        got = stored(db)
        assert all(got[(e1, t)] == ("remove", None) for t in range(a1, b1))
        assert len(got) == (b0 - a0) + (b1 - a1)  # per frame, nothing else
        wait_js(page, "document.querySelector('#progress-text').textContent.includes('2 of')")
        wait_item(page, 1, ".st", f"{b1 - a1}/{b1 - a1}")
        assert errors == []
        page.close()
    finally:
        server.stop()


def test_whole_episodes_flagged_by_coherence_come_first_in_the_browser(browser, tmp_path):
    from test_review_episodes import LENGTH, wrong_goal_demos

    from demosift.cli import main

    data = wrong_goal_demos().save(tmp_path / "demos.npz")
    scores, coherence = tmp_path / "scores.h5", tmp_path / "coherence.h5"
    for args in (
        ["score", data, "-o", scores, "--folds", "3", "--iterations", "40"],
        ["score", data, "-o", coherence, "--method", "coherence"],
    ):
        with pytest.raises(SystemExit) as exc:
            main([str(a) for a in args])
        assert exc.value.code == 0
    from demosift.clean.base import IssueReport

    p = IssueReport.load(coherence).arrays["null_p_value"]
    first, second = np.argsort(p)[:2]  # the two planted episodes, most improbable first
    server = ReviewServer(str(scores), "--episode-scores", str(coherence))
    db = default_corrections_path(scores)
    try:
        page, errors = open_page(browser, server.url)
        wait_item(page, 0, ".where", f"ep {first} · whole")
        wait_item(page, 1, ".where", f"ep {second} · whole")
        assert page.evaluate("window.__review.currentRow()") == first * LENGTH
        title = page.locator("#segment-title").inner_text()
        assert f"whole episode {first}, flagged by the coherence report" in title
        assert page.locator("#strip .thumb.in-item").count() == LENGTH
        page.keyboard.press("r")  # the whole episode removed, frame by frame
        wait_js(page, f"window.__review.currentRow() === {second * LENGTH}")
        wait_saved(page)
        got = stored(db)
        assert sorted(got) == [(int(first), t) for t in range(LENGTH)]
        assert set(got.values()) == {("remove", None)}
        assert errors == []
        page.close()
    finally:
        server.stop()
