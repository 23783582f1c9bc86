"""The judge: check a fold plan from its joint positions alone (never trusts the planner).

Input is any plan with at least ``link_length`` and ``vertices`` (world positions p0..pN);
everything else is derived here.  If the plan carries ``turns`` they must agree with the
vertices (the links fold from the turns).  The checks, one module per section of
``verify_plan`` (docs/verifier.md):

* ``lengths``      every link has length l (|len - l| <= tol * l);
* ``lattice``      every vertex lies on one triangle lattice of spacing l, inferred from the plan
  (:mod:`.lattice`);
* ``simple``       no lattice edge used twice, and links meet only at endpoints (on the lattice
  this follows from the former; off the lattice a segment intersection test, :mod:`.edges`);
* ``rigid_steps``  after every link at most ``max_nonrigid`` (1) vertex is nonrigid, by the
  strict incremental rule of docs/design.md (:mod:`.rigidity`);
* ``rigid_final``  0 nonrigid vertices at the end;
* ``coverage_in``, ``coverage_out`` (shape given) no point of the shape farther than
  ``coverage`` (3) l from a link, no link point farther than that outside the shape
  (:mod:`.coverage`, :mod:`.farthest`);
* ``holes``        (shape given) the number of holes of the structure equals the shape's; faces
  that hold no lattice vertex are gaps, counted and reported (:mod:`.faces`, :mod:`.grid`).

A chain's link graph is always connected (every link joins two consecutive vertices), so there
is no check of it.  ``structure_holes(lattice_vertices)`` is the hole count alone, for the
planner (:mod:`.holes`), and ``farthest_uncovered(shape, l, vertices)`` the planner's check of
``coverage_in`` (:mod:`.covered`).
"""
from .check import verify_plan, verify_vertices
from .covered import farthest_uncovered
from .holes import structure_holes
from .lattice import infer_lattice
from .report import VerifyReport
from .rigidity import rigidity_steps

__all__ = ["VerifyReport", "farthest_uncovered", "infer_lattice", "rigidity_steps",
           "structure_holes", "verify_plan", "verify_vertices"]
