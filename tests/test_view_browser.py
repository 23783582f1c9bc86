"""The view in a real browser: Debian's headless Chromium driven by Playwright (no
``playwright install``; ``.ci/run`` installs the ``chromium`` package).

Each page is opened from disk, played to its end, and what it drew (``chainfoldView.state()``)
is compared with the run: the structure with ``chainfold replay --reconstruct`` and the
world's joints, the frame table with the log, the markers with the log and the report, the
link states at many times with the Python timeline; the console stays free of errors and the
page asks for nothing over the network. Screenshots stay in the test's tmp dir.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from bus.protocol import BootReason
from chainfold import cli
from chainfold.replay import Decoder, LogSource
from chainfold.view import build_view
from host_planner.plan import Plan
from view_foreign import foreign_frames, write_foreign_log

pytest.importorskip("playwright.sync_api", reason="playwright (the test extra) not installed")
from chainfold.view.browser import chromium, chromium_path, open_view

if chromium_path() is None:  # pragma: no cover - .ci/run installs it
    pytest.skip("no Chromium (apt-get install chromium)", allow_module_level=True)

# every test here drives Chromium (its module fixtures fold two runs and start the browser)
pytestmark = pytest.mark.slow
FAULTS = "loss=0.05,dup=0.03,corrupt=0.02,node=40:reboot@30,node=90:stuck"


def _once(log):
    """The log's frames, each once where it started (chainfold run is segmented: its log holds
    the gateways' copies on the other interfaces, which the page leaves out)."""
    from chainfold.replay.network import ForwardedCopies
    copy = ForwardedCopies().is_copy
    dec = Decoder()
    return [f for _, f in LogSource(str(log))
            if not (dec.classify(f).kind == "msg" and copy(f))]


def chainfold_run(*argv: str) -> int:
    """``chainfold run ...`` in a process of its own: Playwright's sync API keeps an event
    loop running in this thread, and a run needs its own."""
    r = subprocess.run([sys.executable, "-m", "chainfold.cli", "run", *argv],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode in (0, 1), r.stderr[-2000:]
    return r.returncode


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("browser")
    plan = d / "disc.json"
    assert cli.main(["plan", "disc", "-l", "3", "-o", str(plan)]) == 0
    out = {"dir": d, "plan": plan}
    for name, extra, rc in (("clean", [], 0), ("faulted", ["--faults", FAULTS], 1)):
        log, rep, html = d / f"{name}.log", d / f"{name}.json", d / f"{name}.html"
        assert chainfold_run("disc", "--plan", str(plan), "--seed", "3", "--log", str(log),
                             "--report", str(rep), "--html", str(html), "-q", *extra) == rc
        out[name] = {"log": log, "report": json.loads(rep.read_text()), "html": html}
    return out


def opened(browser, html):
    vp = open_view(browser, html)
    assert vp.errors == [] and vp.evaluate("chainfoldView.ready"), vp.errors
    return vp


def clean_after(vp, shot):
    vp.page.screenshot(path=str(shot), full_page=True)
    assert shot.stat().st_size > 20_000
    assert vp.errors == [], vp.errors
    assert vp.requests == [], f"the page asked the network for {vp.requests}"
    vp.page.close()


def test_seeded_run_plays_to_the_end_and_draws_the_runs_structure(browser, runs, tmp_path):
    run = runs["clean"]
    s = tmp_path / "s.json"
    assert cli.main(["replay", str(run["log"]), "--reconstruct", "--plan", str(runs["plan"]),
                     "-o", str(s)]) == 0
    structure = Plan.load(s)
    vp = opened(browser, run["html"])
    vp.evaluate("chainfoldView.seek(0)")
    st = vp.state()
    assert st["links"]["drawn"] == 0 and st["links"]["states"]["waiting"] == 145
    st = vp.play_to_end()
    assert st["time"] == st["duration"] and not st["playing"]
    n = st["links"]["n_structure"]
    assert n == run["report"]["links"] == 145 and st["links"]["drawn"] == 145
    drawn = np.array(st["structure"])
    assert np.array_equal(drawn, structure.vertices)  # what replay --reconstruct rebuilt
    assert np.allclose(drawn, run["report"]["vertices"], atol=1e-3 * structure.link_length)
    assert st["links"]["states"]["latched"] + st["links"]["states"]["folded"] == 145
    nlog = len(run["log"].read_text().splitlines())
    once = len(_once(run["log"]))  # a segmented network's log: the gateways' copies left out
    assert nlog == run["report"]["log_frames"] > once
    assert st["frames"]["log"] == st["frames"]["table"] == once
    assert st["frames"]["current"] == once - 1 and st["frames"]["rendered_rows"] > 5
    assert "folded" in st["outcome_text"] and run["report"]["reason"] in st["outcome_text"]
    # the page's link states are the Python timeline's, at any time
    view = build_view(str(run["log"]), plan=Plan.load(runs["plan"]), report=run["report"])
    for t in np.linspace(0, view.duration, 23).tolist():
        page = vp.evaluate(f"chainfoldView.linkStates({t!r})")
        assert page == view.timeline.states_at(t).tolist(), t
    t = float(view.timeline.start[80] + view.timeline.done[80]) / 2  # link 81 half way round
    vp.evaluate(f"chainfoldView.seek({t!r})")
    st = vp.state()
    assert st["links"]["turning"] == [81] and st["links"]["drawn"] == 81
    tip = np.array(st["structure"][81])
    assert np.allclose(tip, view.timeline.tip_at(80, t))
    clean_after(vp, tmp_path / "clean.png")


def test_faulted_run_shows_its_markers_and_outcome(browser, runs, tmp_path):
    run = runs["faulted"]
    rep = run["report"]
    dec = Decoder()
    items = [dec.classify(f) for f in _once(run["log"])]
    vp = opened(browser, run["html"])
    st = vp.play_to_end()
    m = st["markers"]
    assert m["injected"] == rep["faults"]["injected"] > 0
    marks = vp.evaluate("chainfoldView.markerList()")
    injected = [x["text"].rsplit(": ", 1)[1] for x in marks if x["kind"] == "injected"]
    assert {k: injected.count(k) for k in set(injected)} == rep["faults"]["injected_by_kind"]
    assert m["estop"] == sum(it.name == "ESTOP" for it in items) >= 1
    assert m["error"] == sum(it.kind == "error" for it in items) == rep["faults"]["error_frames"]
    assert m["emcy"] == rep["faults"]["emcy"] >= 1
    assert m["reboot"] == sum(it.name == "BOOTUP" and it.signals["Reason"] !=
                              BootReason.power_on for it in items)
    assert m["retry"] >= rep["host"]["counters"].get("fold_cmd_retries", 0)
    assert m["halt"] == 1 and "folded" not in m
    halt = next(x for x in marks if x["kind"] == "halt")
    assert rep["reason"] in halt["text"] and rep["reason"] in st["outcome_text"]
    assert "halted" in st["outcome_text"]
    assert st["links"]["faulted"] == [rep["culprit"]]
    n = st["links"]["n_structure"]
    assert np.allclose(np.array(st["structure"])[: n + 1], rep["vertices"][: n + 1], atol=3e-3)
    # the marker legend counts what the timeline drew; its rows are the page's markers
    legend = vp.page.inner_text("#marker-legend")
    for kind, count in m.items():
        assert f"{kind}\n{count}" in legend or f"{kind}\t{count}" in legend, legend
    clean_after(vp, tmp_path / "faulted.png")


def test_frame_table_decodes_as_replay_and_filters(browser, runs):
    run = runs["faulted"]
    dec = Decoder()
    recs = [dec.record(i, f, dec.classify(f)) for i, f in enumerate(_once(run["log"]))]
    vp = opened(browser, run["html"])
    page = vp.evaluate("Array.from({length: chainfoldView.state().frames.log}, "
                       "(_, i) => chainfoldView.decode(i))")
    assert len(page) == len(recs)
    for p, r in zip(page, recs, strict=True):
        assert p["kind"] == r["kind"]
        if r["kind"] == "msg":
            assert (p["msg"], p["node"], p["signals"]) == (r["msg"], r["node"], r["signals"]), r
    node = run["report"]["culprit"] - 50
    want = sum(1 for r in recs if r["kind"] == "msg" and r["msg"] != "PLAN_CHUNK" and
               r["node"] == node)
    assert vp.evaluate(f"chainfoldView.filter({node}, null)") == want > 0
    assert vp.state()["frames"]["table"] == want
    fd = sum(1 for r in recs if r.get("msg") == "FOLD_DONE")
    assert vp.evaluate("chainfoldView.filter(null, 'FOLD_DONE')") == fd
    assert vp.evaluate(f"chainfoldView.filter({node}, 'FOLD_DONE')") == \
        sum(1 for r in recs if r.get("msg") == "FOLD_DONE" and r["node"] == node)
    vp.page.fill("#f-node", "")
    vp.page.select_option("#f-msg", "")
    assert vp.state()["frames"]["table"] == len(recs)
    assert vp.errors == []
    vp.page.close()


def test_clicking_a_link_shows_its_node_turn_and_frames(browser, runs):
    run = runs["clean"]
    plan = Plan.load(runs["plan"])
    vp = opened(browser, run["html"])
    node = 57
    x, y = vp.evaluate(f"chainfoldView.linkScreen({node})")
    box = vp.page.locator("#fold").bounding_box()
    vp.page.mouse.click(box["x"] + x, box["y"] + y)
    assert vp.state()["selected"] == node
    info = vp.page.inner_text("#link-info")
    turn = int(plan.turns[node - 2])
    assert f"node\t{node}" in info or f"node {node}" in info, info
    assert f"{turn:+d} ({60 * turn}°)" in info or f"{turn} ({60 * turn}°)" in info, info
    vp.page.click("#show-node")
    assert vp.state()["frames"]["table"] == vp.evaluate(f"chainfoldView.filter({node}, null)")
    assert vp.errors == []
    vp.page.close()


def test_online_run_page(browser, tmp_path):
    html, rep = tmp_path / "online.html", tmp_path / "online.json"
    assert chainfold_run("disc", "-l", "3", "--online", "--seed", "1", "--html", str(html),
                         "--report", str(rep), "-q") == 0
    r = json.loads(rep.read_text())
    vp = opened(browser, html)
    st = vp.play_to_end()
    n = st["links"]["n_structure"]
    assert n == r["links"] and st["links"]["drawn"] == n
    assert np.allclose(np.array(st["structure"]), r["vertices"], atol=1e-3 * 3)
    assert st["frames"]["log"] == r["frames"]
    clean_after(vp, tmp_path / "online.png")


def test_foreign_logs_show_as_foreign_without_errors(browser, tmp_path):
    log = tmp_path / "foreign.log"
    msgs = foreign_frames()
    write_foreign_log(log, msgs)
    logs = [log]
    if shutil.which("log2asc"):
        asc = tmp_path / "foreign.asc"
        subprocess.run(["log2asc", "-I", str(log), "-O", str(asc), "vcan0"], check=True,
                       timeout=30)
        logs.append(asc)
    for p in logs:
        html = tmp_path / (p.name + ".html")
        assert cli.main(["view", str(p), "-o", str(html), "-q"]) == 0
        vp = opened(browser, html)
        st = vp.play_to_end()
        assert st["frames"]["log"] == len(msgs) and st["links"]["m"] == 0
        kinds = vp.evaluate("Array.from({length: chainfoldView.state().frames.log}, "
                            "(_, i) => chainfoldView.decode(i).kind)")
        assert set(kinds) == {"foreign", "error"}
        assert kinds.count("error") == sum(m.is_error_frame for m in msgs)
        rows = vp.page.inner_text("#f-rows")
        assert "(not ours)" in rows
        clean_after(vp, tmp_path / (p.name + ".png"))
