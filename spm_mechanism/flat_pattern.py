"""The paper's 2-DOF spherical parallel manipulator as a flat laminate pattern: the design
``designs/spm.py`` names, kept in the package so that ``spm preview``, ``spm export-mjcf`` and the
design studies find it in any installation (a wheel holds no ``designs/`` folder).

``laminate build designs/spm.py`` builds it; ``--param alpha_3=80 --param workspace_deg=60``
and so on change it.  The four moving links (crank 1, coupler, plate, crank 2) are
annular sectors around one point O, so every hinge line passes through O: the laser
fixes the spherical property.  The layout of the rays and the map to 3D are in
:mod:`spm_mechanism.kinematics.linkage`; the fold each hinge goes through over the servo
workspace is computed from the kinematics, checked against the hinge range, and
recorded in the design's notes (the build copies them into manifest.json).  May import
kinematics and the laminate core.
"""

from __future__ import annotations

import math

from shapely.geometry import LineString, Point, Polygon

import laminate
from spm_mechanism.kinematics import linkage
from spm_mechanism.kinematics.five_bar import Geometry, KinematicsError

#: Which radius (of two) each body's rivets use, alternating along the chain, so a
#: rivet's mirror image across a hinge never lands on the neighbour's rivet.
_RIVET_RING = {"crank1": 0, "coupler": 1, "plate": 0, "crank2": 1}


def _sector(r_in: float, r_out: float, a0: float, a1: float, step: float) -> Polygon:
    """Annular sector between flat angles a0 < a1 (rad), arcs as polylines."""
    n = max(2, math.ceil((a1 - a0) / step) + 1)
    angles = [a0 + (a1 - a0) * i / (n - 1) for i in range(n)]
    outer = [(r_out * math.cos(a), r_out * math.sin(a)) for a in angles]
    inner = [(r_in * math.cos(a), r_in * math.sin(a)) for a in reversed(angles)]
    return Polygon(outer + inner)


def _clearance_spots(
    body_rivets: dict[str, list[list[float]]], outlines: dict[str, Polygon], ang: dict[str, float], range_deg: float
) -> list[tuple[Point, str]]:
    """Mirror images of rivets across hinges that fold 180 degrees, with the body they land in."""
    spots: list[tuple[Point, str]] = []
    if range_deg < 180.0 - 1e-9:
        return spots
    for a, b, ray in linkage.HINGES:
        c, s = math.cos(2 * ang[ray]), math.sin(2 * ang[ray])  # reflection across the line through O
        for src, dst in ((a, b), (b, a)):
            for x, y in body_rivets[src]:
                q = Point(c * x + s * y, s * x - c * y)
                if outlines[dst].contains(q):
                    spots.append((q, dst))
    return spots


def _servo_mounts(geometry: Geometry) -> list[dict]:
    """The two servo shafts as ``[[mounts]]``: each crank's servo ray turns about its chassis
    axis through O, facing at servo angle 0 as the kinematics' zero pose puts it."""
    zero = linkage.link_rotations(0.0, 0.0, geometry)
    out = []
    for k, (crank, ray, axis) in enumerate(linkage.SERVO_EDGES, start=1):
        # The crank lies along -axis from O, so the flat line from O away from the crank runs along +axis.
        away = -linkage.flat_ray(ray, geometry)
        out.append({"body": crank, "line": [[0.0, 0.0], [float(away[0]), float(away[1])]],
                    "point": [0.0, 0.0, 0.0], "direction": list(axis),
                    "up": [float(c) for c in zero[crank] @ [0.0, 0.0, 1.0]], "driver": f"servo{k}"})
    return out


def _fail(msg: str) -> laminate.DesignError:
    return laminate.DesignError(f"designs/spm.py: {msg}")


def design(
    inner_radius: float = 15.0,
    outer_radius: float = 45.0,
    alpha_1: float = 90.0,
    alpha_2: float = 90.0,
    alpha_3: float = 90.0,
    alpha_4: float = 90.0,
    alpha_5: float = 90.0,
    range_deg: float = 180.0,
    workspace_deg: float = 75.0,
    servo_edge_gap: float = 2.0,
    rivets: bool = True,
    rivet_margin: float = 1.5,
    horn_hole_diameter: float = 2.2,
    horn_hole_offset: float = 11.0,
    horn_hole_spacing: float = 16.0,
    layup: str = "paper",
    margin: float = 10.0,
    arc_step_deg: float = 3.0,
) -> laminate.Design:
    """The SPM flat pattern.

    Parameters
    ----------
    inner_radius, outer_radius:
        mm, the annulus the links occupy around O.
    alpha_1 .. alpha_5:
        Link angles, degrees (paper: all 90).  ``alpha_1`` is the chassis angle between
        the servo axes (not cut, used for the fold check); ``alpha_2..5`` are the sector
        angles of crank 1, coupler, plate and crank 2.
    range_deg:
        Fold each flexure hinge must allow each way (the gap is sized for it).
    workspace_deg:
        The servo square ``|theta1|, |theta2| <= workspace_deg`` whose folds must fit the
        hinge range (< 90: the working branch).
    servo_edge_gap:
        mm between the two crank edges that lie on the servo axes (their lines coincide
        when the four sector angles add up to 360 degrees); each edge is set back by
        half of it from its axis.
    rivets:
        Rivets near each hinge line, at the clearance the core's rules need plus
        ``rivet_margin`` mm.
    horn_hole_diameter, horn_hole_offset, horn_hole_spacing:
        Two mounting holes per crank for its servo horn, ``horn_hole_offset`` mm from the
        servo axis, ``horn_hole_spacing`` mm apart, centred on the annulus.
    """
    numbers = dict(
        inner_radius=inner_radius, outer_radius=outer_radius, alpha_1=alpha_1, alpha_2=alpha_2, alpha_3=alpha_3,
        alpha_4=alpha_4, alpha_5=alpha_5, range_deg=range_deg, workspace_deg=workspace_deg,
        servo_edge_gap=servo_edge_gap, rivet_margin=rivet_margin, horn_hole_diameter=horn_hole_diameter,
        horn_hole_offset=horn_hole_offset, horn_hole_spacing=horn_hole_spacing, margin=margin,
        arc_step_deg=arc_step_deg,
    )  # fmt: skip
    for name, value in numbers.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise _fail(f"{name} = {value!r} must be a finite number")
    if not isinstance(rivets, bool):
        raise _fail(f"rivets = {rivets!r} must be true or false")
    if not (0.0 < inner_radius < outer_radius):
        raise _fail(f"radii inner {inner_radius:g} mm, outer {outer_radius:g} mm need 0 < inner < outer")
    for name, a in (("alpha_1", alpha_1), ("alpha_2", alpha_2), ("alpha_3", alpha_3), ("alpha_4", alpha_4),
                    ("alpha_5", alpha_5)):  # fmt: skip
        if not (10.0 <= a <= 170.0):
            raise _fail(f"{name} = {a:g} deg is outside [10, 170]")
    if not (0.0 < workspace_deg < 90.0):
        raise _fail(f"workspace_deg = {workspace_deg:g} must be in (0, 90), the working branch")
    if not (servo_edge_gap > 0.0):
        raise _fail(f"servo_edge_gap = {servo_edge_gap:g} mm must be positive: the crank edges must not touch")
    if not (0.0 < arc_step_deg <= 15.0):
        raise _fail(f"arc_step_deg = {arc_step_deg:g} must be in (0, 15]")
    try:
        geometry = Geometry(*(math.radians(a) for a in (alpha_1, alpha_2, alpha_3, alpha_4, alpha_5)))
    except KinematicsError as exc:
        raise _fail(str(exc)) from None

    ang = linkage.flat_ray_angles(geometry)
    step = math.radians(arc_step_deg)
    lo = {"plate": ang["w2"], "coupler": ang["v"], "crank1": ang["w1"], "crank2": ang["u2"]}
    hi = {"plate": ang["v"], "coupler": ang["w1"], "crank1": ang["u1"], "crank2": ang["w2"]}
    outlines = {b: _sector(inner_radius, outer_radius, lo[b], hi[b], step) for b in linkage.BODIES}

    # Set the servo edges back from their axes so the two cranks never touch.
    far = 2.0 * outer_radius
    for crank, ray in (("crank1", "u1"), ("crank2", "u2")):
        a = ang[ray]
        axis = LineString([(0.0, 0.0), (far * math.cos(a), far * math.sin(a))])
        trimmed = outlines[crank].difference(axis.buffer(0.5 * servo_edge_gap, cap_style="flat"))
        if trimmed.geom_type != "Polygon":
            raise _fail(f"{crank}: setting its servo edge back by {0.5 * servo_edge_gap:g} mm splits it; "
                        f"make the sector wider or the gap smaller")  # fmt: skip
        outlines[crank] = Polygon(trimmed.exterior.coords)
    apart = outlines["crank1"].distance(outlines["crank2"])
    overlap = outlines["crank1"].intersection(outlines["crank2"]).area
    total = alpha_2 + alpha_3 + alpha_4 + alpha_5
    if overlap > 0.0 or apart < servo_edge_gap - 1e-6:
        raise _fail(
            f"the crank edges on the servo axes are {apart:.3f} mm apart (overlap {overlap:.3f} mm^2) with "
            f"alpha_2..5 summing to {total:g} deg; they need {servo_edge_gap:g} mm (sum <= 360 deg)"
        )

    # Fold angles over the workspace, against the hinge range.
    try:
        folds = linkage.workspace_folds(math.radians(workspace_deg), geometry, n=61)
        home = {k: float(v) for k, v in linkage.fold_angles(0.0, 0.0, geometry).items()}
    except KinematicsError as exc:
        raise _fail(f"workspace_deg = {workspace_deg:g}: {exc}") from None
    for name, (fmin, fmax) in folds.items():
        need = math.degrees(max(abs(fmin), abs(fmax)))
        if need > range_deg + 1e-9:
            raise _fail(
                f"hinge {name}: the workspace |theta| <= {workspace_deg:g} deg folds it to {need:.1f} deg, "
                f"more than its range_deg {range_deg:g}; raise range_deg or shrink workspace_deg"
            )

    # Rivets next to each hinge line, on alternating rings; servo horn holes on the cranks.
    body_rivets: dict[str, list[list[float]]] = {b: [] for b in linkage.BODIES}
    if rivets:
        spec = laminate.RivetSpec()
        lay = laminate.preset(layup) if isinstance(layup, str) else layup
        gap = laminate.layup.hinge_gap(lay, math.radians(range_deg))
        offset = 0.5 * gap + 0.5 * spec.head_diameter + rivet_margin
        rings = (inner_radius + 0.3 * (outer_radius - inner_radius), inner_radius + 0.7 * (outer_radius - inner_radius))
        for a, b, ray in linkage.HINGES:
            h = ang[ray]
            for body in (a, b):
                r = rings[_RIVET_RING[body]]
                # into the body: its sector lies on the side of the hinge ray towards its middle
                mid = 0.5 * (lo[body] + hi[body])
                side = 1.0 if math.sin(mid - h) > 0 else -1.0
                p = (r * math.cos(h) - side * offset * math.sin(h), r * math.sin(h) + side * offset * math.cos(h))
                if not outlines[body].buffer(-0.5 * spec.diameter).contains(Point(p)):
                    raise _fail(f"{body}: the rivet by hinge {linkage.hinge_name(a, b)} at "
                                f"({p[0]:.2f}, {p[1]:.2f}) does not fit; widen the annulus")  # fmt: skip
                body_rivets[body].append([p[0], p[1]])
    holes: dict[str, list[list[list[float]]]] = {b: [] for b in linkage.BODIES}
    mid_r = 0.5 * (inner_radius + outer_radius)
    # A rivet head lands at its mirror image across a hinge folded 180 degrees; the
    # core cuts a clearance hole there, which must not run into a horn hole.
    spots = _clearance_spots(body_rivets, outlines, ang, range_deg)
    keep = 0.5 * (laminate.RivetSpec().head_diameter + horn_hole_diameter) + 0.5
    fix = f"check horn_hole_offset {horn_hole_offset:g} and horn_hole_spacing {horn_hole_spacing:g}"
    for crank, ray, _axis in linkage.SERVO_EDGES:
        a = ang[ray]
        mid = 0.5 * (lo[crank] + hi[crank])
        side = 1.0 if math.sin(mid - a) > 0 else -1.0
        for r in (mid_r - 0.5 * horn_hole_spacing, mid_r + 0.5 * horn_hole_spacing):
            c = Point(r * math.cos(a) - side * horn_hole_offset * math.sin(a),
                      r * math.sin(a) + side * horn_hole_offset * math.cos(a))  # fmt: skip
            where = f"{crank}: servo horn hole at ({c.x:.2f}, {c.y:.2f}) mm"
            hole = c.buffer(0.5 * horn_hole_diameter, quad_segs=8)
            if not outlines[crank].buffer(-0.3).contains(hole):
                raise _fail(f"{where} does not fit inside the crank; {fix}")
            for spot, who in spots:
                if who == crank and spot.distance(c) < keep:
                    raise _fail(f"{where} runs into the clearance hole at ({spot.x:.2f}, {spot.y:.2f}) mm; {fix}")
            holes[crank].append([list(xy) for xy in hole.exterior.coords[:-1]])

    notes = {
        "generator": "designs/spm.py",
        "link_angles_deg": [alpha_1, alpha_2, alpha_3, alpha_4, alpha_5],
        "radii_mm": [inner_radius, outer_radius],
        "workspace_deg": workspace_deg,
        "servo_edge_gap_mm": servo_edge_gap,
        "servo_edge_distance_mm": round(apart, 6),
        "servo_horn_holes": {"diameter_mm": horn_hole_diameter, "offset_mm": horn_hole_offset,
                             "spacing_mm": horn_hole_spacing},
        "fold_angles_deg": {
            name: {
                "min": round(math.degrees(fmin), 3),
                "max": round(math.degrees(fmax), 3),
                "at_zero_pose": round(math.degrees(home[name]), 3),
                "range_deg": range_deg,
            }
            for name, (fmin, fmax) in folds.items()
        },
        "flat_ray_angles_deg": {k: round(math.degrees(v), 6) for k, v in ang.items()},
    }
    data = {
        "name": "spm",
        "layup": layup,
        "sheet": {"margin": margin},
        "bodies": [
            {"name": b, "outline": [list(xy) for xy in outlines[b].exterior.coords[:-1]], "holes": holes[b],
             "rivets": body_rivets[b]}
            for b in linkage.BODIES
        ],  # fmt: skip
        "hinges": [{"bodies": [a, b], "range_deg": range_deg} for a, b, _ in linkage.HINGES],
        "mounts": _servo_mounts(geometry),
        "notes": notes,
    }
    return laminate.design_from_mapping(data, source="designs/spm.py")
