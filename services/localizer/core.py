"""Monte Carlo localization on a map_server map, as ROS's AMCL does it (Fox, Burgard, Dellaert, Thrun 1999;
Fox 2003 for KLD sampling; Thrun, Burgard, Fox, *Probabilistic Robotics* 2005, ch. 5-8). No Zenoh, no clock.

One cycle (:meth:`Localizer.update`, called once per scan with the odometry at the scan's stamp):

1. **Predict** (``sample_motion_odometry``, the book's ``sample_motion_model_odometry``): the odometry
   increment since the last filter update as rot1, trans, rot2, each particle moved by it with noise
   of standard deviation ``sqrt(alpha1 rot^2 + alpha2 trans^2)`` (rotations) and
   ``sqrt(alpha3 trans^2 + alpha4 (rot1^2 + rot2^2))`` (translation). The filter updates only once the
   robot moved ``update_min_d`` or turned ``update_min_a`` (AMCL's rule); between updates the pose is
   the last estimate carried along by odometry.
2. **Weigh** (``LikelihoodField``, the book's ``likelihood_field_range_finder_model``): up to
   ``max_beams`` evenly spaced valid beams; each endpoint's distance d to the nearest map obstacle gives
   ``p = z_hit exp(-d^2 / 2 sigma_hit^2) + z_rand / range_max``; log p summed over the beams. With
   ``do_beamskip`` (Nav2's option) a beam whose endpoint is within ``beam_skip_distance`` of an obstacle
   for fewer than ``beam_skip_threshold`` of the particles is left out: it hit something the map does
   not show (a person, furniture, PRM's walls); if more than ``beam_skip_error_threshold`` of the beams
   would go, all are used (the filter itself is off, not the world).
3. **Resample** when the effective sample size falls below ``resample_neff`` x N: low-variance
   (systematic) resampling, the new count set by KLD sampling: samples are taken until their number
   exceeds ``(k-1)/(2 kld_err) (1 - 2/(9(k-1)) + sqrt(2/(9(k-1))) kld_z)^3`` for the k histogram bins
   (``bin_xy`` x ``bin_xy`` x ``bin_yaw``) they occupy, within ``min_particles .. max_particles``.
   With recovery on (global mode, or ``recovery: true``), each new sample is a random pose in free
   space with probability ``max(0, 1 - w_fast / w_slow)`` (Augmented MCL, the book's Table 8.3).
4. **Estimate**: the weighted mean and covariance of the heaviest cluster (particles within
   ``cluster_xy`` / ``cluster_yaw`` of the heaviest histogram bin), the map -> odom correction that
   puts odometry's pose on it, and a status: ``tracking``, ``global`` (global localization still
   searching), ``lost`` (spread above ``lost_std_xy`` / ``lost_std_yaw``, or on average over the last
   ``lost_time`` seconds fewer than ``lost_match`` of the beams are consistent with the map: a beam whose
   ray crosses a map obstacle before its end contradicts the estimate, see ``match_fraction``; ``lost``
   ends once neither has been so for ``lost_clear_time`` seconds).

Global localization (``set_global``) draws its set from its first scan: ``correlative_search`` matches
the scan against the whole map and keeps the best poses, then the cycle above goes on.

Bad input never raises out of ``update``: a scan with no valid beam or odometry going back in time is
reported in ``Estimate.warning`` and the filter carries on (odometry's reference is reset). A map with
no free cell or a scan whose arrays disagree is a ``LocalizerError`` with what is wrong.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import binary_dilation, distance_transform_edt

from navlib.beams import scan_points
from navlib.geometry import compose, from_frame, relative, wrap
from navlib.maps import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from services.runtime.config import LocalizerConfig

from . import kernels

Pose3 = tuple[float, float, float]

INITIALIZING, TRACKING, GLOBAL, LOST = "initializing", "tracking", "global", "lost"
MIN_TRANS_FOR_HEADING = 0.01   # m: below this the motion has no direction (rot1 = 0), as in AMCL


class LocalizerError(ValueError):
    """Input the localizer cannot work with (a map without free space, inconsistent scan arrays)."""


# --- 1. predict -------------------------------------------------------------------------------------------
def odometry_increment(a: Pose3, b: Pose3) -> tuple[float, float, float]:
    """(rot1, trans, rot2) taking odometry pose ``a`` to ``b`` (the book's decomposition)."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    trans = math.hypot(dx, dy)
    rot1 = float(wrap(math.atan2(dy, dx) - a[2])) if trans >= MIN_TRANS_FOR_HEADING else 0.0
    rot2 = float(wrap(b[2] - a[2] - rot1))
    return rot1, trans, rot2


def sample_motion_odometry(poses: np.ndarray, increment: tuple[float, float, float],
                           alphas: tuple[float, float, float, float], rng: np.random.Generator) -> np.ndarray:
    """Each pose (N x 3) moved by the increment with the odometry model's noise; returns a new array.

    Driving backwards reads as rot1 = +-pi; the noise uses the smaller of |rot| and |pi - rot| (AMCL
    does the same) so reversing is not mistaken for a half turn."""
    rot1, trans, rot2 = increment
    a1, a2, a3, a4 = alphas
    r1 = min(abs(rot1), abs(float(wrap(rot1 - math.pi))))
    r2 = min(abs(rot2), abs(float(wrap(rot2 - math.pi))))
    n = len(poses)
    sd_rot1 = math.sqrt(a1 * r1 * r1 + a2 * trans * trans)
    sd_trans = math.sqrt(a3 * trans * trans + a4 * (r1 * r1 + r2 * r2))
    sd_rot2 = math.sqrt(a1 * r2 * r2 + a2 * trans * trans)
    h1 = rot1 - rng.normal(0.0, sd_rot1, n) if sd_rot1 > 0 else np.full(n, rot1)
    ht = trans - rng.normal(0.0, sd_trans, n) if sd_trans > 0 else np.full(n, trans)
    h2 = rot2 - rng.normal(0.0, sd_rot2, n) if sd_rot2 > 0 else np.full(n, rot2)
    out = np.empty_like(poses)
    heading = poses[:, 2] + h1
    out[:, 0] = poses[:, 0] + ht * np.cos(heading)
    out[:, 1] = poses[:, 1] + ht * np.sin(heading)
    out[:, 2] = wrap(heading + h2)
    return out


# --- 2. weigh --------------------------------------------------------------------------------------------
class LikelihoodField:
    """Distance from every cell centre to the nearest occupied cell's edge (m, capped at ``max_dist``),
    and the free cells global localization draws from. Unknown cells are not obstacles (as in AMCL) until
    :meth:`learn` has seen the laser hit them often enough."""

    def __init__(self, grid: OccupancyGrid, max_dist: float):
        self.grid = grid
        self.max_dist = float(max_dist)
        self.occupied = grid.data == OCCUPIED
        self.map_unknown = grid.data == UNKNOWN     # what the map leaves open; learn() may close some
        # per cell: the filter updates whose scan ended in it, and crossed it; and the last scan that counted
        # it either way (kernels.count_scan). Allocated by the first learn(): four grids of int32 are more
        # than the field itself, and a localizer with learn_unknown off never needs them
        empty = np.zeros((0, 0), np.int32)
        self.hits, self.misses, self._seen_hit, self._seen_miss = empty, empty, empty, empty
        self.any_unknown = bool(self.map_unknown.any())
        self._scans = 0
        self.learned = 0                            # unknown cells taken as obstacles so far
        self._rebuild()
        self.free_cells = np.argwhere(grid.data == FREE)
        if len(self.free_cells) == 0:
            raise LocalizerError(f"map {grid.source or '-'}: no free cell to localize in "
                                 f"({grid.shape[1]} x {grid.shape[0]} cells, none free)")

    def _edge_distance(self, occupied: np.ndarray) -> np.ndarray:
        """Per cell, the distance to the nearest ``occupied`` cell's edge, capped at ``max_dist``: centre to
        centre minus half a cell, where a beam ends (the simulator builds walls from the same cells)."""
        if not occupied.any():
            return np.full(occupied.shape, self.max_dist, np.float64)
        res = float(self.grid.resolution)
        return np.clip(distance_transform_edt(~occupied) * res - res / 2.0, 0.0, self.max_dist)

    @staticmethod
    def _says_nothing(map_unknown: np.ndarray, occupied: np.ndarray) -> np.ndarray:
        """The unknown cells not taken as obstacles and the free cells touching them: a beam ending there
        may have hit what the map left out (its edge is not known to the cell)."""
        return binary_dilation(map_unknown & ~occupied) & ~occupied

    def _rebuild(self) -> None:
        self.field = self._edge_distance(self.occupied)
        self.unknown = np.ascontiguousarray(self._says_nothing(self.map_unknown, self.occupied), np.uint8)

    def _add_obstacles(self, rows: np.ndarray, cols: np.ndarray) -> None:
        """Cells become obstacles: the field can only come down, and only within ``max_dist`` of them, so
        it is recomputed in that window alone (a few hundred cells, not the whole map); the unknown mask
        changes only within a cell of them."""
        self.occupied[rows, cols] = True
        h, w = self.grid.shape

        def window(margin: int) -> tuple[slice, slice]:
            return (slice(max(0, int(rows.min()) - margin), min(h, int(rows.max()) + margin + 1)),
                    slice(max(0, int(cols.min()) - margin), min(w, int(cols.max()) + margin + 1)))

        win = window(int(math.ceil(self.max_dist / float(self.grid.resolution))) + 2)
        new = np.zeros((win[0].stop - win[0].start, win[1].stop - win[1].start), bool)
        new[rows - win[0].start, cols - win[1].start] = True
        np.minimum(self.field[win], self._edge_distance(new), out=self.field[win])
        # dilate in a window two cells around the new obstacles and keep its inside, where every neighbour
        # the dilation reads lies in the window (at the map's border, the border itself)
        win = window(2)
        mask = self._says_nothing(self.map_unknown[win], self.occupied[win])
        inner = tuple(slice(sl.start + (sl.start > 0), sl.stop - (sl.stop < n)) for sl, n in zip(win, (h, w)))
        in_mask = tuple(slice(a.start - sl.start, a.stop - sl.start) for a, sl in zip(inner, win))
        self.unknown[inner] = mask[in_mask]

    def learn(self, pose: Pose3, points: np.ndarray, origin: tuple[float, float], hits_needed: int) -> int:
        """Count, in the map's unknown cells, the returns of one scan (``points``, N x 2 in the base frame,
        the laser at ``origin``) seen from ``pose``: a cell a return ends in is hit, a cell a beam crosses
        on its way is missed. A cell hit in ``hits_needed`` scans, and hit more often than missed, becomes an
        obstacle of the field (occupancy-grid mapping's counting form, Thrun et al. 2005 ch. 9, in the
        cells the map does not know). Returns how many cells became obstacles.

        Each return is carried a quarter cell on along its beam (its end lies on the surface of what it
        hit, on the edge between the hit cell and the free one in front of it); a beam misses the cells
        it crosses up to three quarters of a cell before its end. A cell counts once per scan either way,
        so one scan's many beams on the same cell do not decide alone. Misses keep the cells in front of
        a wall, which returns from a slightly wrong pose also end in, from thickening it towards the
        robot; a beam that crosses an obstacle (known or learned) counts nothing beyond it, which keeps
        the inside of a wall (a map_server map marks unknown what lies behind a wall's face) from being
        taken for a wall's face: a return that overshoots a face reads as saying nothing, as before."""
        if len(points) == 0 or not self.any_unknown:
            return 0
        g = self.grid
        if self.hits.size == 0:
            self.hits, self.misses, self._seen_hit, self._seen_miss = (np.zeros(g.shape, np.int32) for _ in range(4))
        ends = from_frame(points, pose)
        (lx, ly), = from_frame(np.array([origin], np.float64), pose)
        self._scans += 1
        touched = np.empty(len(points), np.int64)
        n = kernels.count_scan(float(lx), float(ly), np.ascontiguousarray(ends[:, 0]), np.ascontiguousarray(ends[:, 1]),
                               float(g.origin[0]), float(g.origin[1]), float(g.resolution), self.map_unknown,
                               self.occupied, self._scans, self._seen_hit, self._seen_miss, self.hits, self.misses,
                               touched)
        hit = touched[:n]
        flat_hits, flat_misses = self.hits.reshape(-1), self.misses.reshape(-1)
        new = hit[(flat_hits[hit] >= hits_needed) & (flat_hits[hit] > flat_misses[hit])]
        if len(new) == 0:
            return 0
        rr, cc = np.divmod(new, g.shape[1])
        self._add_obstacles(rr, cc)
        self.learned += len(new)
        return len(new)

    def distances(self, particles: np.ndarray, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
        """N x B field values at the beam endpoints (``kernels.endpoint_distances``); -1 where the endpoint
        is in an unknown cell."""
        out = np.empty((len(particles), len(bx)), np.float64)
        g = self.grid
        kernels.endpoint_distances(np.ascontiguousarray(particles, np.float64), bx, by, self.field, self.unknown,
                                   float(g.origin[0]), float(g.origin[1]), float(g.resolution),
                                   self.max_dist, out)
        return out

    def random_free_poses(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` poses uniform over the free cells (uniform within each cell), uniform heading."""
        cells = self.free_cells[rng.integers(0, len(self.free_cells), n)]
        g = self.grid
        x = g.origin[0] + (cells[:, 1] + rng.random(n)) * g.resolution
        y = g.origin[1] + (cells[:, 0] + rng.random(n)) * g.resolution
        return np.column_stack((x, y, rng.uniform(-math.pi, math.pi, n)))


@dataclass
class Beams:
    """The beams one update uses: endpoints in the base frame and how many valid beams there were."""

    bx: np.ndarray
    by: np.ndarray
    valid: int
    origin: tuple[float, float] = (0.0, 0.0)   # the laser's position in the base frame
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))   # every return, base frame


def select_beams(ranges: np.ndarray, angles: np.ndarray, range_min: float, range_max: float,
                 sensor_pose: Pose3, max_beams: int) -> Beams:
    """Up to ``max_beams`` evenly spaced beams with a return (finite, within [range_min, range_max))."""
    ranges = np.asarray(ranges, np.float64)
    angles = np.asarray(angles, np.float64)
    if ranges.shape != angles.shape or ranges.ndim != 1:
        raise LocalizerError(f"scan: {ranges.shape} ranges but {angles.shape} angles")
    pts = scan_points(angles, ranges, range_min, range_max, sensor_pose)
    idx = np.arange(len(pts))
    if len(idx) > max_beams:
        idx = idx[np.linspace(0, len(idx) - 1, max_beams).round().astype(np.int64)]
    return Beams(pts[idx, 0].copy(), pts[idx, 1].copy(), len(pts), (float(sensor_pose[0]), float(sensor_pose[1])),
                 pts)


def beam_log_likelihood(dist: np.ndarray, cfg: LocalizerConfig, range_max: float,
                        gain: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Per particle: the summed log-likelihood of the beams used, and the mask of beams used (step 2).

    A beam that ends in the map's unknown cells for most particles is left out before anything else: the
    map says nothing there (MRPB's partially-unknown maps mark the obstacles they leave out unknown);
    for the particles where it ends in unknown space while it is used, it counts as far from any obstacle."""
    n, b = dist.shape
    unknown = dist < 0.0
    use = unknown.mean(axis=0) < 0.5 if n > 0 else np.ones(b, bool)
    dist = np.where(unknown, cfg.likelihood_max_dist, dist)
    if cfg.do_beamskip and n > 0 and use.any():
        agree = (dist < cfg.beam_skip_distance).mean(axis=0)
        keep = use & (agree >= cfg.beam_skip_threshold)
        if (use & ~keep).sum() <= cfg.beam_skip_error_threshold * use.sum():
            use = keep
    return gain * log_p_hit(dist[:, use], cfg.sigma_hit, cfg, range_max).sum(axis=1), use


def log_p_hit(d: np.ndarray, sigma: float, cfg: LocalizerConfig, range_max: float) -> np.ndarray:
    """The likelihood field's per-beam log-likelihood at endpoint distance ``d``:
    ``log(z_hit exp(-d^2 / 2 sigma^2) + z_rand / range_max)``."""
    return np.log(cfg.z_hit * np.exp(-(d * d) / (2.0 * sigma * sigma)) + cfg.z_rand / range_max)


def correlative_search(field: LikelihoodField, beams: Beams, cfg: LocalizerConfig, range_max: float,
                       count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` poses drawn from one scan over the whole map: global localization's first set.

    Correlative scan matching (Olson 2009, "Real-time correlative scan matching"): the map's
    log-likelihood (``log_p_hit`` at ``global_search_sigma``, unknown cells as far from anything) is
    max-pooled into blocks of ``global_search_step``; for each of ``global_search_headings`` headings the
    scan's endpoints become block offsets, and the score of every block is the sum of the pooled table at
    those offsets (one shifted array sum per beam). The best ``count`` (block, heading) pairs among the
    blocks holding a free cell at least ``global_search_clearance`` from the map's obstacles become
    particles, each spread uniformly over its block and heading step. A particle set drawn from the
    sensor's side rather than spread blind is Mixture-MCL's dual proposal (Thrun, Fox, Burgard, Dellaert
    2001); a blind set of thousands misses the true pose in a large map (BENCHMARKS.md, section 11)."""
    g = field.grid
    res = float(g.resolution)
    k = max(1, int(round(cfg.global_search_step / res)))
    step = k * res
    rows, cols = g.shape
    hb, wb = -(-rows // k), -(-cols // k)
    far = float(log_p_hit(np.asarray(cfg.likelihood_max_dist), cfg.global_search_sigma, cfg, range_max))
    table = log_p_hit(field.field, cfg.global_search_sigma, cfg, range_max)
    table = np.where(field.unknown.astype(bool), far, table)
    padded = np.full((hb * k, wb * k), far)
    padded[:rows, :cols] = table
    pooled = padded.reshape(hb, k, wb, k).max(axis=(1, 3)).astype(np.float32)
    # candidate blocks: those with a free cell the robot's centre could be on
    free = field.free_cells[field.field[field.free_cells[:, 0], field.free_cells[:, 1]]
                            >= cfg.global_search_clearance]
    if len(free) == 0:
        free = field.free_cells
    ok = np.zeros((hb, wb), bool)
    ok[free[:, 0] // k, free[:, 1] // k] = True
    br, bc = np.nonzero(ok)
    n_yaw = cfg.global_search_headings
    yaws = -math.pi + (np.arange(n_yaw) + 0.5) * (2.0 * math.pi / n_yaw)
    # the laser's endpoints relative to the block centre, in blocks, for each heading
    reach = int(math.ceil(float(np.hypot(beams.bx, beams.by).max(initial=0.0)) / step)) + 1
    big = np.full((hb + 2 * reach, wb + 2 * reach), np.float32(far))
    big[reach:reach + hb, reach:reach + wb] = pooled
    scores = np.empty((n_yaw, len(br)), np.float32)
    acc = np.empty((hb, wb), np.float32)
    for i, yaw in enumerate(yaws):
        c, s_ = math.cos(yaw), math.sin(yaw)
        dc = np.rint((c * beams.bx - s_ * beams.by) / step).astype(np.int64) + reach
        dr = np.rint((s_ * beams.bx + c * beams.by) / step).astype(np.int64) + reach
        acc.fill(0.0)
        for r0, c0 in zip(dr, dc):
            acc += big[r0:r0 + hb, c0:c0 + wb]
        scores[i] = acc[br, bc]
    flat = scores.ravel()
    n = min(count, len(flat))
    best = np.argpartition(-flat, n - 1)[:n]
    yi, bi = np.divmod(best, len(br))
    x = g.origin[0] + (bc[bi] + rng.random(n)) * step
    y = g.origin[1] + (br[bi] + rng.random(n)) * step
    yaw = wrap(yaws[yi] + (rng.random(n) - 0.5) * (2.0 * math.pi / n_yaw))
    return np.column_stack((x, y, yaw))


# --- 3. resample -----------------------------------------------------------------------------------------
def kld_limit(k: np.ndarray, err: float, z: float) -> np.ndarray:
    """Fox's bound on the sample count for k occupied bins (AMCL's formula, z given as the quantile)."""
    k = np.asarray(k, np.float64)
    km1 = np.maximum(k - 1.0, 1.0)
    b = 2.0 / (9.0 * km1)
    n = km1 / (2.0 * err) * (1.0 - b + np.sqrt(b) * z) ** 3
    return np.where(k <= 1.0, 0.0, n)


def bin_keys(poses: np.ndarray, bin_xy: float, bin_yaw: float) -> np.ndarray:
    """One int64 per histogram bin (x, y, yaw cells) of each pose."""
    ix = np.floor(poses[:, 0] / bin_xy).astype(np.int64) + (1 << 20)
    iy = np.floor(poses[:, 1] / bin_xy).astype(np.int64) + (1 << 20)
    ia = np.floor((poses[:, 2] + math.pi) / bin_yaw).astype(np.int64)
    return (ix << 42) | (iy << 21) | ia


def low_variance_indices(weights: np.ndarray, m: int, rng: np.random.Generator) -> np.ndarray:
    """``m`` indices drawn by the low-variance (systematic) sampler from normalized ``weights``."""
    cum = np.cumsum(weights)
    cum[-1] = 1.0
    points = (rng.random() + np.arange(m)) / m
    return np.minimum(np.searchsorted(cum, points, side="left"), len(weights) - 1)


def kld_resample(particles: np.ndarray, weights: np.ndarray, cfg: LocalizerConfig,
                 rng: np.random.Generator, floor: int | None = None) -> np.ndarray:
    """Low-variance resampling with the count set by KLD sampling (step 3), at least ``floor``
    (``min_particles`` unless given)."""
    drawn = particles[low_variance_indices(weights, max(cfg.max_particles, floor or 0), rng)]
    drawn = drawn[rng.permutation(len(drawn))]      # KLD counts bins as samples come: in random order
    keys = bin_keys(drawn, cfg.bin_xy, cfg.bin_yaw)
    _, first = np.unique(keys, return_index=True)
    new_bin = np.zeros(len(keys), bool)
    new_bin[first] = True
    k = np.cumsum(new_bin)
    n = np.arange(1, len(keys) + 1)
    enough = np.flatnonzero(n >= np.maximum(kld_limit(k, cfg.kld_err, cfg.kld_z),
                                            cfg.min_particles if floor is None else floor))
    count = int(enough[0]) + 1 if len(enough) else len(drawn)
    return drawn[:count].copy()


# --- 4. estimate -----------------------------------------------------------------------------------------
def weighted_pose_stats(poses: np.ndarray, w: np.ndarray) -> tuple[Pose3, np.ndarray]:
    """Weighted mean (circular for yaw) and 3 x 3 covariance of poses with weights summing to 1."""
    mx, my = float(w @ poses[:, 0]), float(w @ poses[:, 1])
    myaw = math.atan2(float(w @ np.sin(poses[:, 2])), float(w @ np.cos(poses[:, 2])))
    d = np.column_stack((poses[:, 0] - mx, poses[:, 1] - my, wrap(poses[:, 2] - myaw)))
    cov = (d * w[:, None]).T @ d
    return (mx, my, myaw), cov


def heaviest_cluster(poses: np.ndarray, w: np.ndarray, cfg: LocalizerConfig) -> tuple[Pose3, np.ndarray, float]:
    """(mean, covariance, weight) of the particles around the heaviest histogram bin."""
    keys = bin_keys(poses, cfg.bin_xy, cfg.bin_yaw)
    uniq, inv = np.unique(keys, return_inverse=True)
    best = int(np.argmax(np.bincount(inv, weights=w, minlength=len(uniq))))
    seed_w = np.where(inv == best, w, 0.0)
    seed, _ = weighted_pose_stats(poses, seed_w / seed_w.sum())
    near = ((np.hypot(poses[:, 0] - seed[0], poses[:, 1] - seed[1]) <= cfg.cluster_xy)
            & (np.abs(wrap(poses[:, 2] - seed[2])) <= cfg.cluster_yaw))
    cw = np.where(near, w, 0.0)
    total = float(cw.sum())
    mean, cov = weighted_pose_stats(poses, cw / total)
    return mean, cov, total


@dataclass
class Estimate:
    """What one cycle gives the shell to publish."""

    pose: Pose3                       # map frame
    covariance: np.ndarray            # 3 x 3 (x, y, yaw)
    map_odom: Pose3                   # pose of the odom frame in the map frame
    status: str                       # INITIALIZING / TRACKING / GLOBAL / LOST
    particles: int
    updated: bool = False             # the filter ran this cycle (else odometry carried the pose)
    match: float = 1.0                # fraction of the beams the map does not contradict (match_fraction)
    beams_used: int = 0
    beams_skipped: int = 0
    learned: int = 0                  # the map's unknown cells taken as obstacles so far (``learn``)
    warning: str = ""                 # bad input met this cycle (the shell logs it)


@dataclass
class _State:
    particles: np.ndarray
    log_w: np.ndarray
    odom: Pose3 | None = None         # odometry at the last filter update
    last_odom: Pose3 | None = None    # odometry of the last scan
    last_stamp: float | None = None
    w_slow: float = 0.0
    w_fast: float = 0.0
    matches: list = field(default_factory=list)   # (stamp, match) of the last lost_time seconds
    good_since: float | None = None   # stamp since which the cluster has been tight (global mode) or, while
                                      #   lost, good enough to track (the hysteresis of ``lost``)
    estimate: Pose3 = (0.0, 0.0, 0.0)
    covariance: np.ndarray = field(default_factory=lambda: np.diag([1.0, 1.0, 1.0]))
    map_odom: Pose3 = (0.0, 0.0, 0.0)
    cluster_weight: float = 1.0
    match: float = 1.0
    mode: str = INITIALIZING          # TRACKING or GLOBAL once initialized
    lost: bool = False


class Localizer:
    """The filter. ``set_pose`` or ``set_global`` first, then ``update`` once per scan."""

    def __init__(self, grid: OccupancyGrid, cfg: LocalizerConfig, seed: int = 0):
        self.cfg = cfg
        self.field = LikelihoodField(grid, cfg.likelihood_max_dist)
        self.rng = np.random.default_rng(seed)
        self.alphas = (cfg.alpha1, cfg.alpha2, cfg.alpha3, cfg.alpha4)
        self.s = _State(np.zeros((0, 3)), np.zeros(0))
        self._pending_full_update = False
        self._search_pending = False
        kernels.warm_up()

    # -- initial pose ---------------------------------------------------------------------------------
    def set_pose(self, pose: Pose3, std_xy: float | None = None, std_yaw: float | None = None) -> None:
        """Particles around ``pose`` (Gaussian; ``init_std_xy`` / ``init_std_yaw`` unless given)."""
        if not all(math.isfinite(v) for v in pose):
            raise LocalizerError(f"initial pose {pose} is not finite")
        sxy = self.cfg.init_std_xy if std_xy is None else std_xy
        syaw = self.cfg.init_std_yaw if std_yaw is None else std_yaw
        n = self.cfg.max_particles
        self._search_pending = False
        p = np.column_stack((self.rng.normal(pose[0], sxy, n), self.rng.normal(pose[1], sxy, n),
                             wrap(self.rng.normal(pose[2], syaw, n))))
        self._reset(p, TRACKING, center=tuple(float(v) for v in pose))

    def set_global(self) -> None:
        """Global localization: ``global_particles`` poses over the free space, recovery on until converged."""
        self._reset(self.field.random_free_poses(self.cfg.global_particles, self.rng), GLOBAL)
        self._search_pending = self.cfg.global_search   # the first scan redraws the set (correlative_search)

    def _reset(self, particles: np.ndarray, mode: str, center: Pose3 | None = None) -> None:
        odom = self.s.last_odom
        self.s = _State(particles, np.zeros(len(particles)), odom=odom, last_odom=odom, last_stamp=self.s.last_stamp,
                        mode=mode)
        self._estimate()
        if center is not None:             # until the first update the pose is the one given, not a bin's
            self.s.estimate = center
        if odom is not None:
            self.s.map_odom = relative_inverse(self.s.estimate, odom)
        self._pending_full_update = True

    @property
    def particles(self) -> np.ndarray:
        return self.s.particles

    @property
    def status(self) -> str:
        if self.s.mode == INITIALIZING:
            return INITIALIZING
        if self.s.mode == GLOBAL:
            return GLOBAL
        return LOST if self.s.lost else TRACKING

    # -- one cycle ------------------------------------------------------------------------------------
    def update(self, stamp: float, odom: Pose3, ranges: np.ndarray, angles: np.ndarray, range_min: float,
               range_max: float, sensor_pose: Pose3 = (0.0, 0.0, 0.0)) -> Estimate:
        """One scan with the odometry at its stamp. Returns the estimate to publish."""
        s, cfg = self.s, self.cfg
        warning = ""
        if not all(math.isfinite(v) for v in odom):
            return self._result(None, False, 0, 0, "odometry is not finite; scan ignored")
        previous_stamp = s.last_stamp
        went_back = previous_stamp is not None and stamp < previous_stamp
        jump = math.hypot(odom[0] - s.last_odom[0], odom[1] - s.last_odom[1]) if s.last_odom else 0.0
        s.last_stamp = stamp
        if s.mode == INITIALIZING or s.odom is None:
            s.odom = s.last_odom = odom
            s.map_odom = relative_inverse(s.estimate, odom)
            if s.mode == INITIALIZING:
                return self._result(odom, False, 0, 0, "no initial pose yet")
        if went_back or jump > cfg.odom_jump:
            # a restarted base or simulator: keep what the particles know, take the new odometry as the
            # reference from here (the motion since the last update is applied first)
            warning = (f"time went backwards ({previous_stamp:.3f} -> {stamp:.3f} s)" if went_back else
                       f"odometry jumped {jump:.2f} m between two scans (limit {cfg.odom_jump} m)")
            warning += "; odometry reference reset, particles kept"
            self._rebase(odom)
            return self._result(odom, False, 0, 0, warning)
        s.last_odom = odom
        rot1, trans, rot2 = odometry_increment(s.odom, odom)
        moved = trans >= cfg.update_min_d or abs(wrap(odom[2] - s.odom[2])) >= cfg.update_min_a
        if not (moved or self._pending_full_update):
            return self._result(odom, False, 0, 0, warning)
        beams = select_beams(ranges, angles, range_min, range_max, sensor_pose, cfg.max_beams)
        if len(beams.bx) < cfg.min_beams:
            # no update without a scan to weigh with: keep the motion for the next one
            return self._result(odom, False, 0, 0, warning or f"scan has {beams.valid} valid beams "
                                                         f"(needs {cfg.min_beams}); pose carried by odometry")
        if s.mode == GLOBAL and self._search_pending:
            # global localization's first scan: the set is drawn from it, at this scan's pose
            s.particles = correlative_search(self.field, beams, cfg, range_max, cfg.global_particles, self.rng)
            s.log_w = np.zeros(len(s.particles))
            self._search_pending = False
            moved = False
        if moved:
            s.particles = sample_motion_odometry(s.particles, (rot1, trans, rot2), self.alphas, self.rng)
        s.odom = odom
        self._pending_full_update = False
        used, skipped = self._weigh(beams, range_max)
        self._resample_if_needed()
        self._estimate()
        s.match = self.match_fraction(s.estimate, beams)
        s.map_odom = relative_inverse(s.estimate, odom)
        self._judge(stamp)
        self._learn(beams)
        return self._result(odom, True, used, skipped, warning)

    def _learn(self, beams: Beams) -> None:
        """Unknown cells the scan keeps hitting become obstacles of the field, while the estimate is one
        to draw a map from (tracking, the cloud within ``learn_std_xy`` / ``learn_std_yaw``)."""
        s, cfg = self.s, self.cfg
        if not cfg.learn_unknown or self.status != TRACKING:
            return
        # the cloud's widest direction, not x and y: along a corridor running diagonally the spread lies
        # between the axes
        widest = float(np.linalg.eigvalsh(s.covariance[:2, :2])[-1])
        if math.sqrt(max(0.0, widest)) > cfg.learn_std_xy or math.sqrt(s.covariance[2, 2]) > cfg.learn_std_yaw:
            return
        self.field.learn(s.estimate, beams.points, beams.origin, cfg.learn_hits)

    def _rebase(self, odom: Pose3) -> None:
        s = self.s
        if s.odom is not None and s.last_odom is not None:
            s.particles = sample_motion_odometry(s.particles, odometry_increment(s.odom, s.last_odom),
                                                 self.alphas, self.rng)
            self._estimate()
        s.odom = s.last_odom = odom
        s.map_odom = relative_inverse(s.estimate, odom)

    def _weigh(self, beams: Beams, range_max: float) -> tuple[int, int]:
        s, cfg = self.s, self.cfg
        dist = self.field.distances(s.particles, beams.bx, beams.by)
        gain = cfg.global_likelihood_gain if s.mode == GLOBAL else cfg.likelihood_gain
        loglik, use = beam_log_likelihood(dist, cfg, range_max, gain)
        n_used = int(use.sum())
        s.log_w = s.log_w + loglik
        # Augmented MCL's averages, on the per-beam geometric mean so they do not scale with the beam count
        w_avg = float(np.mean(np.exp(loglik / (gain * max(1, n_used)))))
        if s.w_slow == 0.0:
            s.w_slow = s.w_fast = w_avg
        else:
            s.w_slow += cfg.alpha_slow * (w_avg - s.w_slow)
            s.w_fast += cfg.alpha_fast * (w_avg - s.w_fast)
        return n_used, len(use) - n_used

    def _weights(self) -> np.ndarray:
        lw = self.s.log_w - self.s.log_w.max()
        w = np.exp(lw)
        return w / w.sum()

    def _resample_if_needed(self) -> None:
        s, cfg = self.s, self.cfg
        w = self._weights()
        inject = 0.0
        if cfg.recovery or s.mode == GLOBAL:
            inject = max(0.0, 1.0 - s.w_fast / s.w_slow) if s.w_slow > 0 else 0.0
        neff = 1.0 / float(np.sum(w * w))
        if neff >= cfg.resample_neff * len(w) and inject <= 0.0:
            return
        # global localization keeps its full set until it has converged: one scan must not thin out
        # the hypotheses it has not yet told apart
        new = kld_resample(s.particles, w, cfg, self.rng, len(s.particles) if s.mode == GLOBAL else None)
        if inject > 0.0:
            swap = self.rng.random(len(new)) < inject
            if swap.any():
                new[swap] = self.field.random_free_poses(int(swap.sum()), self.rng)
                # AMCL resets the averages after injecting so one bad scan does not keep injecting
                s.w_slow = s.w_fast = 0.0
        s.particles = new
        s.log_w = np.zeros(len(new))

    def _estimate(self) -> None:
        s = self.s
        if len(s.particles) == 0:
            return
        mean, cov, weight = heaviest_cluster(s.particles, self._weights(), self.cfg)
        s.estimate, s.covariance, s.cluster_weight = mean, cov, weight

    def _judge(self, stamp: float) -> None:
        """Lost / converged, from the cluster's spread and the scan match at the estimate."""
        s, cfg = self.s, self.cfg
        std_xy = math.sqrt(max(s.covariance[0, 0], s.covariance[1, 1]))
        std_yaw = math.sqrt(s.covariance[2, 2])
        spread_ok = std_xy <= cfg.lost_std_xy and std_yaw <= cfg.lost_std_yaw and s.cluster_weight >= 0.5
        s.matches = [(t, m) for t, m in s.matches if stamp - t < cfg.lost_time] + [(stamp, s.match)]
        window_full = stamp - s.matches[0][0] >= cfg.lost_time * 0.5
        match_ok = not window_full or float(np.mean([m for _, m in s.matches])) >= cfg.lost_match
        if s.mode == GLOBAL:
            tight = std_xy <= cfg.converged_std_xy and s.cluster_weight >= 0.9 and s.match >= cfg.lost_match
            s.good_since = (s.good_since if s.good_since is not None else stamp) if tight else None
            if s.good_since is not None and stamp - s.good_since >= cfg.converged_time:
                s.mode = TRACKING
                s.w_slow = s.w_fast = 0.0
            s.lost = False
            return
        if not (spread_ok and match_ok):
            s.lost, s.good_since = True, None
        elif s.lost:
            # back to tracking only once the estimate has been good for ``lost_clear_time``: a cloud whose
            # spread or cluster weight sits at a threshold would otherwise flap every scan
            s.good_since = stamp if s.good_since is None else s.good_since
            s.lost = stamp - s.good_since < cfg.lost_clear_time - 1e-9

    def _result(self, odom: Pose3 | None, updated: bool, used: int, skipped: int, warning: str) -> Estimate:
        """The pose is the map -> odom correction applied to the odometry of this scan."""
        s = self.s
        odom = odom if odom is not None else s.odom
        pose = compose(s.map_odom, odom) if odom is not None and s.mode != INITIALIZING else s.estimate
        return Estimate(pose=tuple(float(v) for v in pose), covariance=s.covariance.copy(), map_odom=s.map_odom,
                        status=self.status, particles=len(s.particles), updated=updated, match=s.match,
                        beams_used=used, beams_skipped=skipped, learned=self.field.learned, warning=warning)

    def match_fraction(self, pose: Pose3, beams: Beams) -> float:
        """Fraction of the beams the map does not contradict from ``pose``: a beam is contradicted when its
        ray passes through a map obstacle more than ``match_distance`` before its end (it saw through a
        wall). A person or a box in front of a wall shortens a beam and contradicts nothing, so a crowd
        does not read as lost; the wrong place does."""
        if len(beams.bx) == 0:
            return 0.0
        res = self.field.grid.resolution
        ox, oy = beams.origin
        dx, dy = beams.bx - ox, beams.by - oy
        length = np.hypot(dx, dy)
        steps = max(2, int(math.ceil(length.max() / res)))
        t = np.arange(1, steps + 1) / steps                                   # fractions along each ray
        inside = t[None, :] * length[:, None] < length[:, None] - self.cfg.match_distance
        px = (ox + dx[:, None] * t[None, :])[inside]
        py = (oy + dy[:, None] * t[None, :])[inside]
        if len(px) == 0:
            return 1.0
        d = self.field.distances(np.asarray([pose], np.float64), px, py)[0]
        through = np.zeros(inside.shape, bool)
        through[inside] = (d >= 0.0) & (d <= 1e-9)         # between occupied cell centres
        return float(1.0 - through.any(axis=1).mean())


def relative_inverse(map_pose: Pose3, odom_pose: Pose3) -> Pose3:
    """The odom frame's pose in the map frame, given the robot's pose in both."""
    # map_T_odom = map_T_base * inverse(odom_T_base)
    inv = relative(odom_pose, (0.0, 0.0, 0.0))
    return tuple(float(v) for v in compose(map_pose, inv))
