"""Parameters of the granular channel model (docs/model.md), validated.

All quantities are dimensionless: lengths in grain diameters ``d``, time in
``sqrt(d/g)``, velocity in ``sqrt(g d)``, stress in ``rho_s g d``.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from mol.grid import Grid2D, graded_faces

#: SI scales of the paper's glass beads, for dimensional output only.
GRAIN_DIAMETER_M = 0.53e-3
GRAVITY_M_S2 = 9.81
GRAIN_DENSITY_KG_M3 = 2450.0
TIME_UNIT_S = math.sqrt(GRAIN_DIAMETER_M / GRAVITY_M_S2)
VELOCITY_UNIT_M_S = math.sqrt(GRAVITY_M_S2 * GRAIN_DIAMETER_M)

#: The default grid, graded (docs/numerics.md "Discretisation"; sizes in d).  In z: cells
#: of DEFAULT_SURFACE_SPACING at the free surface, growing to DEFAULT_SPACING,
#: which holds through the flowing layer (down to ``LAYER_DEPTH_FACTOR * z_c +
#: LAYER_DEPTH_MARGIN``, where the yield front lives at every time), then
#: growing to DEFAULT_BED_SPACING in the static bed.  In y: DEFAULT_WALL_SPACING
#: at the side wall, growing to DEFAULT_CENTRE_SPACING toward the symmetry
#: plane.  Neighbouring cells differ by at most DEFAULT_GROWTH.  Chosen by
#: measurement against the converged solution: within 0.5 % in Vs and Q from
#: t = 1 to 200 at the paper's seven angles at the lowest cost found.
DEFAULT_SPACING = 0.125
DEFAULT_SURFACE_SPACING = 0.05
DEFAULT_WALL_SPACING = 0.1
DEFAULT_CENTRE_SPACING = 0.75
DEFAULT_BED_SPACING = 1.0
DEFAULT_GROWTH = 1.2
LAYER_DEPTH_FACTOR = 1.2
LAYER_DEPTH_MARGIN = 2.0
#: The parameters of the graded grid (ChannelParams fields).
GRID_SIZES = ("spacing", "surface_spacing", "wall_spacing", "centre_spacing", "bed_spacing",
              "growth")
#: Sizes in d a graded grid's cells may have.
SPACING_RANGE = (1e-3, 100.0)
#: Smallest width and depth (d): the smallest cell a graded grid may have.
#: At 1e-300 d the cells' faces and the stress scale leave the range of
#: double precision and the first step fails.
LENGTH_MIN = SPACING_RANGE[0]
#: Largest depth (d).  The graded grid would need at least DEPTH_MAX / 100
#: cells over the depth (its coarsest bed cells are 100 d), 2e10 unknowns
#: and some 8 TB, which the size check refuses on any machine; a uniform
#: grid over such a depth overflows (at 1e308 d the Jacobian's values are
#: not finite).
DEPTH_MAX = 1e12
#: Smallest non-zero wall friction.  Below it the flowing-depth estimate
#: ``z_c = W (tan theta - mu_s) / mu_w`` exceeds 10^6 d at every angle (no
#: measurable friction, mu_w = 0 is the frictionless wall); at 1e-300 z_c
#: and the automatic depth overflow.
MU_W_MIN = 1e-6

#: Default regularisation of the yield (delta, in 1/time units) and of the wall
#: friction (eps, in velocity units).  Chosen by the measurement recorded in
#: docs/accuracy.md ("Regularisation"): dividing both by 10 changes no observable by
#: more than 0.2 % from t = 0.5 on.
DEFAULT_DELTA = 1e-7
DEFAULT_EPS = 1e-7


class ParameterError(ValueError):
    """A model parameter outside its allowed range; names the parameter."""

    def __init__(self, name: str, value, allowed: str) -> None:
        super().__init__(f"{name} = {value!r} is invalid: allowed {allowed}")
        self.name = name


def flowing_depth_estimate(angle_deg: float, width: float, mu_s: float, mu_w: float) -> float:
    """The model's first estimate of the steady flowing depth,
    ``z_c = W (tan(theta) - mu_s) / mu_w`` (in d; ``inf`` without walls)."""
    if mu_w == 0:
        return math.inf
    return width * (math.tan(math.radians(angle_deg)) - mu_s) / mu_w


def flowing_layer_depth(zc: float, depth: float) -> float:
    """Depth (d) of the graded grid's flowing layer for the flowing-depth
    estimate ``zc``: ``LAYER_DEPTH_FACTOR * zc + LAYER_DEPTH_MARGIN``, at
    least the margin (``zc < 0`` below the threshold), at most ``depth``
    (all of it without walls, ``zc = inf``)."""
    if not math.isfinite(zc):
        return depth
    return min(depth, max(LAYER_DEPTH_MARGIN, LAYER_DEPTH_FACTOR * zc + LAYER_DEPTH_MARGIN))


def default_depth(angle_deg: float, width: float, mu_s: float, mu_w: float) -> float:
    """Depth ``H`` of the pile (in d) chosen from the scene so that the bottom
    never matters: twice the flowing-depth estimate plus 10 d, at least 20 d,
    rounded up to a whole d.  (The model's choice; the doubling test in
    ``tests/granular/model/test_channel_physics.py`` checks it.)"""
    zc = flowing_depth_estimate(angle_deg, width, mu_s, mu_w)
    if not math.isfinite(zc):
        return 20.0
    return float(math.ceil(max(2.0 * zc + 10.0, 20.0)))


@dataclass(frozen=True)
class ChannelParams:
    """Everything that defines one run of the channel model.

    Parameters
    ----------
    angle_deg : float
        Inclination ``theta`` in degrees, in (0, 90).
    width : float
        Channel width ``W`` in d (default 19).
    depth : float or None
        Pile depth ``H`` in d; ``None`` picks :func:`default_depth`.
    mu_s, mu_2, I0, phi, mu_w : float
        Rheology and wall friction (the paper's values by default).
    delta : float
        Yield regularisation, ``|gdot| -> sqrt(|gdot|^2 + delta^2)`` (1/time).
    eps : float
        Wall-friction regularisation, ``V/|V| -> V/sqrt(V^2 + eps^2)`` (velocity).
    ny, nz : int or None
        Cells across the half channel and over the depth of a uniform grid;
        ``None`` builds the graded grid below in that direction.
    spacing : float
        Cell size of the graded grid through the flowing layer (z, down to
        :attr:`layer_depth`), in d.
    surface_spacing : float
        Cell size at the free surface, in d (at most ``spacing`` is used).
    wall_spacing, centre_spacing : float
        Cell sizes across the width (y) at the side wall and toward the
        symmetry plane, in d.
    bed_spacing : float
        Largest cell size in the static bed below the flowing layer, in d (at
        least ``spacing`` is used).
    growth : float
        Largest ratio of neighbouring cell sizes of the graded grid, in [1, 1.5].
    layer : float or None
        Depth of the flowing layer of the graded grid in d; ``None`` is
        :attr:`layer_depth`'s estimate.
    full_channel : bool
        Discretise ``[-W/2, W/2]`` with ``2 ny`` cells instead of using symmetry.
    """

    angle_deg: float
    width: float = 19.0
    depth: float | None = None
    mu_s: float = math.tan(math.radians(20.9))
    mu_2: float = math.tan(math.radians(32.76))
    I0: float = 0.279
    phi: float = 0.6
    mu_w: float = math.tan(math.radians(13.1))
    delta: float = DEFAULT_DELTA
    eps: float = DEFAULT_EPS
    ny: int | None = None
    nz: int | None = None
    spacing: float = DEFAULT_SPACING
    surface_spacing: float = DEFAULT_SURFACE_SPACING
    wall_spacing: float = DEFAULT_WALL_SPACING
    centre_spacing: float = DEFAULT_CENTRE_SPACING
    bed_spacing: float = DEFAULT_BED_SPACING
    growth: float = DEFAULT_GROWTH
    layer: float | None = None
    full_channel: bool = False
    extra: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        def positive(name):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(name, v, "a finite number > 0")

        if not (isinstance(self.angle_deg, (int, float)) and 0 < self.angle_deg < 90):
            raise ParameterError("angle", self.angle_deg, "degrees in the open interval (0, 90)")
        for name in ("width", "mu_s", "mu_2", "I0", "delta", "eps"):
            positive(name)
        if self.depth is not None:
            positive("depth")
            if not LENGTH_MIN <= self.depth <= DEPTH_MAX:
                raise ParameterError("depth", self.depth,
                                     f"a depth in [{LENGTH_MIN:g}, {DEPTH_MAX:g}] d")
        if not self.width >= LENGTH_MIN:
            raise ParameterError("width", self.width, f"a width >= {LENGTH_MIN:g} d")
        lo, hi = SPACING_RANGE
        for name in ("spacing", "surface_spacing", "wall_spacing", "centre_spacing", "bed_spacing"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and lo <= v <= hi):
                raise ParameterError(name, v, f"a cell size in [{lo:g}, {hi:g}] d")
        if self.layer is not None and not (isinstance(self.layer, (int, float)) and self.layer > 0):
            raise ParameterError("layer", self.layer, "a depth > 0 in d")
        if not (isinstance(self.growth, (int, float)) and 1 <= self.growth <= 1.5):
            raise ParameterError("growth", self.growth, "a ratio in [1, 1.5]")
        if not (0 < self.phi <= 1):
            raise ParameterError("phi", self.phi, "a volume fraction in (0, 1]")
        if not (math.isfinite(self.mu_w) and (self.mu_w == 0 or self.mu_w >= MU_W_MIN)):
            raise ParameterError("mu_w", self.mu_w, f"0 (frictionless walls) or a finite "
                                 f"number >= {MU_W_MIN:g}")
        if not self.mu_2 > self.mu_s:
            raise ParameterError("mu_2", self.mu_2, f"a value > mu_s = {self.mu_s:.6g}")
        if self.ny is not None and (int(self.ny) != self.ny or self.ny < 2):
            raise ParameterError("ny", self.ny, "an integer >= 2 (cells across the half channel)")
        if self.nz is not None and (int(self.nz) != self.nz or self.nz < 3):
            raise ParameterError("nz", self.nz, "an integer >= 3 (cells over the depth)")

    # -------------------------------------------------------------- derived
    @property
    def theta(self) -> float:
        return math.radians(self.angle_deg)

    @property
    def H(self) -> float:
        """Pile depth in d (explicit or from the scene)."""
        if self.depth is not None:
            return float(self.depth)
        return default_depth(self.angle_deg, self.width, self.mu_s, self.mu_w)

    @property
    def cells_y(self) -> int:
        """Cells across the half channel."""
        if self.ny is not None:
            return int(self.ny)
        return len(self.y_faces_half()) - 1

    @property
    def cells_z(self) -> int:
        if self.nz is not None:
            return int(self.nz)
        return len(self.z_faces()) - 1

    @property
    def graded(self) -> bool:
        """Whether the grid is graded in y or z (else uniform: ``ny`` and ``nz``
        given)."""
        return self.ny is None or self.nz is None

    @property
    def layer_depth(self) -> float:
        """Depth (d) down to which the graded grid keeps cells of at most
        ``spacing``: the flowing layer with a margin (``LAYER_DEPTH_FACTOR *
        z_c + LAYER_DEPTH_MARGIN``; the whole pile without walls), at most ``H``."""
        if self.layer is not None:
            return min(self.H, float(self.layer))
        return flowing_layer_depth(self.flowing_depth_estimate, self.H)

    def z_faces(self):
        """Face depths, fine at the free surface (d), shape ``(cells_z + 1,)``."""
        if self.nz is not None:
            return np.linspace(0.0, self.H, int(self.nz) + 1)
        faces = graded_faces(self.H, min(self.surface_spacing, self.spacing),
                             max(self.bed_spacing, self.spacing), self.growth,
                             layers=[(self.layer_depth, self.spacing)])
        if faces.size < 4:
            raise ParameterError("depth", self.H, f"a depth of at least 3 cells of the graded "
                                 f"grid (here {faces.size - 1}): a deeper pile or smaller sizes")
        return faces

    def y_faces_half(self):
        """Face positions from the symmetry plane (0) to the wall (W/2), fine
        at the wall (d)."""
        if self.ny is not None:
            return np.linspace(0.0, 0.5 * self.width, int(self.ny) + 1)
        faces = graded_faces(0.5 * self.width, min(self.wall_spacing, self.centre_spacing),
                             self.centre_spacing, self.growth, reverse=True)
        if faces.size < 3:
            raise ParameterError("width", self.width, "a width of at least 2 cells of the graded "
                                 "grid across the half channel: a wider channel or a smaller "
                                 "--wall-spacing / --centre-spacing")
        return faces

    def refined(self, factor: float) -> "ChannelParams":
        """The same scene on a grid ``factor`` times finer: every cell size
        divided by ``factor`` and the growth ratio raised to ``1 / factor`` (a
        refinement of one smooth grid mapping); a uniform direction gets
        ``factor`` times the cells."""
        changes = {}
        if self.ny is None or self.nz is None:
            # a coarsening may not grow faster than the ratio bound allows
            changes = dict(spacing=self.spacing / factor,
                           surface_spacing=self.surface_spacing / factor,
                           wall_spacing=self.wall_spacing / factor,
                           centre_spacing=self.centre_spacing / factor,
                           bed_spacing=self.bed_spacing / factor,
                           growth=min(1.5, self.growth ** (1 / factor)))
        if self.ny is not None:
            changes["ny"] = max(2, math.floor(self.ny * factor + 0.5))
        if self.nz is not None:
            changes["nz"] = max(3, math.floor(self.nz * factor + 0.5))
        return replace(self, **changes)

    @property
    def flowing_depth_estimate(self) -> float:
        return flowing_depth_estimate(self.angle_deg, self.width, self.mu_s, self.mu_w)

    @property
    def below_threshold(self) -> bool:
        """``tan(theta) <= mu_s``: no flow can develop (known answer 2)."""
        return math.tan(self.theta) <= self.mu_s

    @property
    def flow_threshold(self) -> float:
        """Surface velocity below which the pile counts as not flowing (creep):
        100 times the creep scale ``delta H + eps`` set by the regularisation."""
        return 100.0 * (self.delta * self.H + self.eps)

    @property
    def has_steady_state(self) -> bool:
        """False above ``tan(theta) = mu_2``, where the surface layer keeps
        accelerating (known answer 6)."""
        return math.tan(self.theta) < self.mu_2

    def with_(self, **changes) -> "ChannelParams":
        return replace(self, **changes)

    def describe(self) -> dict:
        d = asdict(self)
        d.pop("extra")
        d.update(depth_used=self.H, cells_y=self.cells_y, cells_z=self.cells_z, graded=self.graded,
                 flowing_depth_estimate=self.flowing_depth_estimate)
        return d


def channel_grid(p: ChannelParams) -> Grid2D:
    """The cell grid of ``p``: the half channel ``[0, W/2] x [0, H]`` (symmetry
    plane at y = 0, wall at W/2), or ``[-W/2, W/2] x [0, H]`` mirrored."""
    yh = p.y_faces_half()
    yf = np.concatenate([-yh[::-1], yh[1:]]) if p.full_channel else yh
    return Grid2D.from_faces(yf, p.z_faces())
