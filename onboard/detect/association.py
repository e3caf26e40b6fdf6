"""Stage 7 of the pad detector: which candidates are which markers (paper Fig. 6).

Association is a rigid 2-D fit in the stabilized frame S, without mirror or scale: a centre
candidate and one outer candidate at the right distance fix a yaw hypothesis; the other outer
markers are predicted and gated (``max(min, px * h / f, rel * distance)``); a hypothesis that
leaves out a marker it places well inside the image needs all outer markers; most inliers then
smallest residual wins; a different assignment as good as the best is reported as ambiguous.
With an ArUco fix the corners must first form a square of the plate's size on the pad plane,
and the blobs are then predicted from it.
"""

from __future__ import annotations

import math

import numpy as np

from onboard.camera.model import CameraModel
from onboard.detect.aruco import corners_p, hot_centroid_m
from onboard.detect.blobs import Blob
from onboard.detect.config import DetectorConfig
from onboard.estimate.imu_aided import yaw_from_points
from onboard.estimate.projection import C_s_b, project_to_plane
from onboard.perception_types import Detection, DetectStatus, PointKind
from protocol.messages import PadInfo

# corner index pairs of the four sides and the two diagonals of a quadrilateral, and the factors
# that make them all equal for a square
SQUARE_PAIRS = np.array([[0, 3], [1, 0], [2, 1], [3, 2], [0, 2], [1, 3]])
SQUARE_SCALE = np.array([1.0, 1.0, 1.0, 1.0, 1.0 / math.sqrt(2.0), 1.0 / math.sqrt(2.0)])


def rot2(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s], [s, c]])


class PatternMatcher:
    """The pad's marker pattern as seen by one camera: the plate (ArUco + hot centroid) and the
    outer blobs; :attr:`active` = the markers the pad drives now (None: all)."""

    def __init__(self, camera: CameraModel, pad_info: PadInfo, config: DetectorConfig) -> None:
        self.camera = camera
        self.config = config
        arucos = pad_info.aruco_markers()
        self.plate = arucos[0] if arucos else None
        self.outer = pad_info.blob_markers()
        self.active: set[int] | None = None
        if self.plate is not None:
            self.plate_world = hot_centroid_m(self.plate, config.mask_fraction)
            self.plate_corners = corners_p(self.plate)
        self.outer_xy = np.array([[m.x_m, m.y_m] for m in self.outer]).reshape(-1, 2)

    def tol(self, h: float, dist_m: float) -> float:
        c = self.config
        return max(c.match_tol_min_m, c.match_tol_px * h / self.camera.focal_px, c.match_tol_rel * dist_m)

    def with_aruco(self, corners_px: np.ndarray, blobs: list[Blob], is_blob: list[bool], p_s: np.ndarray,
                   valid: np.ndarray, h: float, base: dict) -> Detection:
        """The ArUco corners (frame pixels) first: a square of the plate's size on the pad plane,
        or NOT_FOUND; then the outer blobs predicted from the marker's pose and gated."""
        assert self.plate is not None
        pc, ok = project_to_plane(self.camera, corners_px, h, base["roll_rad"], base["pitch_rad"])
        if not ok.all():
            return Detection(status=DetectStatus.NOT_FOUND, reason="ArUco corners do not meet the pad plane", **base)
        # the four corners must form a square on the plane (one corner refined onto an inner cell,
        # or a false marker, does not)
        # four sides and the two diagonals / sqrt(2): all equal on a square
        d = pc[SQUARE_PAIRS[:, 0], :2] - pc[SQUARE_PAIRS[:, 1], :2]
        both = np.sqrt((d * d).sum(axis=1)) * SQUARE_SCALE
        mean = float(both.mean())
        if float(np.abs(both / mean - 1.0).max()) > self.config.aruco_square_tolerance:
            return Detection(status=DetectStatus.NOT_FOUND, reason="ArUco corners are not a square on the pad plane", **base)
        if abs(mean / self.plate.size_m - 1.0) > 0.3:
            return Detection(status=DetectStatus.NOT_FOUND,
                             reason=f"ArUco marker is {mean * 100:.1f} cm, not {self.plate.size_m * 100:.0f} cm", **base)
        world_c = self.plate_corners
        psi = yaw_from_points(pc[:, :2], world_c[:, :2])
        R_inv = rot2(-psi)
        centre_s = pc[:, :2].mean(axis=0)
        centre_w = world_c[:, :2].mean(axis=0)
        img_pts = [corners_px]
        ids = [np.full(4, self.plate.marker_id)]
        kinds = [PointKind.ARUCO_CORNER] * 4
        world = [world_c]
        ps = [pc]
        used: set[int] = set()
        cands = [(j, float(p_s[j, 0]), float(p_s[j, 1])) for j in range(len(blobs)) if is_blob[j] and valid[j]]
        for m in self.outer:
            pred = centre_s + R_inv @ (np.array([m.x_m, m.y_m]) - centre_w)
            px, py = float(pred[0]), float(pred[1])
            tol = self.tol(h, math.hypot(m.x_m - centre_w[0], m.y_m - centre_w[1]))
            best, best_d = -1, tol
            for j, x, y in cands:
                if j in used:
                    continue
                d = math.hypot(x - px, y - py)
                if d < best_d:
                    best, best_d = j, d
            if best >= 0:
                used.add(best)
                img_pts.append(np.array([[blobs[best].u, blobs[best].v]]))
                ids.append(np.array([m.marker_id]))
                kinds.append(PointKind.BLOB)
                world.append(np.array([[m.x_m, m.y_m, 0.0]]))
                ps.append(p_s[best:best + 1])
        return Detection(status=DetectStatus.OK, reason=f"ArUco + {len(used)} blob(s)", aruco_found=True,
                         image_points_px=np.vstack(img_pts), marker_ids=np.concatenate(ids), point_kinds=kinds,
                         world_points_m=np.vstack(world), points_s_m=np.vstack(ps), yaw_hint_rad=psi, **base)

    def missing_in_view(self, centre_s: np.ndarray, R_inv: np.ndarray, V: np.ndarray, assign: list[int], h: float,
                        base: dict) -> int:
        """How many unassigned outer markers this hypothesis puts well inside the image."""
        miss = [m for m in range(len(V)) if assign[m] < 0
                and (self.active is None or self.outer[m].marker_id in self.active)]
        if not miss:
            return 0
        pred = np.array([centre_s + R_inv @ V[m] for m in miss])
        C_sc = C_s_b(base["roll_rad"], base["pitch_rad"]) @ self.camera.C_b_c
        r_s = C_s_b(base["roll_rad"], base["pitch_rad"]) @ self.camera.r_b_c_m
        p_s = np.column_stack([pred, np.full(len(pred), h)])
        p_c = (p_s - r_s) @ C_sc  # C_c_s (p - r)
        if np.any(p_c[:, 2] <= 0):
            return 0
        uv = self.camera.project_c(p_c)
        return int(np.count_nonzero(self.camera.in_image(uv, margin_px=self.config.roi_margin_px / 2)))

    def associate(self, blobs: list[Blob], is_plate: list[bool], is_blob: list[bool], cand_px: np.ndarray,
                  p_s: np.ndarray, valid: np.ndarray, h: float, base: dict) -> Detection:
        """Plate + outer blobs by geometry alone (paper Fig. 6), see the module docstring."""
        c = self.config
        if self.plate is None or len(self.outer) == 0:
            return Detection(status=DetectStatus.NOT_FOUND, reason="pad has no plate + blob pattern to associate", **base)
        if len(blobs) < 1 + c.min_outer_blobs:
            return Detection(status=DetectStatus.NOT_FOUND, reason=f"{len(blobs)} candidate(s): too few for the pattern", **base)
        cw = self.plate_world[:2]
        V = self.outer_xy - cw            # pad-frame vectors centre -> outer blob
        D = np.hypot(V[:, 0], V[:, 1])
        ang_v = np.arctan2(V[:, 1], V[:, 0])
        K = len(V)
        xy = p_s[:, :2]
        centres = [i for i in range(len(blobs)) if is_plate[i] and valid[i]]
        outers = [j for j in range(len(blobs)) if is_blob[j] and valid[j]]
        hyps: dict[tuple, tuple[int, float, float, int, tuple[int, ...]]] = {}
        for i in centres:
            for j in outers:
                if j == i:
                    continue
                dv = xy[j] - xy[i]
                r = float(np.hypot(*dv))
                for k in range(K):
                    if abs(r - D[k]) > self.tol(h, D[k]):
                        continue
                    psi = float(ang_v[k] - math.atan2(dv[1], dv[0]))
                    R_inv = rot2(-psi)
                    assign = [-1] * K
                    assign[k] = j
                    sq = (r - D[k]) ** 2
                    for m in range(K):
                        if m == k:
                            continue
                        pred = xy[i] + R_inv @ V[m]
                        tol = self.tol(h, D[m])
                        best, best_d = -1, tol
                        for q in outers:
                            if q == i or q in assign:
                                continue
                            d = float(np.hypot(*(xy[q] - pred)))
                            if d < best_d:
                                best, best_d = q, d
                        if best >= 0:
                            assign[m] = best
                            sq += best_d ** 2
                    n_in = sum(1 for a in assign if a >= 0)
                    if n_in < K and self.missing_in_view(xy[i], R_inv, V, assign, h, base) > 0 and n_in < c.min_outer_if_visible:
                        continue  # a marker that must be in view is not there: not the pad
                    key = (i, tuple(assign))
                    if n_in >= c.min_outer_blobs and key not in hyps:
                        # refine the residual with a proper 2-D fit over all inliers
                        idx = [i] + [a for a in assign if a >= 0]
                        wpts = np.vstack([cw] + [self.outer_xy[m] for m in range(K) if assign[m] >= 0])
                        spts = xy[idx]
                        psi_f = yaw_from_points(spts, wpts)
                        Rf = rot2(psi_f)
                        pred_w = (spts - spts.mean(0)) @ Rf.T + wpts.mean(0)
                        rms = float(np.sqrt(np.mean(np.sum((pred_w - wpts) ** 2, axis=1))))
                        hyps[key] = (n_in, rms, psi_f, i, tuple(assign))
        if not hyps:
            return Detection(status=DetectStatus.NOT_FOUND,
                             reason=f"no pad geometry among {len(blobs)} candidate(s) ({len(centres)} plate-sized)", **base)
        ranked = sorted(hyps.values(), key=lambda t: (-t[0], t[1]))
        best = ranked[0]
        tol_ref = self.tol(h, float(D.mean()))
        for other in ranked[1:]:
            if other[0] < best[0]:
                break
            same_points = other[3] == best[3] and set(other[4]) == set(best[4])
            if not same_points and other[1] - best[1] < c.ambiguity_margin * tol_ref:
                return Detection(status=DetectStatus.AMBIGUOUS,
                                 reason=f"ambiguous: two assignments fit with {best[0]} outer blobs "
                                        f"(rms {best[1] * 100:.1f} vs {other[1] * 100:.1f} cm)", **base)
        n_in, rms, psi, i, assign = best
        order = [i] + [a for a in assign if a >= 0]
        ids = [self.plate.marker_id] + [self.outer[m].marker_id for m in range(K) if assign[m] >= 0]
        kinds = [PointKind.PLATE_CENTROID] + [PointKind.BLOB] * n_in
        world = np.vstack([self.plate_world] + [np.array([self.outer[m].x_m, self.outer[m].y_m, 0.0])
                                                  for m in range(K) if assign[m] >= 0])
        return Detection(status=DetectStatus.OK, reason=f"plate + {n_in} blob(s), rms {rms * 100:.1f} cm",
                         image_points_px=cand_px[order], marker_ids=np.array(ids), point_kinds=kinds,
                         world_points_m=world, points_s_m=p_s[order], yaw_hint_rad=psi, **base)
