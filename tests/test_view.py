"""``chainfold view`` and ``run --html/--gif/--mp4`` without a browser: the view is the replay's
reconstruction, the link timelines keep their invariants, the markers are the log's and the
run's, bad inputs are one line and exit 2 before anything is written, GIF/MP4 files are
animations, foreign logs (written by python-can, converted by can-utils) show as foreign.
The page in a real browser: tests/test_view_browser.py."""
from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from bus.protocol import FLAG_RETRY, BootReason, Fn
from chainfold import cli
from chainfold.replay import Decoder, LogSource
from chainfold.view import build_view
from chainfold.view.page import pack, render, unpack
from chainfold.view.timeline import FAULTED, FOLDED, LATCHED, TURNING, WAITING
from host_planner.plan import Plan
from view_foreign import foreign_frames, write_foreign_log

FAULTS = "loss=0.05,dup=0.03,corrupt=0.02,node=40:reboot@30,node=90:stuck"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A clean and a faulted seeded run of the disc (145 links), with logs, reports, pages."""
    d = tmp_path_factory.mktemp("view")
    plan = d / "disc.json"
    assert cli.main(["plan", "disc", "-l", "3", "-o", str(plan)]) == 0
    out = {"dir": d, "plan": plan}
    for name, extra in (("clean", []), ("faulted", ["--faults", FAULTS])):
        log, rep, html = d / f"{name}.log", d / f"{name}.json", d / f"{name}.html"
        rc = cli.main(["run", "disc", "--plan", str(plan), "--seed", "3", "--log", str(log),
                       "--report", str(rep), "--html", str(html), "-q", *extra])
        assert rc == (0 if name == "clean" else 1)
        out[name] = {"log": log, "report": json.loads(rep.read_text()), "html": html}
    return out


def log_frames(path):
    """Every frame of a run's log once, where it started (a segmented network's log holds the
    gateways' copies too: chainfold.replay.network)."""
    from chainfold.replay.network import ForwardedCopies
    dec = Decoder()
    copy = ForwardedCopies().is_copy
    out = []
    for _, f in LogSource(str(path)):
        it = dec.classify(f)
        if not (it.kind == "msg" and copy(f)):
            out.append((f, it))
    return out


def test_the_view_is_the_replays_reconstruction(runs, tmp_path):
    log = runs["clean"]["log"]
    s = tmp_path / "s.json"
    assert cli.main(["replay", str(log), "--reconstruct", "--plan", str(runs["plan"]),
                     "-o", str(s)]) == 0
    structure = Plan.load(s)
    view = build_view(str(log), plan=Plan.load(runs["plan"]))
    head, arrays = unpack(pack(view))
    V = arrays["l_v"].reshape(-1, 2)
    assert np.array_equal(V, structure.vertices)  # bit for bit
    rep = runs["clean"]["report"]
    assert np.allclose(V, rep["vertices"], atol=1e-3 * structure.link_length)
    assert head["links"]["m"] == head["links"]["n_structure"] == rep["links"] == 145
    # a segmented network's log: the gateways' copies are in the log, not in the frame table
    assert head["log"]["frames"] + head["log"]["copies"] == rep["log_frames"] == \
        len(log.read_text().splitlines())
    assert head["log"]["interfaces"] == rep["network"]["segments"]
    # the page's frame times are the log's, in microseconds from the first frame
    t = np.cumsum(arrays["f_dt"].astype(np.int64)) / 1e6
    logged = np.array([f.timestamp for f, _ in log_frames(log)])
    assert np.abs(t - (logged - logged[0])).max() < 5e-7
    assert [head["classes"][c] for c in arrays["f_cls"]] == [
        it.name if it.kind == "msg" else "error" if it.kind == "error" else "foreign:" + it.reason
        for _, it in log_frames(log)]


def test_the_page_is_one_file_with_nothing_to_fetch(runs):
    html = runs["clean"]["html"].read_text()
    assert "Content-Security-Policy" in html and "default-src 'none'" in html
    markup = re.sub(r"<script[^>]*>.*?</script>", "", html, flags=re.S)
    assert not re.search(r"""\b(src|href)\s*=""", markup), "no external resources"
    assert not re.search(r"https?://|\bfetch\(|XMLHttpRequest|WebSocket|\bimport\(", html)
    assert html.count("<script") == 2  # the data blob and the page's own code, both inline
    # what is inlined is the package's files, not strings in Python
    from importlib import resources
    js = (resources.files("chainfold.view") / "assets" / "view.js").read_text()
    assert js.replace("</script", "<\\/script") in html


def test_link_timelines(runs):
    for name in ("clean", "faulted"):
        rep = runs[name]["report"]
        view = build_view(str(runs[name]["log"]), plan=Plan.load(runs["plan"]), report=rep)
        tl = view.timeline
        ts = np.linspace(0, view.duration, 400)
        S = np.array([tl.states_at(t) for t in ts])
        order = np.array([0, 1, 2, 2, 3])  # waiting < turning < folded|latched < faulted
        assert (np.diff(order[S], axis=0) >= 0).all(), "a link never goes back a state"
        end = tl.states_at(view.duration)
        n = tl.n_structure
        if name == "clean":
            assert set(end) <= {FOLDED, LATCHED}
            assert ((S == TURNING).sum(axis=1) <= 1).all(), "one link turns at a time"
            assert (tl.start[1:] >= tl.done[:-1] - 1e-9).all()
            assert [int(x) for x in np.flatnonzero(end == LATCHED) + 1] == \
                [x["node"] for x in view.recon.latches]
        else:
            culprit = rep["culprit"]
            assert list(np.flatnonzero(end == FAULTED) + 1) == [culprit]
            assert (end[:n] != WAITING).all()
        seg, _st = tl.segments_at(view.duration)
        assert np.allclose(seg[:n, 1], view.recon.vertices[1:n + 1])
        assert (tl.states_at(-1.0) == WAITING).all()


def test_markers_are_the_logs_and_the_runs(runs):
    rep = runs["faulted"]["report"]
    view = build_view(str(runs["faulted"]["log"]), plan=Plan.load(runs["plan"]), report=rep)
    fr = log_frames(runs["faulted"]["log"])
    m = view.marker_counts()
    names = [it.name for _, it in fr]
    assert m["estop"] == names.count("ESTOP") >= 1
    assert m["emcy"] == names.count("EMCY") == rep["faults"]["emcy"]
    assert m["error"] == sum(it.kind == "error" for _, it in fr) == rep["faults"]["error_frames"]
    assert m["reboot"] == sum(1 for _, it in fr if it.name == "BOOTUP" and
                              it.signals["Reason"] != BootReason.power_on) >= 1
    assert m["halt"] == 1 and "folded" not in m and view.outcome["reason"] == rep["reason"]
    # every retry marker is a FOLD_CMD with the retry flag or a frame repeated on the bus
    last = {}
    repeats = set()
    for i, (f, _it) in enumerate(fr):
        if last.get(f.arbitration_id) == f.data:
            repeats.add(i)
        last[f.arbitration_id] = f.data
    kinds = view.markers["kind"]
    for i in view.markers["frame"][kinds == 2]:  # MARKER_KINDS[2] == "retry"
        f, it = fr[i]
        assert (it.fn == Fn.FOLD_CMD and it.signals["Flags"] & FLAG_RETRY) or i in repeats
    assert m["retry"] >= rep["host"]["counters"].get("fold_cmd_retries", 0)
    # no run, no injected faults: they are not in a log
    assert "injected" not in m


def test_run_records_the_injected_faults_without_changing_the_run(runs, tmp_path):
    from chainfold.sim import simulate
    from chainfold.view.recorder import InjectedFaults
    plan = Plan.load(runs["plan"])
    rec = InjectedFaults()
    a, b = tmp_path / "a.log", tmp_path / "b.log"
    ra = simulate(plan, seed=3, faults=rec.layer(FAULTS, seed=3), log=str(a))
    rb = simulate(plan, seed=3, faults=FAULTS, log=str(b))
    assert a.read_text() == b.read_text() and ra["faults"] == rb["faults"]
    kinds = [k for _t, k in rec.events]
    assert {k: kinds.count(k) for k in set(kinds)} == ra["faults"]["injected_by_kind"]
    view = build_view(str(a), plan=plan, report=ra, injected=rec.in_log_clock)
    assert view.marker_counts()["injected"] == ra["faults"]["injected"]
    # a scheduled event lands at its time: node=40:reboot@30 (seconds since the bus started)
    # (the view's times run from the log's first frame, 0.1 ms after the bus started)
    t_reboot = [t for t, k in rec.in_log_clock(view.frame_times()) if k == "reboot"]
    assert len(t_reboot) == 1 and abs(t_reboot[0] - 30.0) < 0.05
    # run --html wrote the same counts into its page
    head, _ = unpack(_blob(runs["faulted"]["html"]))
    assert head["injected_kinds"] == sorted(ra["faults"]["injected_by_kind"])


def _blob(html_path) -> bytes:
    import base64
    text = html_path.read_text()
    m = re.search(r'id="chainfold-data">([A-Za-z0-9+/=]+)</script>', text)
    return base64.b64decode(m.group(1))


def _one_line_exit_2(capsys, argv, msg):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and msg in err, err
    assert err.startswith("chainfold ")


def test_bad_inputs_one_line_exit_2_nothing_written(runs, tmp_path, capsys, monkeypatch):
    log = str(runs["clean"]["log"])
    out = tmp_path / "v.html"
    js = tmp_path / "x.json"
    js.write_text('{"not": "a log"}\n' * 3)
    empty = tmp_path / "empty.log"
    empty.write_text("")
    other = tmp_path / "other.json"
    from chainfold.sim.plans import strip_plan
    strip_plan(3).save(other)
    notrep = tmp_path / "notrep.json"
    notrep.write_text('{"not": "a report"}')
    bad_rep = tmp_path / "rep.json"
    bad_rep.write_text(json.dumps(dict(runs["faulted"]["report"])))
    cases = [
        (["view", str(tmp_path / "nope.log"), "-o", str(out)], "no such file"),
        (["view", str(js), "-o", str(out)], "not a CAN log"),
        (["view", str(empty), "-o", str(out)], "no frames"),
        (["view", log, "--plan", str(other), "-o", str(out)], "the plan does not fit the log"),
        (["view", log, "--report", str(bad_rep), "-o", str(out)], "the report is of another log"),
        (["view", log, "--report", str(notrep), "-o", str(out)], "not a chainfold run report"),
        (["view", log, "--report", str(js), "-o", str(out)], "not JSON"),
        (["view", log, "--shape", "no-such-shape", "-o", str(out)], "no-such-shape"),
        (["view", log, "-o", str(tmp_path / "no" / "dir" / "v.html")], "no such directory"),
        (["view", log, "-o", str(tmp_path)], "is a directory"),
        (["view", log, "-o", log], "the same file as RUN.log"),
        (["view", log, "--gif", str(out), "-o", str(out)], "the same file as -o"),
        (["view", log, "--bitrate", "0"], "must be positive"),
    ]
    for argv, msg in cases:
        _one_line_exit_2(capsys, argv, msg)
        assert not out.exists(), argv
    from chainfold.view import outputs
    monkeypatch.setattr(outputs, "mp4_available", lambda: False)
    _one_line_exit_2(capsys, ["view", log, "--mp4", str(tmp_path / "v.mp4")], "needs ffmpeg")
    assert not (tmp_path / "v.mp4").exists()


def test_run_checks_its_view_outputs_before_the_run(runs, tmp_path, capsys, monkeypatch):
    log = tmp_path / "r.log"
    base = ["run", "--plan", str(runs["plan"]), "--log", str(log), "-q"]
    _one_line_exit_2(capsys, [*base, "--html", str(tmp_path / "no" / "v.html")],
                     "no such directory")
    from chainfold.view import outputs
    monkeypatch.setattr(outputs, "mp4_available", lambda: False)
    _one_line_exit_2(capsys, [*base, "--mp4", str(tmp_path / "v.mp4")], "needs ffmpeg")
    assert not log.exists(), "nothing ran"


@pytest.mark.slow
def test_gif_and_mp4_are_the_animation(runs, tmp_path):
    from PIL import Image

    from chainfold.view.animate import write_animation
    view = build_view(str(runs["faulted"]["log"]), plan=Plan.load(runs["plan"]),
                      report=runs["faulted"]["report"])
    gif = tmp_path / "f.gif"
    n = write_animation(view, str(gif), frames=12, fps=6, hold_s=0.5, size=3.2)
    assert n == 12 + 3
    im = Image.open(gif)
    assert im.format == "GIF" and im.size == (320, 360) and im.n_frames >= 12
    first = np.asarray(im.convert("RGB")).copy()
    im.seek(im.n_frames - 1)
    last = np.asarray(im.convert("RGB"))
    assert (first != last).any(axis=2).mean() > 0.01, "the fold moves"
    # the faulted link is drawn in the faulted colour at the end (#d6336c)
    assert ((np.abs(last.astype(int) - [0xD6, 0x33, 0x6C]).sum(axis=2)) < 40).sum() > 10
    from chainfold.view.outputs import mp4_available
    if not mp4_available():
        pytest.skip("ffmpeg not installed: the MP4 path is the one-line error above")
    mp4 = tmp_path / "f.mp4"
    write_animation(view, str(mp4), kind="mp4", frames=12, fps=6, hold_s=0.5, size=3.2)
    head = mp4.read_bytes()[:12]
    assert head[4:8] == b"ftyp"
    probe = shutil.which("ffprobe")
    if probe:
        r = subprocess.run([probe, "-v", "error", "-count_frames", "-select_streams", "v:0",
                            "-show_entries", "stream=nb_read_frames,width,height", "-of", "json",
                            str(mp4)], capture_output=True, text=True, timeout=60)
        st = json.loads(r.stdout)["streams"][0]
        assert int(st["nb_read_frames"]) == 15 and (st["width"], st["height"]) == (320, 360)


def test_foreign_log_shows_as_foreign(tmp_path, capsys):
    log = tmp_path / "foreign.log"
    msgs = foreign_frames()
    write_foreign_log(log, msgs)
    logs = [log]
    if shutil.which("log2asc"):  # and the same through can-utils, read back by python-can
        asc = tmp_path / "foreign.asc"
        subprocess.run(["log2asc", "-I", str(log), "-O", str(asc), "vcan0"], check=True,
                       timeout=30)
        logs.append(asc)
    for p in logs:
        out = p.with_suffix(p.suffix + ".html")
        assert cli.main(["view", str(p), "-o", str(out)]) == 0
        assert "no chainfold frame" in capsys.readouterr().err
        head, arrays = unpack(_blob(out))
        assert head["log"]["frames"] == len(msgs) and head["log"]["ours"] == 0
        assert all(head["classes"][c].startswith("foreign:") or head["classes"][c] == "error"
                   for c in arrays["f_cls"])
        assert head["outcome"]["outcome"] == "no fold" and head["links"]["m"] == 0


def test_a_shared_bus_folds_the_same(runs, tmp_path):
    """Our frames among a vehicle's (merged by time): the same fold, the rest foreign."""
    from bus.frame import Frame
    from bus.logs import format_candump
    ours = [f for f, _ in log_frames(runs["clean"]["log"])]
    other = [Frame(m.arbitration_id, bytes(m.data), is_extended=m.is_extended_id,
                   is_remote=m.is_remote_frame, is_fd=m.is_fd,
                   timestamp=m.timestamp - 1700000000.0 + i * 1.3, channel="can0")
             for i, m in enumerate(foreign_frames()) if not m.is_error_frame]
    merged = sorted(ours + other, key=lambda f: f.timestamp)
    log = tmp_path / "shared.log"
    log.write_text("".join(format_candump(f) + "\n" for f in merged))
    plan = Plan.load(runs["plan"])
    a = build_view(str(runs["clean"]["log"]), plan=plan)
    b = build_view(str(log), plan=plan)
    assert np.array_equal(a.timeline.vertices, b.timeline.vertices)
    assert b.scan.n == len(ours) + len(other) and b.scan.ours == len(ours)
    assert b.outcome["outcome"] == "folded"
    html = render(b)
    assert len(html) > 0


def test_a_segmented_run_records_every_segments_injected_faults(runs, tmp_path):
    """Every segment's copy of the fault layer is recorded too: the view's injected markers
    are the report's, and a scheduled event lands at its time in the network's log."""
    from bus.network import Layout
    from chainfold.sim import simulate
    from chainfold.view.recorder import InjectedFaults
    plan = Plan.load(runs["plan"])
    rec = InjectedFaults()
    log = tmp_path / "seg.log"
    r = simulate(plan, seed=3, faults=rec.layer(FAULTS, seed=3), log=str(log),
                 layout=Layout(plan.n_links, 32))
    assert r["network"]["segments"] == 5
    kinds = [k for _t, k in rec.events]
    assert {k: kinds.count(k) for k in set(kinds)} == r["faults"]["injected_by_kind"]
    view = build_view(str(log), plan=plan, report=r, injected=rec.in_log_clock)
    assert view.marker_counts()["injected"] == r["faults"]["injected"]
    t_reboot = [t for t, k in rec.in_log_clock(view.frame_times()) if k == "reboot"]
    assert len(t_reboot) == 1 and abs(t_reboot[0] - 30.0) < 0.05
