"""The key the host and the links authenticate with (``bus.secoc``): ``--key-file``, checked.

``run``, ``host`` and ``fleet`` take ``--key-file PATH``; without it ``$CHAINFOLD_KEY_FILE``;
without either the public demo key ``bus.secoc.DEMO_KEY``. A key file is checked like any
input before anything starts: it exists, is a regular file, is readable, is at most 1 KiB, and
holds 16 to 64 bytes of key (raw, or hex text); otherwise one line, exit 2. The demo key is in
the source: anyone can forge with it. On a real bus (``host``, ``fleet``, ``run -i``) its use
is a warning line; every report says which key was used (``key``: ``demo``, ``--key-file`` or
``$CHAINFOLD_KEY_FILE``, never the key).
"""
from __future__ import annotations

import os
from pathlib import Path

from chainfold.boundary import InputError, warn

DEMO = "demo"
ENV = "CHAINFOLD_KEY_FILE"


def read_key_file(path: str, flag: str) -> bytes:
    """The key in ``path``; InputError (one line, naming ``flag`` and the path) otherwise."""
    from bus.secoc import KEY_FILE_MAX, parse_key
    p = Path(path)
    where = f"{flag} {path}"
    if not p.exists():
        raise InputError(f"{where}: no such file")
    if not p.is_file():
        raise InputError(f"{where}: not a regular file")
    size = p.stat().st_size
    if size > KEY_FILE_MAX:
        raise InputError(f"{where}: {size} bytes is not a key file (a key is 16 to 64 bytes, "
                         f"raw or as hex text)")
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise InputError(f"{where}: cannot read it: {e.strerror or e}") from None
    try:
        return parse_key(raw, where)
    except ValueError as e:
        raise InputError(str(e)) from None


def resolve_key(args) -> None:
    """Set ``args.key`` (bytes) and ``args.key_source`` from ``--key-file``, else
    ``$CHAINFOLD_KEY_FILE``, else the demo key; InputError for a bad key file."""
    path = getattr(args, "key_file", None)
    if path is not None:
        args.key, args.key_source = read_key_file(path, "--key-file"), "--key-file"
        return
    env = os.environ.get(ENV)
    if env:
        args.key, args.key_source = read_key_file(env, f"${ENV}"), f"${ENV}"
        return
    from bus.secoc import DEMO_KEY
    args.key, args.key_source = DEMO_KEY, DEMO


def warn_demo_key(args, command: str) -> None:
    """On a real bus, once every input is checked: a warning line if the key is the demo's."""
    if getattr(args, "key_source", DEMO) == DEMO:
        warn(command, "no --key-file (nor $CHAINFOLD_KEY_FILE): the links and the host use "
                      "the public demo key, with which anyone on the bus can command the chain")


def add_key_argument(p) -> None:
    p.add_argument("--key-file", metavar="KEY", default=None,
                   help="the key the host and the links share (16..64 bytes, raw or hex; "
                        "default $CHAINFOLD_KEY_FILE, else the public demo key: "
                        "docs/security.md)")
