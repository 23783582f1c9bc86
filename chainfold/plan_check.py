"""Before a given plan moves anything: the verifier's structural checks, the first bad link named.

``run --plan``, ``host --plan`` and ``fleet --plan`` pass the plan file through
:func:`host_planner.verify.verify_plan` (the judge that trusts nothing but ``link_length`` and
``vertices``) and refuse it, exit 2, when one of the checks a fold depends on fails:

* ``lengths``     every link has length l;
* ``lattice``     every vertex on the one triangle lattice the plan implies;
* ``simple``      no lattice edge laid twice (a fold back onto a link is one), no zero link;
* ``turns``       the plan's ``turns`` (what goes over CAN) agree with its vertices;
* ``rigid_steps`` at most one nonrigid vertex after every link.

The refusal is one line naming the first link at which any of them fails.  The whole-structure
checks (``rigid_final``, and coverage and holes, which need the shape) are ``chainfold verify``'s:
a plan may stop short of a closed structure and still fold link by link.  ``--no-verify`` skips
the check, with a warning on stderr and ``"plan_verified": false`` in the report.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from chainfold.boundary import InputError

STRUCTURAL = ("lengths", "lattice", "simple", "turns", "rigid_steps")
TOL = 1e-6  # the verifier's default tolerance, in units of l


def first_bad_link(plan, rep) -> tuple[int | None, str] | None:
    """(link, reason) of the first structural failure in ``rep`` (a VerifyReport of ``plan``),
    None when the structural checks hold; link is None for a failure no single link carries."""
    from host_planner.verify import infer_lattice

    failed = [c for c in STRUCTURAL if rep.checks.get(c) is False]
    if not failed:
        return None
    l = float(plan.link_length)
    V = np.asarray(plan.vertices, dtype=float)
    d = np.diff(V, axis=0)
    found: list[tuple[int, int, str]] = []  # (link, check order, reason)
    if "lengths" in failed:
        lens = np.hypot(d[:, 0], d[:, 1])
        bad = np.flatnonzero(np.abs(lens - l) > TOL * l)
        if len(bad):
            k = int(bad[0])
            what = "length 0" if lens[k] == 0 else f"length {lens[k]:.9g}"
            found.append((k + 1, 0, f"link {k + 1} has {what}, not l = {l:.9g}"))
    if "lattice" in failed:
        # the chain leaves the lattice of link 1 (which the base holds) at the first link whose
        # direction is not link 1's turned by a multiple of 60 degrees
        ang = np.arctan2(d[:, 1], d[:, 0])
        rel = np.mod(ang - ang[0], math.pi / 3)
        off = np.minimum(rel, math.pi / 3 - rel)
        bad = np.flatnonzero(off > TOL)
        if len(bad):
            k = int(bad[0]) + 1
            found.append((k, 1, f"link {k} leaves the triangle lattice of link 1 (its direction is "
                                f"{math.degrees(off[k - 1]):.3g} degrees off a lattice direction)"))
        elif "lengths" not in failed:  # directions and lengths on it: the inferred frame's word
            _frame, _iy, W, _dev = infer_lattice(l, V)
            devs = np.hypot(*(V - W).T)
            bad = np.flatnonzero(devs > TOL * l)
            j = int(bad[0]) if len(bad) else 1
            found.append((max(j, 1), 1, f"p{j} is {devs[j] / l:.3g} l off the triangle lattice "
                                        f"of the plan"))
    if "simple" in failed:
        k = rep.first_repeated_link
        if k:
            found.append((k, 2, f"link {k} lays the lattice edge p{k - 1}-p{k} a second time"))
        elif rep.bad_contacts:
            found.append((10**18, 2, f"{rep.bad_contacts} pair(s) of links meet other than at a "
                                     f"shared endpoint"))
    if "turns" in failed and plan.turns is not None and len(d) >= 2:
        ang = np.arctan2(d[:, 1], d[:, 0])
        turn = (np.diff(ang) + math.pi) % (2 * math.pi) - math.pi
        geo = np.round(turn / (math.pi / 3)).astype(np.int64)
        t = np.asarray(plan.turns, dtype=np.int64).reshape(-1)
        bad = np.flatnonzero(geo != t) if len(t) == len(geo) else np.zeros(0, np.intp)
        if len(t) != len(geo):
            found.append((1, 3, f"the plan has {len(t)} turns for {len(geo)} joints"))
        elif len(bad):
            j = int(bad[0])
            found.append((j + 2, 3, f"link {j + 2}: the plan's turn at p{j + 1} is "
                                    f"{60 * int(t[j]):+d} degrees, its vertices turn "
                                    f"{60 * int(geo[j]):+d}"))
    if "rigid_steps" in failed and rep.first_exceeded_link:
        k = rep.first_exceeded_link
        found.append((k, 4, f"after link {k} more than one vertex is nonrigid (the structure must "
                            f"stay rigid but for at most one vertex while it folds)"))
    if not found:  # a failed check this module cannot place: the verifier's own words
        return None, f"fails the verifier's check {failed[0]!r}"
    k, _, reason = min(found)
    return (None if k >= 10**18 else k), reason


def check_plan(plan, source: str) -> None:
    """Refuse (InputError, exit 2) a plan that fails a structural check, naming the first bad
    link; ``source`` names the plan in the message (its path)."""
    from host_planner.shape_io import MAX_COORDINATE
    from host_planner.verify import verify_plan

    big = float(np.abs(np.asarray(plan.vertices, dtype=float)).max())
    if big > MAX_COORDINATE:  # as for shapes: the lattice arithmetic has no digits left
        raise InputError(f"plan {source}: coordinates up to {big:.3g} are beyond "
                         f"+-{MAX_COORDINATE:.0e}: give the plan in other units")
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        rep = verify_plan(plan)
        bad = first_bad_link(plan, rep)
    if bad is None:
        return
    _k, reason = bad
    raise InputError(f"plan {source}: {reason} (chainfold verify {source} reports every check; "
                     f"--no-verify folds it unchecked)")


def load_plan(path: str, *, command: str, no_verify: bool = False, simulate: bool = False,
              links: int | None = None):
    """The plan file at ``path`` for ``command`` to fold: read (every problem one line), its
    chain (``links``, default the plan's) within the size guard when ``simulate``, and checked
    by :func:`check_plan` unless ``no_verify`` (then a warning on stderr says so)."""
    from chainfold.boundary import warn
    from chainfold.size_guard import check_addressable, check_simulated_links
    from host_planner.errors import PlannerError
    from host_planner.plan import Plan

    try:
        plan = Plan.load(path)
    except RecursionError:
        raise InputError(f"plan {path}: nested too deeply to read") from None
    except PlannerError:
        raise  # names the plan and the problem already
    except (TypeError, ValueError) as e:  # a field of the wrong type
        raise InputError(f"plan {path}: malformed field: {e}") from None
    if plan.n_links < 1:
        raise InputError(f"plan {path}: the plan has no links")
    if links is not None and links < plan.n_links:
        raise InputError(f"--links {links}: the plan needs {plan.n_links} links")
    n = max(plan.n_links, links or 0)
    what = f"--links {n}" if n > plan.n_links else f"plan {path}"
    check_addressable(n, what)
    if simulate:
        check_simulated_links(n, what)
    if no_verify:
        warn(command, f"--no-verify: {path} is folded without the structural checks "
                      f"(chainfold verify {path} runs them)")
    else:
        check_plan(plan, path)
    return plan
