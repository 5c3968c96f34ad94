"""A parametric chain of ``n`` rectangular links joined end to end by hinges.

``laminate build designs/chain.py --param n=10 --param link=20`` builds one; the
benchmark and the property tests use it too.
"""

from __future__ import annotations


import laminate
from laminate.limits import LIMITS


def design(
    n: int = 3,
    link: float = 20.0,
    width: float = 20.0,
    layup: str = "paper",
    range_deg: float = 180.0,
    rivets: bool = True,
    margin: float = 10.0,
) -> laminate.Design:
    """``n`` links of ``link`` x ``width`` mm along x, hinged at every joint.

    With ``rivets`` every link gets one rivet a quarter of the way along, so the head
    mirrored across either hinge lands half a link away from the neighbour's rivet
    (in a clearance hole, never on a rivet).
    """
    if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
        raise laminate.DesignError(f"chain: n = {n!r} must be a whole number >= 1")
    if n > LIMITS.bodies:
        raise laminate.DesignError(f"chain: n = {n} links is more than the limit of {LIMITS.bodies} (bodies per design)")
    for key, value in (("link", link), ("width", width), ("range_deg", range_deg), ("margin", margin)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise laminate.DesignError(f"chain: {key} = {value!r} must be a number")
    if not (link > 0 and width > 0):
        raise laminate.DesignError(f"chain: link {link:g} mm and width {width:g} mm must be positive")
    bodies = []
    for i in range(n):
        x0, x1 = i * link, (i + 1) * link
        body = {"name": f"link-{i:03d}", "outline": [[x0, 0], [x1, 0], [x1, width], [x0, width]]}
        if rivets:
            body["rivets"] = [[x0 + 0.25 * link, 0.5 * width]]
        bodies.append(body)
    hinges = [{"bodies": [f"link-{i:03d}", f"link-{i + 1:03d}"], "range_deg": range_deg} for i in range(n - 1)]
    return laminate.design_from_mapping(
        {
            "name": f"chain-{n}",
            "layup": layup,
            "sheet": {"margin": margin},
            "bodies": bodies,
            "hinges": hinges,
            "notes": {"generator": "designs/chain.py", "links": n, "link_mm": link},
        },
        source="designs/chain.py",
    )
