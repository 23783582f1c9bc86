"""The argument parser and checks of run, host, fleet and replay, fuzzed.

Random command lines from each command's own flags and hostile values (NaN, infinities,
negative numbers, huge counts, unwritable paths, bad fault specs): the parser either refuses
in one ``chainfold CMD: error:`` line with exit 2, or the command's checks
(chainfold/arg_checks.py) pass or raise InputError with one line; nothing else, ever.  The
checks run without the work (nothing is planned, folded or opened).
"""
from __future__ import annotations

import contextlib
import io

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chainfold import arg_checks
from chainfold.boundary import InputError
from chainfold.cli import build_parser

FUZZ = settings(max_examples=200, deadline=None, derandomize=True,
                suppress_health_check=list(HealthCheck))
VALUES = ["0", "1", "-1", "15", "16", "99", "1e400", "nan", "inf", "-inf", "0.5", "1e-9",
          "300000", "x", "", "no-such-dir/out.json", ".", "out.log", "out.foo", "out.png",
          "loss=0.1", "loss=nan", "node=5-1:cut", "node=5:cut+1.5", "1,2,3", "1,2,nan"]
FLAGS = {
    "run": ["-l", "--plan", "--seed", "--log", "--report", "--png", "--realtime", "--links",
            "--faults", "--session", "-q", "--online", "--no-verify", "-i", "-c", "-b", "--fd",
            "--data-bitrate"],
    "host": ["-l", "--plan", "--report", "--log", "--session", "--timeout", "--wait", "-q",
             "--no-verify", "-i", "-c", "-b", "--recover", "--links"],
    "fleet": ["--links", "--plan", "--shape", "-l", "--duration", "--exit-when-done",
              "--report", "--shared-chunks", "-q", "--no-verify", "-i", "-c"],
    "replay": ["--json", "--summary", "--no-summary", "--frames", "--bitrate", "--window",
               "--strict", "--format", "--reconstruct", "--plan", "-l", "--base", "--session",
               "--snap", "-o", "--verify", "--png", "--reinject", "--shape", "--links",
               "--time-offset", "--tail", "--faults", "--seed"],
}
CHECK = {"run": arg_checks.check_run_args, "host": arg_checks.check_host_args,
         "fleet": arg_checks.check_fleet_args, "replay": arg_checks.check_replay_args}
PARSERS = {cmd: build_parser(only=cmd) for cmd in FLAGS}


@st.composite
def command_line(draw):
    cmd = draw(st.sampled_from(sorted(FLAGS)))
    argv = [cmd] + (["run.log"] if cmd == "replay" else [])
    for _ in range(draw(st.integers(0, 6))):
        argv.append(draw(st.sampled_from(FLAGS[cmd])))
        if draw(st.integers(0, 3)):
            argv.append(draw(st.sampled_from(VALUES)))
    return argv


@FUZZ
@given(command_line())
def test_random_command_lines_refuse_cleanly(argv):
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            args = PARSERS[argv[0]].parse_args(argv)
    except SystemExit as e:
        lines = err.getvalue().splitlines()
        assert e.code == 2 and len(lines) == 1, (argv, err.getvalue())
        assert lines[0].startswith(f"chainfold {argv[0]}: error: "), lines
        return
    try:
        CHECK[argv[0]](args)
    except InputError as e:
        assert str(e) and "\n" not in str(e), (argv, str(e))
