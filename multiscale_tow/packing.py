"""Filament centres of a tow cross-section, and the ordered coating chain.

Every function returns centres in metres, in the frame of the tow's symmetry planes
(x = 0 and y = 0). In the quarter model only centres with x >= 0, y >= 0 are returned;
those lying on a plane (within 1e-9 d) are the shared filaments of the mirror halves.

>>> import numpy as np
>>> xy = square(0.8e-3, 0.1e-3, 10e-6, quarter=True)
>>> len(xy)
640
>>> bool(np.all(xy >= 0))
True
"""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial import Delaunay, cKDTree

from .scene import Scene, SceneError

__all__ = ["square", "hexagonal", "random", "periodic", "from_csv", "filaments", "mirror",
           "boundary_loop", "covered_fraction"]

PLANE_TOL = 1e-9  #: fraction of d within which a centre lies on a symmetry plane
#: smallest gap at rest of a random packing with wavy contacts, in waviness heights: a
#: pair closer than that at rest is nearly a rigid contact (its bending stiffness grows
#: as 1/gap⁴), and a packer that leaves many pairs at exactly d makes a network of
#: rigid chains in a soft bundle, which no Newton or descent method here converged past
#: ~15 % compaction (measured with 0.1: 3 of 3 seeds failed at 12-15 %; 0.3: all
#: completed to 30 %)
WAVY_MIN_GAP = 0.3
#: the gaps at rest (in waviness heights) tried in turn when the target Vf leaves no room
#: for WAVY_MIN_GAP (at Vf0 0.70 the packer reaches 0.05: 500 filaments, full and quarter)
WAVY_GAP_LADDER = (0.3, 0.2, 0.1, 0.05, 0.02)
#: below this gap at rest (in waviness heights) a packing is dense: the ladder is tried
#: first (the same threshold as the solver's dense-packing diagnosis, micro.diagnose.DENSE_GAP)
WAVY_DENSE_GAP = 0.1
#: new random starts of the packer before a target is refused (its relaxation can jam)
PACKER_RESTARTS = 4


def _inside(x, y, a, b, d, shape="ellipse"):
    """Centre inside the outline shrunk by d/2 (filament inside the tow)."""
    if shape == "rectangle":
        return (np.abs(x) <= a - d / 2 + 1e-12 * d) & (np.abs(y) <= b - d / 2 + 1e-12 * d)
    return (x / (a - d / 2)) ** 2 + (y / (b - d / 2)) ** 2 <= 1.0 + 1e-12


def envelope_area(width, thickness, shape="ellipse"):
    """Area [m²] of the tow's envelope of a given width and thickness."""
    return width * thickness * (1.0 if shape == "rectangle" else math.pi / 4)


def _lattice(a, b, d, quarter, row_height, row_offset, shape="ellipse"):
    nj = int(math.floor((b - d / 2) / row_height)) + 1
    ni = int(math.floor((a - d / 2) / d)) + 2
    pts = []
    for j in range(-nj, nj + 1):
        y = j * row_height
        off = row_offset * d if j % 2 else 0.0
        i = np.arange(-ni, ni + 1)
        x = i * d + off
        keep = _inside(x, y, a, b, d, shape)
        if quarter:
            keep &= (x >= -PLANE_TOL * d) & (y >= -PLANE_TOL * d)
        pts += [(xx, y) for xx in x[keep]]
    return np.array(pts, dtype=float).reshape(-1, 2)


def square(a, b, d, quarter=True, shape="ellipse"):
    """The paper's square lattice: centres (i d, j d) inside the tow."""
    return _lattice(a, b, d, quarter, d, 0.0, shape)


def hexagonal(a, b, d, quarter=True, shape="ellipse"):
    """Hexagonal close packing, rows along x, a row on y = 0 with a filament on x = 0."""
    return _lattice(a, b, d, quarter, d * math.sqrt(3) / 2, 0.5, shape)


def random(a, b, d, volume_fraction, seed=0, quarter=True, max_sweeps=4000, min_gap=0.0,
           shape="ellipse", restarts=0):
    """Non-overlapping random centres at a target fibre volume fraction of the ellipse.

    No two centres are closer than ``d + min_gap`` [m] (the wavy contact law asks for a
    gap: a pair at rest in line contact would carry the full contact stiffness).

    Uniform random points are pushed apart (soft-disc relaxation with a growing
    diameter) until no two discs overlap. In the quarter model centres stay at least
    d/2 from the planes, so that no filament overlaps its mirror image; the result is
    reproducible from ``seed``. The relaxation can jam (at Vf 0.70 in a quarter of 125
    filaments, 3 of 8 seeds did); ``restarts`` more tries then start from new points
    of the same random stream (the first try is the same with or without them).
    """
    rng = np.random.default_rng(seed)
    n_full = int(round(volume_fraction * envelope_area(2 * a, 2 * b, shape) / (math.pi * d * d / 4)))
    n = max(1, n_full // 4) if quarter else max(1, n_full)
    ax, by = a - d / 2, b - d / 2
    for _ in range(restarts + 1):
        x = _relaxed(rng, n, ax, by, d, quarter, max_sweeps, min_gap, shape)
        if x is not None:
            return x
    raise SceneError(f"tow.volume_fraction = {volume_fraction}: the random packer found no "
                     f"overlap-free arrangement of {n} filaments in {max_sweeps} sweeps"
                     + (f" from {restarts + 1} random starts" if restarts else "")
                     + "; lower the volume fraction")


def _relaxed(rng, n, ax, by, d, quarter, max_sweeps, min_gap, shape):
    """One try of :func:`random`: centres at least d + min_gap apart, or None."""
    pts = []
    while len(pts) < n:  # rejection sampling in the (quarter) ellipse
        p = rng.uniform(-1, 1, size=(2 * n, 2))
        if shape != "rectangle":
            p = p[(p ** 2).sum(1) <= 1]
        if quarter:
            p = np.abs(p)
        pts.extend(p * (ax, by))
    x = np.array(pts[:n])
    dmin = d + min_gap
    target = dmin * (1 + 1e-6)
    near = _NearPairs(target, skin=0.25 * d)
    for sweep in range(max_sweeps):
        grow = min(1.0, 0.7 + sweep / 300)
        dia = target * grow
        pairs, r, s = near(x, dia)
        if len(pairs):
            if grow == 1.0 and s.min() >= dmin:
                return x                      # every pair at least d + min_gap apart
            s = np.where(s > 0, s, 1e-3 * d)
            push = 0.5 * (dia - s)[:, None] * r / s[:, None] * 1.02
            for k in range(2):
                x[:, k] += (np.bincount(pairs[:, 1], push[:, k], minlength=len(x))
                            - np.bincount(pairs[:, 0], push[:, k], minlength=len(x)))
        elif grow == 1.0:
            return x
        x = _project_into(x, ax, by, d, quarter, shape)
    return None


def periodic(width, height, d, volume_fraction, seed=0, max_sweeps=4000, min_gap=0.0,
             restarts=0):
    """Non-overlapping random centres in a periodic box ``width`` × ``height`` [m].

    The count is the target fibre volume fraction's, ``round(Vf · width · height /
    (π d² / 4))``. Uniform random points are pushed apart as in :func:`random`, under
    the minimum-image convention, until no two discs, images included, are closer than
    ``d + min_gap``. Centres lie in ``[0, width) × [0, height)``; reproducible from
    ``seed``.

    >>> x = periodic(100e-6, 100e-6, 7e-6, 0.5, seed=0)
    >>> len(x), bool(x.min() >= 0 and x.max() < 100e-6)
    (130, True)
    """
    n = int(round(volume_fraction * width * height / (math.pi * d * d / 4)))
    box = np.array([width, height], float)
    rng = np.random.default_rng(seed)
    for _ in range(restarts + 1):
        x = _relaxed_periodic(rng.uniform(0, 1, size=(n, 2)) * box, box, d, max_sweeps,
                              min_gap)
        if x is not None:
            return x
    raise SceneError(f"tow.volume_fraction = {volume_fraction}: the periodic packer found "
                     f"no overlap-free arrangement of {n} filaments in {max_sweeps} sweeps"
                     "; lower the volume fraction")


def covered_fraction(x, d, lower, upper, nodes=256):
    """The share of the window ``lower`` ≤ (x, y) ≤ ``upper`` [m] that discs of diameter
    ``d`` [m] centred at ``x`` (n, 2) cover: the fibre volume fraction of a packing
    there (overlaps counted twice, as a packing has none).

    A bed between walls is sparse within about a diameter of each wall, so the volume
    fraction of its interior (a window a few diameters inside the walls) exceeds the
    bed's nominal one. Each disc's area in the window is ∫ of its chord's length in
    the window over x, exact for a disc inside it and to the ``nodes``-point midpoint
    rule in the angle (about 1e-6 of a disc) for one the window's edges cut.

    >>> import numpy as np
    >>> d = 1.0
    >>> round(covered_fraction(np.array([[0.0, 0.0]]), d, (0.0, 0.0), (1.0, 1.0)), 6)
    0.19635
    """
    x = np.asarray(x, float).reshape(-1, 2)
    (x1, y1), (x2, y2) = (tuple(map(float, c)) for c in (lower, upper))
    if not (d > 0 and x2 > x1 and y2 > y1):
        raise ValueError(f"covered_fraction needs d > 0 and upper > lower, got d = {d}, "
                         f"lower = {lower}, upper = {upper}")
    r = d / 2
    a = np.clip((x1 - x[:, 0]) / r, -1.0, 1.0)
    b = np.clip((x2 - x[:, 0]) / r, -1.0, 1.0)
    keep = (b > a) & (x[:, 1] + r > y1) & (x[:, 1] - r < y2)
    ta, tb, cy = np.arcsin(a[keep]), np.arcsin(b[keep]), x[keep, 1][:, None]
    t = ta[:, None] + (tb - ta)[:, None] * (np.arange(nodes) + 0.5) / nodes
    half = r * np.cos(t)                            # the half chord at u = cx + r sin t
    chord = np.clip(np.minimum(cy + half, y2) - np.maximum(cy - half, y1), 0.0, None)
    area = (chord * half).sum(axis=1) * (tb - ta) / nodes      # du = r cos t dt
    return float(area.sum() / ((x2 - x1) * (y2 - y1)))


def _relaxed_periodic(x, box, d, max_sweeps, min_gap):
    """One try of :func:`periodic`: centres at least d + min_gap apart, or None."""
    n = len(x)
    dmin = d + min_gap
    target = dmin * (1 + 1e-6)
    for sweep in range(max_sweeps):
        grow = min(1.0, 0.7 + sweep / 300)
        dia = target * grow
        x %= box
        pairs = cKDTree(x, boxsize=box).query_pairs(dia, output_type="ndarray")
        if len(pairs) == 0:
            if grow == 1.0:
                return x
            continue
        i, j = pairs[:, 0], pairs[:, 1]
        r = x[j] - x[i]
        r -= box * np.round(r / box)
        s = np.sqrt(np.einsum("ij,ij->i", r, r))
        if grow == 1.0 and s.min() >= dmin:
            return x
        s = np.where(s > 0, s, 1e-3 * d)
        push = 0.5 * (dia - s)[:, None] * r / s[:, None] * 1.02
        for k in range(2):
            x[:, k] += (np.bincount(j, push[:, k], minlength=n)
                        - np.bincount(i, push[:, k], minlength=n))
    return None


class _NearPairs:
    """The pairs (i < j, in lexicographic order) of centres at most ``dia`` apart, with
    their separations ``r = x_j − x_i`` and distances, from a Verlet list.

    The list holds the pairs within ``radius + skin`` of the centres where it was built;
    it is rebuilt once a centre has moved more than ``skin / 2`` since, so it holds
    every pair within ``radius`` (≥ ``dia``) of the centres asked about. Searching the
    list costs a fraction of a k-d tree's build and query, which the packer's sweeps
    otherwise spent most of their time in; the order is fixed (lexicographic), so the
    packer's sums do not depend on the tree's traversal.
    """

    def __init__(self, radius, skin):
        self.radius, self.skin = radius, skin
        self.at = None

    def __call__(self, x, dia):
        if dia > self.radius:
            raise ValueError("the pair radius exceeds the list's")
        # (the length of a move, not its largest component: two centres moving
        # diagonally towards each other by half the skin in x and in y close 1.41
        # skins, and their pair could be missed)
        moved = None if self.at is None else x - self.at
        if moved is None or np.max(np.einsum("ij,ij->i", moved, moved)) > (0.5 * self.skin) ** 2:
            cand = cKDTree(x).query_pairs(self.radius + self.skin, output_type="ndarray")
            key = np.sort(cand[:, 0] * len(x) + cand[:, 1]) if len(cand) else np.zeros(0, int)
            self.i, self.j = key // len(x), key % len(x)
            self.at = x.copy()
        i, j = self.i, self.j
        dx, dy = x[j, 0] - x[i, 0], x[j, 1] - x[i, 1]
        s = np.sqrt(dx * dx + dy * dy)
        keep = np.flatnonzero(s <= dia)
        return (np.stack([i[keep], j[keep]], axis=1), np.stack([dx[keep], dy[keep]], axis=1),
                s[keep])


def _project_into(x, ax, by, d, quarter, shape="ellipse"):
    if shape == "rectangle":
        np.clip(x, (-ax, -by), (ax, by), out=x)
    else:
        rho = np.sqrt((x[:, 0] / ax) ** 2 + (x[:, 1] / by) ** 2)
        out = rho > 1
        x[out] /= rho[out, None]
    if quarter:
        np.maximum(x, d / 2 * (1 + 1e-6), out=x)
    return x


def from_csv(path, d, quarter=True, envelope=1.0):
    """Centres from a CSV file with columns x, y in metres (a header line is allowed);
    ``d`` is the diameter the sections touch at (``envelope`` times the fibre's, for
    the message)."""
    try:
        data = np.genfromtxt(path, delimiter=",", dtype=float)
    except (OSError, ValueError) as exc:
        raise SceneError(f"tow.filaments = {str(path)!r} could not be read: {exc}") from None
    data = np.atleast_2d(data)
    data = data[~np.all(np.isnan(data), axis=1)]
    if data.ndim != 2 or data.shape[1] < 2 or len(data) == 0 or np.isnan(data[:, :2]).any():
        raise SceneError(f"tow.filaments = {str(path)!r} must hold rows 'x,y' of numbers [m]")
    x = data[:, :2].copy()
    if quarter and (x < -PLANE_TOL * d).any():
        raise SceneError(f"tow.filaments = {str(path)!r}: with symmetry = 'quarter' every "
                         "centre must have x >= 0 and y >= 0")
    x[np.abs(x) < PLANE_TOL * d] = 0.0
    what = ("diameter" if envelope == 1.0 else
            f"the sections' envelope diameter ({envelope:g} × the fibre's, "
            "contact.waviness_envelope)")
    check_no_overlap(x if not quarter else mirror(x, d)[0], d,
                     where=f"tow.filaments = {str(path)!r}", what=what)
    return x


def point_text(p):
    """A centre in words: ``(x, y) m`` to 4 digits."""
    return f"({float(p[0]):.4g}, {float(p[1]):.4g}) m"


def check_no_overlap(x, d, where="filaments", what="diameter"):
    if len(x) < 2:
        return
    pairs = cKDTree(x).query_pairs(d * (1 - 1e-6), output_type="ndarray")
    if len(pairs):
        i, j = pairs[0]
        s = np.linalg.norm(x[i] - x[j])
        raise SceneError(f"{where}: filaments {i} at {point_text(x[i])} and {j} at "
                         f"{point_text(x[j])} overlap (centre distance {s:.4g} m < {what} "
                         f"{d:.4g} m); {len(pairs)} overlapping pair(s) in all")


def filaments(scene: Scene) -> np.ndarray:
    """The modelled centres of a scene (the quarter's or the full tow's) [m]."""
    a, b = scene.tow.semi_axes
    # the sections' envelopes (contact.waviness_envelope) are what touch and are packed;
    # the fibres' own Vf is the target, so the envelopes' is that times their area ratio
    d, vf = scene.contact_diameter, scene.packed_volume_fraction
    quarter = scene.tow.symmetry == "quarter"
    path = scene.filaments_path()
    if path is not None:
        return from_csv(path, d, quarter, envelope=scene.contact.waviness_envelope)
    shape = scene.tow.shape
    if scene.tow.packing == "square":
        return square(a, b, d, quarter, shape)
    if scene.tow.packing == "hexagonal":
        return hexagonal(a, b, d, quarter, shape)
    # wavy contacts: no pair at rest closer than a fraction of the waviness height
    gap = 0.0
    if scene.contact.law == "wavy":
        # ... but no more than lets the packer reach the target (discs of d + gap at an
        # area fraction of at most 0.72)
        h = scene.contact.waviness_height
        inner = vf * a * b / ((a - d / 2) * (b - d / 2))
        room = d * (math.sqrt(0.72 / inner) - 1)
        gap = max(0.0, min(WAVY_MIN_GAP * h, room))
    gaps = []
    while True:    # that gap, halved while the packer fails, then none
        gaps.append(gap)
        if gap < 1e-3 * d:
            break
        gap = gap / 2 if gap > 0.01 * d else 0.0
    if scene.contact.law == "wavy" and gaps[0] < WAVY_DENSE_GAP * h:
        # a dense target, by that estimate in near line contact at rest: first the
        # largest gap of the ladder that the packer reaches (the estimate is pessimistic:
        # at Vf0 0.70 it reaches 0.05 a0 where the estimate leaves none). A pair resting
        # in line contact has the line-contact stiffness k, 4-5 orders above its
        # neighbours', and moves less than the law's rounding band under load; with no
        # gap, Newton and descent cycled between the sides of ~800 kinks (Vf0 0.70)
        gaps = [f * h for f in WAVY_GAP_LADDER if gaps[0] < f * h <= WAVY_MIN_GAP * h] + gaps
    for gap in gaps:
        try:
            # the last try (no gap left to give up) restarts a jammed relaxation
            restarts = PACKER_RESTARTS if gap == gaps[-1] else 0
            if scene.loading.lateral == "periodic":
                return periodic(2 * a, 2 * b, d, vf, scene.tow.seed, min_gap=gap,
                                restarts=restarts)
            return random(a, b, d, vf, scene.tow.seed, quarter,
                          min_gap=gap, shape=shape, restarts=restarts)
        except SceneError:
            if gap == gaps[-1]:   # no gap left to give up: the target is unreachable
                raise


def mirror(x, d):
    """The full tow from a quarter: (centres, owner, signs).

    ``owner[p]`` is the quarter filament whose image full filament ``p`` is, and
    ``signs[p]`` the (±1, ±1) reflection that maps it there. Filaments on a plane are
    not duplicated: a filament on x = 0 is its own mirror across that plane.
    """
    on_x = np.abs(x[:, 0]) < PLANE_TOL * d
    on_y = np.abs(x[:, 1]) < PLANE_TOL * d
    idx = np.arange(len(x))
    owners, signs = [idx], [np.tile([1.0, 1.0], (len(x), 1))]
    for sx, sy, keep in ((-1, 1, ~on_x), (1, -1, ~on_y), (-1, -1, ~on_x & ~on_y)):
        owners.append(idx[keep])
        signs.append(np.tile([sx, sy], (keep.sum(), 1)).astype(float))
    owner = np.concatenate(owners)
    sign = np.concatenate(signs)
    return x[owner] * sign, owner, sign


def boundary_loop(x, d, alpha=None):
    """Indices of the outer boundary filaments of a full cross-section, ordered CCW.

    The boundary of the alpha shape: Delaunay triangles with circumradius <= alpha
    are kept, and the boundary edges of their union are chained into loops; the loop
    enclosing the largest area is the tow's outline. ``alpha`` defaults to 1.0 d for
    lattices and grows (×1.25) until the outline holds every filament of the convex
    hull, so it works for any aspect ratio and packing.
    """
    n = len(x)
    centred = x - x.mean(0)
    if n < 3 or np.linalg.matrix_rank(centred, tol=1e-6 * d) < 2:
        # a single row (or column): the belt runs along both sides of it
        axis = int(np.argmax(np.ptp(x, axis=0))) if n > 1 else 0
        order = np.argsort(x[:, axis], kind="stable")
        return np.concatenate([order, order[-2:0:-1]])
    if n == 3:
        # three filaments off one line: the triangle, counter-clockwise (qhull needs 4)
        c = _signed_area(x)
        return np.array([0, 1, 2] if c > 0 else [0, 2, 1])
    # (a few points: joggled, and without Qz, whose point at infinity then shows in
    # the simplices)
    tri = Delaunay(x, qhull_options="Qbb Qc Q12 QJ" if n < 6 else "Qbb Qc Qz Q12")
    simp = tri.simplices
    p = x[simp]
    la = np.linalg.norm(p[:, 1] - p[:, 2], axis=1)
    lb = np.linalg.norm(p[:, 0] - p[:, 2], axis=1)
    lc = np.linalg.norm(p[:, 0] - p[:, 1], axis=1)
    cross = ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
             - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    area2 = np.abs(cross)
    circ = la * lb * lc / np.maximum(2 * area2, 1e-300)
    hull = set(np.unique(tri.convex_hull))
    alpha = alpha or 1.0 * d
    edges = np.concatenate([simp[:, [0, 1]], simp[:, [1, 2]], simp[:, [2, 0]]])
    short = edges[np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1) <= 1.5 * d]
    for _ in range(40):
        keep = (circ <= alpha) & (area2 > 1e-12 * d * d)
        loop = _outer_loop(simp[keep], cross[keep], x)
        if loop is not None:
            # a spike is a filament outside every kept triangle, off the loop and
            # outside it: only such candidates need the point-in-polygon test
            free = np.ones(n, bool)
            free[simp[keep].ravel()] = False
            free[loop] = False
            cand = np.flatnonzero(free)
            if cand.size:
                cand = cand[~_inside_polygon(x[cand], x[loop])]
                loop = _attach_spikes(loop, cand, short)
        if loop is not None and hull.issubset(loop):
            return np.array(loop)
        alpha *= 1.25
    raise RuntimeError("could not find the tow outline")  # unreachable for real inputs


def _inside_polygon(pts, poly):
    """Points strictly inside a polygon (even-odd ray casting), vectorised."""
    x, y = pts[:, 0][:, None], pts[:, 1][:, None]
    x0, y0 = poly[:, 0][None, :], poly[:, 1][None, :]
    x1, y1 = np.roll(poly[:, 0], -1)[None, :], np.roll(poly[:, 1], -1)[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = ((y0 > y) != (y1 > y)) & (x < (x1 - x0) * (y - y0) / (y1 - y0) + x0)
    return cross.sum(axis=1) % 2 == 1


def _attach_spikes(loop, spikes, short):
    """Insert one-filament-wide spikes (rows sticking out of the outline) into the loop.

    A spike has no triangle, so the alpha shape misses it; the belt runs out along it
    and back (both sides of the row), as for a single-row tow. ``spikes``: the
    filaments that may join it (off every kept triangle, off the loop, outside it);
    ``short``: the candidate edges (pairs of filament indices).
    """
    spikes = set(int(i) for i in spikes)
    adj = {}
    for u, v in short[np.isin(short, list(spikes)).any(axis=1)]:
        adj.setdefault(u, []).append(v)
        adj.setdefault(v, []).append(u)
    seen = set(loop)
    out = []
    for p in loop:
        out.append(p)
        stack = [(p, iter(adj.get(p, ())))]
        while stack:       # depth-first Euler tour through uncovered filaments
            node, it = stack[-1]
            nxt = next((c for c in it if c in spikes and c not in seen), None)
            if nxt is None:
                stack.pop()
                if stack:
                    out.append(stack[-1][0])
                continue
            seen.add(nxt)
            out.append(nxt)
            stack.append((nxt, iter(adj.get(nxt, ()))))
    # the tour returns to p after each excursion: drop the immediate repeats
    clean = [out[0]] + [b for a, b in zip(out, out[1:]) if b != a]
    if len(clean) > 1 and clean[-1] == clean[0]:
        clean.pop()
    return clean


def _outer_loop(simp, cross, x):
    if len(simp) == 0:
        return None
    s = simp.copy()
    neg = cross < 0
    s[neg] = s[neg][:, [0, 2, 1]]            # orient every triangle CCW
    e = np.concatenate([s[:, [0, 1]], s[:, [1, 2]], s[:, [2, 0]]])
    key = e[:, 0].astype(np.int64) * len(x) + e[:, 1]
    rkey = e[:, 1].astype(np.int64) * len(x) + e[:, 0]
    boundary = e[~np.isin(key, rkey)]        # a directed edge whose twin is missing
    nxt = {}
    for u, v in boundary:
        nxt.setdefault(u, []).append(v)
    loops, used = [], set()
    for start, _ in boundary:
        if (start, nxt[start][0]) in used and all((start, v) in used for v in nxt[start]):
            continue
        loop, u = [start], start
        while True:
            cand = [v for v in nxt.get(u, []) if (u, v) not in used]
            if not cand:
                break
            v = cand[0]
            used.add((u, v))
            if v == start:
                break
            loop.append(v)
            u = v
        loops.append(loop)
    best = max(loops, key=lambda lp: _signed_area(x[lp]))
    return best if _signed_area(x[best]) > 0 else None


def _signed_area(p):
    if len(p) < 3:
        return -np.inf
    return 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))
