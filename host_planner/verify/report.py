"""The verifier's report: every check's verdict, the figures behind it, and its summary."""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np

from ..wide_part import WIDE

__all__ = ["VerifyReport"]


@dataclass
class VerifyReport:
    ok: bool = False
    n_links: int = 0
    link_length: float = 0.0
    checks: dict[str, bool] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)
    max_length_error: float = 0.0  # units of l
    lattice_deviation: float = 0.0  # units of l
    lattice: dict | None = None
    repeated_edges: int = 0
    first_repeated_link: int | None = None
    bad_contacts: int = 0  # link pairs meeting other than at a shared endpoint (off-lattice test)
    turns_consistent: bool | None = None
    max_nonrigid: int = 0
    max_nonrigid_link: int | None = None  # first link after which max_nonrigid is reached
    first_exceeded_link: int | None = None  # first link after which nonrigid > allowed
    final_nonrigid: int = 0
    vertices: int = 0
    edges: int = 0
    triangles: int = 0
    links_per_triangle: float | None = None
    holes: int | None = None  # bounded non-triangle faces holding a lattice vertex inside
    faces: int | None = None  # bounded non-triangle faces of the link graph (holes + gaps)
    gaps: int | None = None  # bounded non-triangle faces without a lattice vertex inside
    max_gap: int | None = None  # size of the largest gap, in lattice triangles
    unbraced_rhombi: int | None = None  # gaps of two triangles: a rhombus without its diagonal
    faces_classified: bool = True  # False: bounding box too large, every face counted as a hole
    filled_holes: int | None = None  # holes of the union of filled triangles
    shape_holes: int | None = None
    coverage_in: float | None = None  # max distance shape point -> structure, units of l,
    coverage_in_at: list | None = None  # over the part of the shape at least coverage_wide wide
    coverage_wide: float = WIDE  # units of l
    coverage_narrow: float | None = None  # the same over the narrower parts (not checked)
    coverage_narrow_at: list | None = None
    coverage_out: float | None = None  # max distance of a link point outside the shape, units of l
    coverage_out_at: list | None = None
    coverage_bound: float = 3.0
    coverage_grid: float | None = None  # interior sampling grid used, units of l
    timings: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict:
        d = asdict(self)
        return json.loads(json.dumps(d, default=_jsonable))

    def summary(self) -> str:
        def mark(name):
            v = self.checks.get(name)
            return "skip" if v is None else ("ok  " if v else "FAIL")

        verdict = "PASS" if self.ok else "FAIL"
        lines = [f"{verdict}: {self.n_links} links, l = {self.link_length:.6g}"]
        lines.append(f"  [{mark('lengths')}] link lengths: max error {self.max_length_error:.2e} l")
        lines.append(f"  [{mark('lattice')}] on one triangle lattice: "
                     f"max deviation {self.lattice_deviation:.2e} l")
        rep = f", first at link {self.first_repeated_link}" if self.first_repeated_link else ""
        lines.append(f"  [{mark('simple')}] lattice edges used twice: {self.repeated_edges}{rep}; "
                     f"bad contacts: {self.bad_contacts}")
        if self.turns_consistent is not None:
            lines.append(f"  [{mark('turns')}] turns agree with vertices")
        where = f" (first at link {self.max_nonrigid_link})" if self.max_nonrigid_link else ""
        exc = (f"; exceeded first at link {self.first_exceeded_link}" if self.first_exceeded_link
               else "")
        lines.append(f"  [{mark('rigid_steps')}] max nonrigid vertices after a link: "
                     f"{self.max_nonrigid}{where}{exc}")
        lines.append(f"  [{mark('rigid_final')}] nonrigid vertices at the end: "
                     f"{self.final_nonrigid}")
        bound = f"(bound {self.coverage_bound:g} l)"
        if self.coverage_in is not None:
            narrow = ("" if self.coverage_narrow is None else
                      f"; where narrower: {self.coverage_narrow:.3f} l (not checked)")
            lines.append(f"  [{mark('coverage_in')}] max distance shape -> structure where it "
                         f"is {self.coverage_wide:g} l wide: {self.coverage_in:.3f} l {bound}"
                         f"{narrow}")
            lines.append(f"  [{mark('coverage_out')}] max distance structure outside shape: "
                         f"{self.coverage_out:.3f} l {bound}")
        if self.holes is not None:
            sh = f" (shape: {self.shape_holes})" if self.shape_holes is not None else ""
            lines.append(
                f"  [{mark('holes')}] holes: {self.holes}{sh}; gaps (unfilled faces of <= 1 vertex "
                f"spacing): {self.gaps} (largest {self.max_gap} triangles, {self.unbraced_rhombi} "
                f"unbraced {'rhombus' if self.unbraced_rhombi == 1 else 'rhombi'}); holes of the "
                f"filled triangles: {self.filled_holes}"
            )
        lpt = f"{self.links_per_triangle:.3f}" if self.links_per_triangle else "-"
        lines.append(f"  triangles: {self.triangles}, links per triangle: {lpt}, "
                     f"vertices: {self.vertices}")
        for f in self.failures:
            lines.append(f"  - {f}")
        return "\n".join(lines)


def _jsonable(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x).__name__)
