"""The corpus of hostile command lines: every class of bad input docs/errors.md lists.

``CASES`` maps a case id (the name docs/errors.md gives it) to ``(argv, exit code, needle)``:
the command line, the exit status it must give and a piece of its one-line refusal.  Paths in
argv are names of :data:`FILES` (written by :func:`write_files`) or ``{tmp}``-relative.  The
tests (tests/test_cli_hostile.py) run every case through ``chainfold.cli.main`` and a sample
in fresh interpreters.
"""
from __future__ import annotations

import json
import math

S3 = math.sqrt(3) / 2
TRI = [[0, 0], [1, 0], [0.5, S3], [0, 0]]
BUS = ["-i", "virtual", "-c", "hostile-corpus"]  # a real interface (the checks refuse first)


def _strip_plan():
    from chainfold.sim.plans import strip_plan

    return strip_plan(2).to_json()  # 9 links


def _bad_turns():
    d = _strip_plan()
    t = list(d["turns"])
    t[3] = -t[3] or 1
    return dict(d, turns=t)


def _off_lattice():
    a = math.radians(70)  # link 2 of length 1 at 70 degrees: off the lattice of link 1
    return {"link_length": 1, "vertices": [[0, 0], [1, 0], [1 + math.cos(a), math.sin(a)]]}


def _poly(ring, holes=()):
    return json.dumps({"type": "Polygon", "coordinates": [ring, *holes]})


SQ = [[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]]

FILES: dict[str, object] = {
    # plans
    "strip.json": _strip_plan,
    "fold-back.json": {"link_length": 1, "vertices": [[0, 0], [1, 0], [0, 0], [1, 0]]},
    "collinear.json": {"link_length": 1, "vertices": [[i, 0] for i in range(20)]},
    "bad-turns.json": _bad_turns,
    "off-lattice.json": _off_lattice,
    "length.json": {"link_length": 1, "vertices": [[0, 0], [1, 0], [2.5, 0]]},
    "zero-link.json": {"link_length": 1, "vertices": [[0, 0], [1, 0], [1, 0]]},
    "huge-plan.json": {"link_length": 1e308,
                       "vertices": [[0, 0], [1e308, 0], [0.5e308, 0.8e308], [0, 0]]},
    "deep-plan.json": '{"link_length": 1, "vertices": ' + "[" * 100_000 + "]" * 100_000 + "}",
    "empty.json": "",
    "not-object.json": "[1, 2]",
    "turns-range.json": {"link_length": 1, "vertices": TRI, "turns": [5, 5]},
    "turns-type.json": {"link_length": 1, "vertices": TRI, "turns": ["a", "b"]},
    "r-type.json": {"link_length": 1, "vertices": TRI, "r": "x"},
    "turns-fraction.json": {"link_length": 1, "vertices": TRI, "turns": [2, 1.5]},
    "turns-bool.json": {"link_length": 1, "vertices": TRI, "turns": [True, True]},
    "turns-nested.json": {"link_length": 1, "vertices": TRI, "turns": [[2], [2]]},
    "lattice-fraction.json": {"link_length": 1, "vertices": TRI,
                              "lattice_vertices": [[0, 0], [2, 0], [1, 1.5], [0, 0]]},
    "lattice-flat.json": {"link_length": 1, "vertices": TRI,
                          "lattice_vertices": [0, 0, 2, 0, 1, 1, 0, 0]},
    # shapes
    "3d.geojson": _poly([[x, y, 1.0] for x, y in SQ]),
    "1e308.geojson": _poly([[0, 0], [1e308, 0], [1e308, 1e308], [0, 1e308], [0, 0]]),
    "nan.geojson": _poly([[0, 0], [float("nan"), 0], [10, 10], [0, 10], [0, 0]]),
    "nan-hole.geojson": _poly(SQ, [[[2, 2], [2, float("nan")], [4, 4], [4, 2], [2, 2]]]),
    "deep.geojson": "[" * 100_000 + "]" * 100_000,
    "deep-feature.geojson": '{"type": "Feature", "geometry": ' * 5000 + "null" + "}" * 5000,
    "sliver.wkt": "POLYGON ((0 0, 10 0, 10 1e-10, 0 0))",
    "far.wkt": "POLYGON ((1e13 1e13, 10000000000010 1e13, 10000000000010 10000000000010, "
               "1e13 10000000000010, 1e13 1e13))",  # 10 x 10 at 10^13 from the origin
    # logs
    "ok.log": "(1.000000) can0 03000001#00\n",
    "nan.log": "(nan) can0 03000001#00\n(1.000000) can0 03000001#00\n",
    "inf.log": "(1e400) can0 03000001#00\n(1.000000) can0 03000001#00\n",
    "a-file": "not a directory\n",
    "binary.json": b"\x80\xb1\xff{",
    # key files
    "short.key": "00112233\n",          # 4 bytes of hex
    "long.key": "k" * 65,                # 65 raw bytes
    "empty.key": "",
    "huge.key": "0" * 2000,
}


def write_files(d) -> None:
    for name, content in FILES.items():
        c = content() if callable(content) else content
        if isinstance(c, bytes):
            (d / name).write_bytes(c)
        else:
            (d / name).write_text(c if isinstance(c, str) else json.dumps(c))


def _faults(spec: str, code: int, needle: str):
    return (["run", "--plan", "strip.json", "-q", "--faults", spec], code, needle)


# id -> (argv, exit code, needle of the one-line message)
CASES: dict[str, tuple[list[str], int, str]] = {
    # -- plans given to run / host / fleet: the verifier's structural checks first
    "plan-fold-back": (["run", "--plan", "fold-back.json"], 2,
                       "link 2 lays the lattice edge p1-p2 a second time"),
    "plan-collinear": (["run", "--plan", "collinear.json"], 2,
                       "after link 3 more than one vertex is nonrigid"),
    "plan-turns": (["run", "--plan", "bad-turns.json"], 2, "link 5: the plan's turn at p4 is"),
    "plan-off-lattice": (["run", "--plan", "off-lattice.json"], 2,
                         "link 2 leaves the triangle lattice of link 1"),
    "plan-length": (["run", "--plan", "length.json"], 2, "link 2 has length 1.5, not l = 1"),
    "plan-zero-link": (["run", "--plan", "zero-link.json"], 2, "link 2 has length 0"),
    "plan-huge": (["run", "--plan", "huge-plan.json"], 2, "coordinates up to 1e+308"),
    "plan-deep": (["run", "--plan", "deep-plan.json"], 2, "nested too deeply"),
    "plan-empty": (["run", "--plan", "empty.json"], 2, "bad JSON"),
    "plan-not-object": (["run", "--plan", "not-object.json"], 2, "not a JSON object"),
    "plan-turns-range": (["run", "--plan", "turns-range.json"], 2, "must lie in -2..2"),
    "plan-turns-type": (["run", "--plan", "turns-type.json"], 2, "malformed field"),
    "plan-field-type": (["run", "--plan", "r-type.json"], 2, "plan r-type.json: malformed field"),
    "plan-turns-fraction": (["run", "--plan", "turns-fraction.json"], 2,
                            "'turns' must be whole numbers: turns[1] is 1.5"),
    "plan-turns-bool": (["host", "--plan", "turns-bool.json", *BUS], 2,
                        "'turns' must be whole numbers, not true/false"),
    "plan-turns-nested": (["fleet", "--plan", "turns-nested.json", *BUS], 2,
                          "'turns' must be a list of whole numbers"),
    "plan-lattice-fraction": (["run", "--plan", "lattice-fraction.json"], 2,
                              "lattice_vertices[2][1] is 1.5"),
    "plan-lattice-flat": (["run", "--plan", "lattice-flat.json"], 2,
                          "'lattice_vertices' must be a list of 2-number lists"),
    "plan-missing": (["run", "--plan", "no-such.json"], 2, "no such file"),
    "plan-directory": (["run", "--plan", "."], 2, "cannot read plan"),
    "host-plan-collinear": (["host", "--plan", "collinear.json", *BUS], 2,
                            "after link 3 more than one vertex is nonrigid"),
    "fleet-plan-fold-back": (["fleet", "--plan", "fold-back.json", *BUS], 2,
                             "link 2 lays the lattice edge"),
    "verify-deep": (["verify", "deep-plan.json"], 2, "nested too deeply"),
    # -- size guards, before allocating
    "run-l-1e-9": (["run", "disc", "-l", "1e-9"], 2, "of the shape's size"),
    "run-l-0.01": (["run", "disc", "-l", "0.01"], 2,
                   "l = 0.01: about 1.16e+07 links, about 290 GB to simulate"),
    "run-online-l-0.05": (["run", "disc", "-l", "0.05", "--online"], 2, "GB to simulate"),
    "run-links-huge": (["run", "--plan", "strip.json", "--links", "300000"], 2,
                       "--links 300000: 300000 links, about 7.5 GB to simulate"),
    "host-l-0.001": (["host", "disc", "-l", "0.001", *BUS], 2, "GB to plan"),
    "fleet-links-huge": (["fleet", "--links", "1000000", *BUS], 2,
                         "1000000 links, about 25 GB to simulate"),
    "replay-links-huge": (["replay", "ok.log", "--reinject", "--links", "300000"], 2,
                          "about 7.5 GB to simulate"),
    "plan-l-1e-300": (["plan", "disc", "-l", "1e-300"], 2, "give a larger -l/--link-length"),
    "run-l-nan": (["run", "disc", "-l", "nan"], 2, "link length must be a positive number"),
    "run-l-negative": (["run", "disc", "-l", "-1"], 2, "link length must be a positive number"),
    # -- output paths, checked before the work starts
    "log-no-dir": (["run", "--log", "no-such-dir/x.log"], 2, "no such directory"),
    "report-no-dir": (["run", "--report", "no-such-dir/x.json"], 2, "no such directory"),
    "png-no-dir": (["run", "--png", "no-such-dir/x.png"], 2, "no such directory"),
    "report-is-dir": (["run", "--report", "."], 2, "is a directory"),
    "log-under-file": (["run", "--log", "a-file/x.log"], 2, "is not a directory"),
    "log-extension": (["run", "--log", "x.foo"], 2, "unknown log format '.foo'"),
    "png-extension": (["run", "--png", "x.foo"], 2, "unknown picture format '.foo'"),
    "host-log-extension": (["host", "--log", "x.foo", *BUS], 2, "unknown log format"),
    "fleet-report-no-dir": (["fleet", "--report", "no-such-dir/r.json", *BUS], 2,
                            "no such directory"),
    "replay-output-no-dir": (["replay", "ok.log", "--reconstruct", "-o", "no-such-dir/s.json"],
                             2, "no such directory"),
    "plan-angle-huge": (["plan", "disc", "--angle", "1e308"], 2,
                        "--angle 1e+308: must be a number of degrees in -360..360"),
    "plan-angle-nan": (["plan", "disc", "--angle", "nan"], 2, "--angle nan: must be"),
    "plan-output-no-dir": (["plan", "disc", "-o", "no-such-dir/p.json"], 2, "no such directory"),
    "plan-svg-extension": (["plan", "disc", "--svg", "p.foo"], 2, "unknown picture format"),
    "verify-png-no-dir": (["verify", "strip.json", "--png", "no-such-dir/v.png"], 2,
                          "no such directory"),
    # -- fault specs
    "faults-unknown-event": _faults("node=5:foobar", 2, "unknown node event 'foobar'"),
    "faults-node-0": _faults("node=0:reboot", 2, "node 0 out of range"),
    "faults-node-outside": _faults("node=12:reboot", 2, "no such link (the chain has 9 links)"),
    "faults-selector-outside": _faults("loss=0.1/node=40", 2, "can never match anything"),
    "faults-rx-outside": _faults("rxloss=0.1/rx=link30", 2, "rx=link30: no such port"),
    "faults-trigger-outside": _faults("node=5:cut@FOLD_DONE:30", 2, "names node 30"),
    "faults-nan-probability": _faults("loss=nan", 2, "is not a finite number"),
    "faults-negative-probability": _faults("loss=-0.1", 2, "not in 0..1"),
    "faults-negative-delay": _faults("delay=-1ms", 2, "is negative"),
    "faults-nan-jitter": _faults("jitter=nan", 2, "is not a finite number"),
    "faults-zero-delay": _faults("delay=0", 2, "delays nothing"),
    "faults-negative-depth": _faults("reorder=0.1:-2", 2, "reorder depth -2 must be >= 1"),
    "faults-zero-burst": _faults("burst=0.1:0", 2, "burst length 0 must be >= 1"),
    "faults-corrupt-mode": _faults("corrupt=0.1:bogus", 2, "unknown corrupt mode 'bogus'"),
    "faults-empty-range": _faults("node=5-1:cut", 2, "empty range '5-1'"),
    "faults-non-numeric-node": _faults("loss=0.1/node=x", 2, "node 'x' is not a number"),
    "faults-unknown-message": _faults("loss=0.1/fn=NOPE", 2, "unknown message 'NOPE'"),
    "faults-extra-field": _faults("loss=0.1:2", 2, "loss takes at most 1 value"),
    "faults-ignored-rx": _faults("dup=0.1/rx=5", 2, "rx= applies to"),
    "faults-zero-duration": _faults("node=5:cut+0", 2, "does nothing"),
    "faults-unknown-key": _faults("bogus=1", 2, "unknown fault 'bogus'"),
    "faults-seed": _faults("seed=x", 2, "seed 'x' is not a whole number"),
    "replay-faults": (["replay", "ok.log", "--reinject", "--faults", "loss=2"], 2,
                      "probability 2 not in 0..1"),
    # -- flags a mode ignores
    "online-session": (["run", "--online", "--session", "3"], 2, "--session: the online host"),
    "online-plan": (["run", "--online", "--plan", "strip.json"], 2, "--plan: --online folds"),
    "online-realtime": (["run", "--online", "--realtime"], 2, "virtual time only"),
    "online-no-verify": (["run", "--online", "--no-verify"], 2, "--no-verify: only a --plan"),
    "real-bus-faults": (["run", *BUS, "--faults", "loss=0.1"], 2,
                        "--faults: faults are injected by the simulated bus only"),
    "real-bus-seed": (["run", *BUS, "--seed", "3"], 2, "--seed: faults are injected"),
    "sim-bus-fd": (["run", "--fd"], 2, "CAN FD is not supported"),
    "sim-bus-kwargs": (["run", "--bus-kwargs", "app_name=x"], 2,
                       "--bus-kwargs: applies to a real interface"),
    "sim-bus-bitrate": (["run", "-b", "0"], 2, "-b/--bitrate 0: the simulated bus runs at"),
    "no-verify-no-plan": (["run", "--no-verify"], 2, "--no-verify: only a --plan"),
    "plan-and-l": (["run", "--plan", "strip.json", "-l", "1"], 2, "-l applies to planning"),
    "links-short": (["run", "--plan", "strip.json", "--links", "3"], 2,
                    "the plan needs 9 links"),
    "host-shape-and-plan": (["host", "--plan", "strip.json", "disc", *BUS], 2,
                            "the host has no boundary sensors"),
    "fleet-links-short": (["fleet", "--plan", "strip.json", "--links", "3", *BUS], 2,
                          "the plan needs 9 links"),
    "fleet-no-verify": (["fleet", "--no-verify", *BUS], 2, "--no-verify: only a --plan"),
    "replay-snap": (["replay", "ok.log", "--snap"], 2, "--snap: applies to --reconstruct"),
    "replay-links": (["replay", "ok.log", "--links", "5"], 2, "--links: applies to --reinject"),
    "replay-tail": (["replay", "ok.log", "--reconstruct", "--tail", "1"], 2,
                    "--tail: applies to --reinject"),
    "replay-seed": (["replay", "ok.log", "--seed", "1"], 2, "--seed: applies to --reinject"),
    "replay-plan": (["replay", "ok.log", "--plan", "strip.json"], 2,
                    "--plan: applies to --reconstruct or --reinject"),
    "replay-summaries": (["replay", "ok.log", "--summary", "--no-summary"], 2, "choose one"),
    "replay-window-no-summary": (["replay", "ok.log", "--no-summary", "--window", "1"], 2,
                                 "--window: the bus load window is the summary's"),
    "replay-stdin-format": (["replay", "-", "--format", "asc"], 2,
                            "standard input ('-') is read as candump"),
    "replay-summary-frames": (["replay", "ok.log", "--summary", "--frames"], 2,
                              "--summary prints no frames"),
    # -- numbers
    "session-range": (["run", "--session", "99"], 2, "--session 99: must be 1..15"),
    "host-session-range": (["host", "--session", "0", *BUS], 2, "--session 0: must be 1..15"),
    "host-timeout-nan": (["host", "--timeout", "nan", *BUS], 2, "--timeout nan: must be a finite"),
    "host-wait-inf": (["host", "--wait", "inf", *BUS], 2, "--wait inf: must be a finite"),
    "fleet-duration-nan": (["fleet", "--duration", "nan", *BUS], 2,
                           "--duration nan: must be a finite number"),
    "fleet-duration-zero": (["fleet", "--duration", "0", *BUS], 2, "--duration 0: must be > 0"),
    "fleet-link-length-inf": (["fleet", "-l", "inf", *BUS], 2, "-l/--link-length inf"),
    "fleet-links-zero": (["fleet", "--links", "0", *BUS], 2, "--links 0: must be at least 1"),
    "faults-empty": (["run", "--plan", "strip.json", "--faults", ","], 2,
                     "--faults ',': no fault item: it would inject nothing"),
    "faults-only-seed": (["run", "--plan", "strip.json", "--faults", "seed=3"], 2,
                         "no fault item"),
    "host-bitrate-negative": (["host", "-b", "-5", *BUS], 2,
                              "-b/--bitrate -5: must be a positive number of bit/s"),
    "fleet-bitrate-zero": (["fleet", "-b", "0", *BUS], 2, "-b/--bitrate 0: must be a positive"),
    "view-gif-extension": (["view", "ok.log", "--gif", "x.foo"], 2,
                           "--gif x.foo: the file name must end in .gif"),
    "view-plan-deep": (["view", "ok.log", "--plan", "deep-plan.json"], 2, "nested too deeply"),
    "replay-format-mismatch": (["replay", "ok.log", "--format", "blf"], 2,
                               "cannot read ok.log as blf"),
    "verify-not-text": (["verify", "binary.json"], 2, "plan binary.json: not a text file"),
    "replay-window-nan": (["replay", "ok.log", "--window", "nan"], 2,
                          "--window nan: must be a finite number"),
    "replay-window-tiny": (["replay", "ok.log", "--window", "1e-9"], 2, "must be >= 1e-06"),
    "replay-bitrate-zero": (["replay", "ok.log", "--bitrate", "0"], 2, "must be positive"),
    "replay-base": (["replay", "ok.log", "--reconstruct", "--base", "1,2,nan"], 2,
                    "must be a finite number"),
    "replay-tail-negative": (["replay", "ok.log", "--reinject", "--tail", "-1"], 2,
                             "--tail -1: must be >= 0"),
    "verify-max-nonrigid": (["verify", "strip.json", "--max-nonrigid", "-1"], 2,
                            "--max-nonrigid -1: must be >= 0"),
    "argparse-int": (["run", "--seed", "x"], 2, "argument --seed: invalid int value: 'x'"),
    "argparse-choice": (["replay", "ok.log", "--format", "xyz"], 2, "invalid choice: 'xyz'"),
    # -- logs
    "log-nan-strict": (["replay", "nan.log", "--strict"], 2, "timestamp is not a finite number"),
    "log-inf-strict": (["replay", "inf.log", "--strict"], 2, "timestamp is not a finite number"),
    "log-missing": (["replay", "no-such.log"], 2, "no such file"),
    # -- shapes
    "shape-3d": (["plan", "3d.geojson"], 2, "3-D coordinates"),
    "shape-1e308": (["plan", "1e308.geojson"], 2, "coordinates up to 1e+308 are beyond"),
    "shape-nan": (["plan", "nan.geojson"], 2, "non-finite coordinates (point 1"),
    "shape-nan-hole": (["plan", "nan-hole.geojson"], 2, "non-finite coordinates"),
    "shape-deep-json": (["plan", "deep.geojson"], 2, "nested too deeply"),
    "shape-deep-feature": (["plan", "deep-feature.geojson"], 2, "nested too deeply"),
    "shape-sliver": (["plan", "sliver.wkt"], 2, "degenerate shape"),
    "shape-far": (["plan", "far.wkt"], 2, "too small for its position"),
    "run-shape-3d": (["run", "3d.geojson"], 2, "3-D coordinates"),
    "fleet-shape-nan": (["fleet", "--shape", "nan.geojson", *BUS], 2, "non-finite coordinates"),
    # -- key files (--key-file; $CHAINFOLD_KEY_FILE: tests/test_cli_keys.py)
    "key-missing": (["run", "--plan", "strip.json", "--key-file", "no-such.key"], 2,
                    "--key-file no-such.key: no such file"),
    "key-directory": (["host", "--plan", "strip.json", "--key-file", ".", *BUS], 2,
                      "--key-file .: not a regular file"),
    "key-short": (["fleet", "--key-file", "short.key", *BUS], 2,
                  "a key is 16 to 64 bytes, raw or as hex text (this file holds 4)"),
    "key-long": (["run", "--plan", "strip.json", "--key-file", "long.key"], 2,
                 "(this file holds 65)"),
    "key-empty": (["host", "--plan", "strip.json", "--key-file", "empty.key", *BUS], 2,
                  "(this file holds 0)"),
    "key-huge": (["fleet", "--key-file", "huge.key", *BUS], 2, "2000 bytes is not a key file"),
}
