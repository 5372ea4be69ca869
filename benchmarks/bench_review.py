"""The review app at the paper's size: page load, key press to saved correction, server memory.

Run: ``python benchmarks/bench_review.py`` (add ``--quick`` for a small smoke run;
``--baseline OTHER/src`` measures another copy of demosift beside this one, dataset by dataset,
e.g. a checkout of the commit before a change). Needs Chromium (``$DEMOSIFT_CHROMIUM``, else
``chromium`` on the PATH; Playwright drives it).

Datasets: ``make_demos`` with 480 episodes of 62 frames (29,760 frames, Chuck et al.'s 8
operators x 60 demonstrations), scored with a cross-validated Ridge fit; the top 5% (1,488 frames,
the paper's "about 1,500") are flagged. Side by side in one run:

(a) 64 x 64 images in a lazily read HDF5 file, 1,488 flagged;
(b) the same, state only (NPZ, images replaced by state plots);
(c) as (a) with only the top 0.5% flagged (149), to show how load time grows with the list.

For each: `demosift review` started as its own process (seconds to the printed URL); the page's
load time in headless Chromium (navigation start to the first frame drawn and to the whole
flagged list loaded, median of 5 fresh tabs); the bytes of flagged-list JSON; key press to saved
correction (the page's own ``event.timeStamp`` to the answer of the POST, which returns after
SQLite's fsync; 40 presses, one at a time); the same POST timed from Python without a browser;
and the server's resident memory (psutil) after start, after the loads, and after showing 300
frames (images are read on demand, so memory should not grow with frames shown).

(d) Restart: with the page open, the server is killed (SIGKILL), 20 decisions are made (shown
as not saved, kept in the browser), the server is started again on the same port and database;
timed: the restart, and from the restarted server's URL to every kept decision confirmed saved.

Absolute times depend on the machine and its load (several processes share 2 cores while this
is written); compare the ratios measured in one run.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "review"))

from review_data import ReviewServer, make_scored  # noqa: E402

from demosift.review.session import default_corrections_path  # noqa: E402

CHROMIUM = os.environ.get("DEMOSIFT_CHROMIUM") or shutil.which("chromium")


def rss_mb(pid: int) -> float:
    return psutil.Process(pid).memory_info().rss / 2**20


def wait_js(page, expression: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not page.evaluate(expression):
        if time.monotonic() > deadline:
            raise TimeoutError(expression)
        time.sleep(0.005)


def measure(
    browser, scored, label: str, n_loads: int, n_keys: int, n_frames: int, src: str | None = None
) -> dict:
    t0 = time.perf_counter()
    server = ReviewServer(str(scored.scores), src=src)
    start_s = time.perf_counter() - t0
    out: dict = {"label": label, "start_s": start_s, "rss_start": rss_mb(server.proc.pid)}
    try:
        with server.client("bench") as api:
            n_flagged = api.get("/api/session").json()["n_flagged"]
            pages = [
                api.get(f"/api/flagged?offset={o}&limit=500") for o in range(0, n_flagged, 500)
            ]
            rows = [r for p in pages for r in p.json()["row"]]
            # what the page loads: the queue (segments and frames), or the flagged list before
            queue = api.get("/api/queue?limit=500")
            if queue.status_code == 200:
                total = queue.json()["total"]
                pages = [api.get(f"/api/queue?offset={o}&limit=500") for o in range(0, total, 500)]
            out["list_bytes"] = sum(len(p.content) for p in pages)
            # server-side write time, no browser: POST -> fsync'd -> answer
            times = []
            for i in range(40):
                episode, frame = divmod(rows[i % len(rows)], 62)
                body = {"episode": episode, "frame": frame, "decision": "correct"}
                body["action"] = [0.01 * (i % 50), 0.0]
                t = time.perf_counter()
                api.post("/api/corrections", json=body).raise_for_status()
                times.append((time.perf_counter() - t) * 1e3)
            out["post_ms"] = statistics.median(times)
        out["n_flagged"] = n_flagged
        ready, first = [], []
        for _ in range(n_loads):
            context = browser.new_context(viewport={"width": 1400, "height": 900})
            page = context.new_page()
            page.goto(server.url)
            wait_js(page, "window.__review && window.__review.ready")
            ready.append(page.evaluate("window.__review.readyMs"))
            first.append(page.evaluate("window.__review.firstFrameMs"))
            context.close()
        out["ready_ms"], out["first_ms"] = statistics.median(ready), statistics.median(first)
        out["rss_loaded"] = rss_mb(server.proc.pid)

        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.goto(f"{server.url}#row={rows[0]}")  # from the top of the list
        wait_js(page, "window.__review && window.__review.ready")
        page.evaluate("window.__review.latencies.length = 0")
        for i in range(n_keys):
            page.keyboard.press("ArrowRight" if i % 2 else "ArrowLeft")
            wait_js(page, f"window.__review.latencies.length > {i} && window.__review.idle()")
        lat = sorted(page.evaluate("window.__review.latencies"))
        out["key_ms"] = statistics.median(lat)
        out["key_p95_ms"] = lat[int(0.95 * (len(lat) - 1))]
        out["browsed"] = min(n_frames, n_flagged - 1)
        for _ in range(out["browsed"]):  # show frames one after another (image, path, strip)
            before = page.evaluate("window.__review.currentRow()")
            page.keyboard.press("n")
            wait_js(page, f"window.__review.currentRow() !== {before}")
            wait_js(page, "document.querySelector('#frame-img').complete")
        page.close()
        out["rss_browsed"] = rss_mb(server.proc.pid)
    finally:
        server.stop()
    return out


def measure_restart(browser, scored, n_decisions: int = 20) -> dict:
    """Kill the server under an open page, decide offline, restart: time to all saved."""
    server = ReviewServer(str(scored.scores))
    again = None
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.goto(server.url)
        wait_js(page, "window.__review && window.__review.ready")
        os.kill(server.proc.pid, signal.SIGKILL)
        server.proc.wait(10)
        for i in range(n_decisions):  # nudges on the frame shown: one write kept per press
            page.keyboard.press("ArrowRight" if i % 2 else "ArrowUp")
            if i % 4 == 3:
                page.keyboard.press("r")  # decide another frame (the next one, if cached)
                time.sleep(0.2)
        wait_js(page, "window.__review.unsavedRows().length > 0 && !window.__review.serverUp()")
        n_kept = page.evaluate("window.__review.unsavedRows().length")
        t = time.perf_counter()
        again = ReviewServer(str(scored.scores), port=server.port)
        restart_s = time.perf_counter() - t
        t = time.perf_counter()
        wait_js(page, "window.__review.unsavedRows().length === 0")
        saved_s = time.perf_counter() - t
        page.close()
        return {"kept": n_kept, "restart_s": restart_s, "saved_s": saved_s}
    finally:
        server.stop()
        if again is not None:
            again.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="120 episodes, fewer repeats")
    parser.add_argument(
        "--baseline", default=None, help="src folder of another demosift copy, measured beside"
    )
    args = parser.parse_args()
    if CHROMIUM is None:
        sys.exit("no chromium on the PATH; set DEMOSIFT_CHROMIUM")
    n_episodes = 120 if args.quick else 480
    loads, keys, frames = (2, 10, 30) if args.quick else (5, 40, 300)

    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        datasets = {}
        for label, image_size, fraction, name in (
            ("(a) images, 5% flagged", 64, 0.05, "demos.h5"),
            ("(b) state only, 5% flagged", None, 0.05, "demos.npz"),
            ("(c) images, 0.5% flagged", 64, 0.005, "demos.h5"),
        ):
            folder = tmp / label[1]
            folder.mkdir()
            t = time.perf_counter()
            datasets[label] = make_scored(
                folder,
                n_episodes=n_episodes,
                length=62,
                image_size=image_size,
                outlier_fraction=0.05,
                flag_fraction=fraction,
                n_folds=12,
                data_name=name,
            )
            print(f"built {label} in {time.perf_counter() - t:.1f} s", flush=True)
        results = []
        with sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=CHROMIUM,
                args=["--no-sandbox", "--disable-gpu", "--disable-background-networking"],
            )
            for label, scored in datasets.items():
                if args.baseline:  # the baseline first, then this copy, on the same files
                    fresh = default_corrections_path(scored.scores)
                    base = measure(
                        browser, scored, f"{label} [base]", loads, keys, frames, args.baseline
                    )
                    results.append(base)
                    print(f"measured {results[-1]}", flush=True)
                    fresh.unlink()
                    for extra in ("-wal", "-shm"):
                        Path(f"{fresh}{extra}").unlink(missing_ok=True)
                results.append(measure(browser, scored, label, loads, keys, frames))
                print(f"measured {results[-1]}", flush=True)
            restart = measure_restart(browser, datasets["(b) state only, 5% flagged"])
            print(f"measured {restart}", flush=True)
            browser.close()

    print()
    print(f"{n_episodes * 62} frames per dataset; medians; load = fresh tab, median of {loads}")
    head = (
        f"{'dataset':28} {'flagged':>7} {'start s':>8} {'list KB':>8} {'1st frame':>9} "
        f"{'ready ms':>9} {'key ms':>7} {'key p95':>8} {'POST ms':>8} "
        f"{'RSS start':>9} {'loaded':>7} {'browsed':>8}"
    )
    print(head)
    for r in results:
        print(
            f"{r['label']:28} {r['n_flagged']:>7} {r['start_s']:>8.2f} "
            f"{r['list_bytes'] / 1024:>8.1f} {r['first_ms']:>9.0f} {r['ready_ms']:>9.0f} "
            f"{r['key_ms']:>7.1f} {r['key_p95_ms']:>8.1f} {r['post_ms']:>8.1f} "
            f"{r['rss_start']:>9.0f} {r['rss_loaded']:>7.0f} {r['rss_browsed']:>8.0f}"
        )
    if args.baseline:
        for base, new in zip(results[::2], results[1::2]):
            ratio = {k: new[k] / base[k] for k in ("key_ms", "key_p95_ms", "post_ms", "ready_ms")}
            print(
                f"{new['label'][:3]} this copy / baseline: key->saved median "
                f"x{ratio['key_ms']:.2f}, p95 x{ratio['key_p95_ms']:.2f}, "
                f"bare POST x{ratio['post_ms']:.2f}, ready x{ratio['ready_ms']:.2f}"
            )
        results = results[1::2]
    print(
        f"(d) restart: 20 key presses made {restart['kept']} decisions kept in the page while the "
        "server was down; "
        f"server restart {restart['restart_s']:.2f} s, "
        f"then all saved {restart['saved_s']:.2f} s later"
    )
    a, c = results[0], results[2]
    print(
        f"\nready time, {a['n_flagged']} vs {c['n_flagged']} flagged: "
        f"x{a['ready_ms'] / c['ready_ms']:.2f}; "
        f"key->saved in the browser vs a bare POST: x{a['key_ms'] / a['post_ms']:.2f}"
    )
    shown = ", ".join(f"{r['label'][:3]} {r['browsed']}" for r in results)
    print(f"RSS in MiB; `browsed` = after showing frames one by one ({shown})")


if __name__ == "__main__":
    main()
