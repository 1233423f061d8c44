// TileMismatchMonitor: while the robot localizes, judges every map tile in
// view and says where the map no longer matches the world (issue 6,
// "Mismatch detection").
//
// After each accepted NDT match the de-skewed scan, placed by the filter's
// posterior pose, is compared with the map tile by tile (a point belongs to
// the tile it falls in):
//  - inliers: points within a Mahalanobis gate of one of the NDT
//    distributions around them (own voxel and its 26 neighbours) — the
//    map explains them;
//  - unexplained: static points (see below) with no distribution within
//    one voxel at all and no map point within a fine (0.4 m) voxel — the
//    world has something where the map has nothing (map points deleted, a
//    tile missing from the map while its neighbours exist);
//  - new static structure: points with no map point within a fine voxel
//    whose voxel is hit in >= min_static_scans scans of the window (a
//    hoarding next to mapped surfaces: within a cell of the NDT map, so not
//    "unexplained", yet new), counted in points;
//  - free-space violations: rays that pass through occupied voxels of the
//    tile (free_space_checker.hpp) — the map has something where the world
//    has nothing (a demolished wall, displaced or spurious map points);
//  - scattered new structure: the same static voxels counted as separate
//    places (26-connected clusters): a new surface seen from afar is
//    crossed by the rings at many scattered points, intact tiles' new
//    static points are one or two compact blobs;
//  - static unsupported share: the new static points above as a share of
//    the window's points (removed map points seen from afar: few points,
//    most of them new);
//  - blurred map: points in NDT cells that are isotropic blobs in the map
//    (displaced map points, see blob_min_sigma_m) where the scan sees a
//    thin surface, as a share of the window's points — a noise-corrupted
//    map explains the scan (the wide cells make every point an inlier) and
//    few rays reach beyond its displaced points. Foliage is a blob in the
//    map and in the scan alike (returns from random depths inside it), so
//    blob cells the scan fills as well are permeable, not blurred
//    (blob_max_scan_thickness);
//  - blurred cells: the number of different blurred cells the window's
//    points fall in (a blurred stretch of a busy tile: a small share, many
//    cells);
// The absence cues (unexplained, new structure) say nothing about points
// beyond the map's horizon, where its survey's range ended (coverage_*).
// Rays through volumetric map voxels (foliage) are never free-space
// violations (FreeSpaceSettings::volume_*).
//  - the NDT-vs-prediction disagreement of the scans that saw the tile
//    (one number for the whole scan: not a symptom of the tile, but of
//    the pose; a window whose mean disagreement exceeds
//    max_pose_disagreement_m is not judged at all, as a match that jumps
//    half a metre from the filter's prediction puts every point beside
//    its surface and every tile in view would look broken — sim800c2's
//    divergence at 606 s condemned four intact tiles that way).
// Moving cars and pedestrians are in every scan and in no map: an
// unexplained point counts only when its fine voxel is hit in
// >= min_static_scans scans of the window (as for new static structure), so
// a car passing through a tile glimpsed from afar — where it can be most of
// the tile's points — does not condemn it.
//
// Decision, per tile per window of window_s of observation (a window
// with fewer than min_points scan points and min_rays rays in the tile
// says nothing). Each symptom of the window is scored 0 at its suspect
// threshold and 1 at its broken one: its unexplained ratio, its violation
// ratio (thresholds that tighten with the window's rays, see
// violation_reference_rays; below min_violating_rays violating rays at most
// kFewRaysStrength, just under one broken window), its new static
// structure count, its scattered clusters and its blurred cells (these two
// only when suspect or worse), its static unsupported share and its blob
// share. The
// window's evidence is `broken` when the strongest symptom reaches 1,
// `suspect` at 0, else `ok`; docs/validity.md has the measured figures.
// Sequential test (Page's CUSUM, Page 1954, the repeated form of Wald's
// SPRT, Wald 1945): per tile S <- max(0, S + g) after every judged
// window, g = the window's strength (capped at condemn_evidence) when it
// is suspect or worse, else its (negative) strength times ok_credit, at
// most -ok_credit. The tile becomes broken when S >= condemn_evidence (2:
// two windows at the broken thresholds, as the older fixed "two broken
// windows" rule; one window twice as strong; or a run of suspect windows
// that keeps growing, as a hoarding does while the robot approaches it).
// Short suspect episodes of intact tiles (a few windows at 0.1-0.6) are
// forgotten by the ok windows around them. A broken tile comes back to
// ok after clear_after consecutive ok windows (S restarts at 0). A
// suspect tile is still trusted.
// Beside it, a test per observation (observation_* settings): every window,
// also one too thin for the window test, adds the log-likelihood ratio of
// its rays (violating or not) and points (static unexplained or not) under
// measured intact and broken rates, divided by a design effect for their
// correlation, a place already counted seen again adding nothing; the tile
// is also condemned when that sum reaches observation_condemn_llr. One joint statistic, not one per cue: a
// window's clean points count against its violating rays, which is what
// keeps an intact tile with stray violations from afar below the threshold
// (docs/validity.md, "Where the latency goes").
//
// Reports: one MismatchReport per judged window for tiles that are not ok
// or whose evidence is not ok, and at most every ok_report_interval_s for
// ok tiles (fresh positive evidence for the validity fusion). report_uid =
// "<robot>/<ix>,<iy>/v<version>/w<window index>", so a retried upload of
// the same window is the same report. detail_json carries at least
// {"stamp_s": window end (dataset time), "first_seen_s": when this run
// first saw the tile (≥ min_points_first_seen points in one scan),
// "judgement", "evidence", "condemns" (the sequential test condemned the
// tile in this window)} and the window's counts.
//
// Thread safety: observe()/finish() from one thread (the localizer's);
// on_tile_loaded/on_tile_unloaded from the tile loader's thread.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "localizer/free_space_checker.hpp"
#include "localizer/hit_voxel_keys.hpp"
#include "localizer/level_places.hpp"
#include "localizer/ndt_target.hpp"
#include "localizer/new_structure_range_weight.hpp"
#include "localizer/new_structure_scatter.hpp"
#include "localizer/new_structure_surface.hpp"
#include "localizer/ring_trace_faces.hpp"
#include "localizer/seen_surfaces.hpp"
#include "storage/status.hpp"
#include "storage/tile_cloud.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap {

struct TileMismatchSettings {
  std::string robot_id = "robot";
  double window_s = 0.5;
  double max_range_m = 50.0;  // points farther from the sensor are not judged (sparse, and the window ends at 70 m)
  double inlier_gate_mahalanobis2 = 11.34;  // χ²(3) 99 %
  std::size_t min_points = 40;              // scan points in a tile per window to judge it
  std::uint32_t min_rays = 15;              // rays through a tile per window to judge its free space
  std::size_t min_points_first_seen = 10;   // in one scan: the tile has been seen
  // Windows whose scans' mean NDT-vs-prediction disagreement exceeds this
  // are not judged (see above). On sim800c/sim800c2 the windows before the
  // flag of every truly broken tile had < 0.1 m (3 of 212: 0.1-0.7 m); the
  // intact tiles' non-ok windows at >= 0.4 m all came from a divergence.
  double max_pose_disagreement_m = 0.3;
  // Unsupported points (no map voxel near) count as static structure when
  // their fine voxel was hit in at least this many scans of the window:
  // moving cars and pedestrians leave a voxel within a scan or two.
  std::uint32_t min_static_scans = 3;
  // Evidence thresholds (ratios of the window's points / rays).
  double suspect_unexplained = 0.12;
  double broken_unexplained = 0.25;
  double suspect_violation = 0.10;
  double broken_violation = 0.25;
  std::uint32_t min_violating_rays = 10;  // ...and at least this many violating rays for broken
  // A violation ratio measured on many rays is a sharper figure than one of
  // a few: the spread of a proportion of n trials shrinks as 1/sqrt(n)
  // (its standard error, sqrt(p(1 - p)/n); the Wald test of a proportion),
  // and so does the upper tail of intact tiles' windows, measured
  // (docs/validity.md, "Ratios of many rays"). Beyond
  // violation_reference_rays rays both thresholds above shrink by
  // sqrt(violation_reference_rays / rays), down to the floors, so a blurred
  // map seen beside the route through hundreds of rays a window, 5-10 % of
  // them violating, is broken where a window of 20 rays at that ratio is
  // not even suspect. 0 keeps the thresholds as they are.
  std::uint32_t violation_reference_rays = 100;
  double suspect_violation_floor = 0.04;
  double broken_violation_floor = 0.1;
  // Static unsupported points per window (see min_static_scans).
  std::uint64_t suspect_new_structure_points = 50;
  std::uint64_t broken_new_structure_points = 90;
  // The same voxels counted as separate places (26-connected clusters of
  // fine voxels): a new surface seen from afar is crossed by the rings at
  // many scattered points (sim800c2's hoarding: 7-16 clusters per window
  // from 35-50 m, while it gave 20-30 points), while the new static points
  // of intact tiles are one or two compact blobs, parked things the survey
  // lacks (p99 5, max 11 over sim800s2's 1612 windows with any).
  std::uint32_t suspect_new_structure_clusters = 6;
  std::uint32_t broken_new_structure_clusters = 12;
  // The count above weighted by range (new_structure_range_weight.hpp): a
  // return of a level or rising ray at r counts (r / reference)^2, in [1,
  // max_weight], in >= min_clusters places mostly seen by the survey; such
  // a count reaching broken on fewer than broken_new_structure_points real
  // returns is at most just under one broken window. reference 0: off.
  NewStructureRangeWeight new_structure_range_weight;
  // Share of the window's points that are static and unsupported (no map
  // point within a fine voxel; see min_static_scans): removed map points
  // seen from afar give few points, most of them new, while the count
  // above waits for a hundred.
  double suspect_static_unsupported_ratio = 0.35;
  double broken_static_unsupported_ratio = 0.6;
  // Blurred map (noise-corrupted: points displaced by decimetres): the
  // NDT cell of the voxel a point falls in is a blob, its thinnest spread
  // >= blob_min_sigma_m and >= blob_isotropy times its widest (variances),
  // where the surfaces of a survey are planes, edges and corners, thin in
  // one or two directions. Judged by the share of the window's points of
  // the tile that fall in blob cells: a share, not a count, as a small box
  // that fits in one cell (a bin, a kiosk) is a hollow blob too and close
  // by gives hundreds of points, yet few of a tile's. A test of the map
  // where the scan lands, not of the scan: foliage that the survey saw as
  // a cloud is a blob as well (the simulator's tree crowns are shells).
  double blob_min_sigma_m = 0.2;
  double blob_isotropy = 0.5;
  double suspect_blob_ratio = 0.15;
  double broken_blob_ratio = 0.3;
  // ...and by the number of different blob cells the window's points fall
  // in: a blurred stretch seen across a busy tile is a small share of its
  // points but many cells (sim800c2's noise tiles: 11-18 cells a window
  // 1-2 s after the damage came into view, at a 6-10 % share), where intact
  // tiles show at most 3 (119,678 windows of six 800 s runs: two worlds,
  // three noise seeds; tools/mismatch_windows.py) and a box in one cell is
  // one however close.
  std::uint32_t suspect_blob_cells = 8;
  std::uint32_t broken_blob_cells = 16;
  // A blob cell counts toward both blurred-map symptoms only where the scan
  // contradicts it: the window's scan points in the cell lie on a thin
  // surface, their thinnest spread (smallest principal axis) at most
  // blob_max_scan_thickness times the map cell's thinnest, from at least
  // blob_min_cell_points points. A blurred map of a wall is seen by the
  // robot as the wall (as thin as range and pose noise, a few cm against
  // >= blob_min_sigma_m); foliage is a blob in the survey and in every
  // later scan alike, as a beam returns from a random depth inside it
  // (Beer-Lambert), so the scan fills the cell like the map (ratio ~0.5-1)
  // and the cell is permeable, not blurred. A lidar's points are rings:
  // points along one line are a surface crossed by one ring (a volume
  // would spread them in depth too), but a thin plane whose thin axis is
  // the elevation direction (within blob_ring_plane_cos) may be one ring
  // through a volume and says nothing. Cells with fewer points say
  // nothing (the smallest eigenvalue of a few points' covariance is
  // biased low).
  std::uint32_t blob_min_cell_points = 10;
  double blob_max_scan_thickness = 0.35;
  double blob_ring_plane_cos = 0.9;
  // ...and only where the map cell's mean lies in front of that surface,
  // between it and the sensor (along the surface's normal turned with the
  // rays). Displaced map points spread to both sides of the true surface
  // and the spurious ones fill the space before it, so the rays that reach
  // the surface pass through map mass. An intact cell that is a blob
  // because it holds several surfaces (a box, a corner, a kerb below a
  // hedge) is seen face by face, and the face the rays reach is its near
  // side: nothing mapped lies in front of a surface a ray reaches (the
  // free-space argument of ray-traced occupancy, OctoMap, Hornung et al.
  // 2013, at the scale of one cell with its Gaussian for its points), so
  // its mean lies behind. false counts every thin cell, as before.
  bool blob_needs_map_in_front = true;
  // ...where "in front" allows the map's mean to lie up to this many of the
  // cell's thinnest standard deviations behind the scan's surface. A map
  // blurred by zero-mean noise has its blur centred on the true surface, so
  // its cell's mean falls on either side of it by chance (and a cell cut from
  // a wider blur has its mean pulled toward the cell's centre). A hollow
  // object's near face lies at least one standard deviation of its cell in
  // front of the mean (two faces: exactly one; solid: sqrt(3)), so a margin
  // below one still keeps near faces out. 0: the mean itself must lie in front.
  double blob_front_margin_sigmas = 0.5;
  // Survey coverage: a map stops where its survey's range stopped (a map
  // cropped at 40 m from its route), and a scan point beyond that is no
  // sign that the map lost anything. Per scan, the farthest map column
  // (FreeSpaceChecker::map_horizon) in each of coverage_bins azimuth
  // sectors around the sensor is the map's horizon; points with no map
  // support beyond horizon - coverage_margin_m say nothing (not
  // unexplained, not new structure), provided that horizon is at least
  // coverage_min_range_m (shorter than any survey's range worth a map). A
  // hole inside the map (points removed, a missing tile) has map beyond
  // it, or no map around it at all, and is still judged. coverage_bins 0
  // turns it off.
  // Vegetation change is not structural change: new static points within
  // vegetation_radius_voxels of a permeable map voxel (foliage,
  // FreeSpaceSettings::volume_*) are foliage that grew, counted as
  // vegetation and reported (a window with at least vegetation_points of
  // them says "vegetation_change"), never as new structure: foliage grows
  // from foliage, a hedge thickens, a crown fills out. A tree that lost its
  // leaves lets the rays through its permeable voxels, which are never
  // violations. 0 turns it off (every new point is structure).
  int vegetation_radius_voxels = 2;
  std::uint64_t vegetation_points = 50;
  // ...and a window with at least vegetation_rays rays through the fringe
  // of map foliage (FreeSpaceSettings::foliage_fringe: a crown that lost
  // its leaves lets them through) says "vegetation_change" too.
  std::uint32_t vegetation_rays = 10;
  // ...and new static clusters where the map has no foliage near (a hedge
  // planted since the survey) whose returns scatter in depth as foliage's
  // do (NewStructureScatter, new_structure_scatter.hpp): at least
  // scatter_foliage_min_share of their judged points in voxels whose
  // neighbourhood, over the tile's windows, holds at least
  // scatter_foliage_min_points points no thinner than
  // scatter_foliage_min_thickness_m, and standing on ground the map has
  // (a map voxel within scatter_foliage_ground_reach_m below: the survey
  // saw the place, so the map is not what is missing there). A wall or a
  // hoarding returns on its face, as thin as the range noise.
  bool scatter_foliage = true;
  std::uint32_t scatter_foliage_min_points = 12;
  double scatter_foliage_min_thickness_m = 0.012;
  double scatter_foliage_min_share = 0.5;
  double scatter_foliage_ground_reach_m = 2.4;
  std::uint32_t scatter_history_voxels = 4096;  // per tile (bounded memory)
  // Persistent new structure (NewStructureSurface, new_structure_surface.hpp):
  // an unsupported fine voxel hit in at least new_structure_persistent_windows
  // distinct windows of the tile's history (this one included) is static,
  // whatever its scans in this window (at most scatter_history_voxels voxels
  // a tile are remembered). 0: off (min_static_scans alone). 5: a passing
  // car (>= 4 m/s, 4.5 m) holds a voxel for at most four 0.5 s windows.
  std::uint32_t new_structure_persistent_windows = 5;
  // ...nor points whose ray crossed map foliage on its way
  // (FreeSpaceChecker::seen_through_foliage): what a beam reaches through
  // a hedge or a crown it reaches by chance, with probability exp(-sigma
  // L) (Beer-Lambert), and so did the survey's beams; the survey may
  // never have seen the place behind.
  bool behind_foliage_unjudged = true;
  // ...nor points the survey could not have seen (FreeSpaceChecker::
  // hidden_from_survey): no survey viewpoint within its range reaches them,
  // or every line of sight from up to survey_lines viewpoints that do
  // (spread along the survey's path) goes through a mapped surface or
  // foliage first: under a hedge, behind a wall, inside a crown. The
  // viewpoints are those each tile version carries (TileCloud::viewpoints:
  // its survey's, or the recording that rebuilt it), else this map-wide
  // list (mapserver/survey_viewpoints.hpp); without either the map's
  // horizon and the robot's own rays through foliage stand in.
  bool use_survey_viewpoints = true;
  std::shared_ptr<const SurveyViewpoints> survey_viewpoints;
  std::size_t survey_lines = 4;
  // ...and those lines of sight stop at the static surfaces this run has
  // seen where the map has none (in other tiles than the point's), as at a
  // mapped surface: where the map lost points its lines look clear through
  // what stood there (seen_surfaces.hpp).
  bool survey_lines_stop_at_seen_surfaces = true;
  // ...farther than this from the point: nearer, the surface may be the
  // point's own, which a line reaching it at 2 deg runs within a 0.4 m
  // voxel of for its last 11 m.
  double survey_seen_surface_min_distance_m = 10.0;
  // ...and only from viewpoints in front of the steep face a point lies on,
  // where the scan's ring traced one (localizer/ring_trace_faces.hpp): a
  // kerb face seen from the street side was never sampled by a survey
  // beam that came from the sidewalk side, which meets the sidewalk first.
  bool survey_sees_traced_faces_from_front = true;
  RingTraceFaceSettings traced_faces;
  // ...and a point on level ground (nothing of the scan stacked over or
  // under it, localizer/level_places.hpp) only from viewpoints whose beam
  // lands on it under the survey's tilt (survey_attitude_deg): between a
  // far survey's rings the lawn was never sampled (docs/results.md, session 20).
  bool survey_level_places = true;
  LevelPlaceSettings level_places;
  int coverage_bins = 180;
  double coverage_margin_m = 2.0;
  double coverage_min_range_m = 25.0;
  // Pose, not map (explained_by_a_shift): a scan of a tile with >=
  // shift_test_min_misfits points that are not inliers is tested by moving
  // up to shift_test_points of those misfits along the heading in steps of shift_test_step_m up to
  // shift_test_max_m; a shift >= shift_test_min_m that makes >=
  // shift_test_fit_share of them inliers says the pose is off. A window
  // with half its scans of the tile so explained, and >=
  // shift_test_min_misfit_share of its points not inliers, is not judged
  // (a pose error of a metre or more misplaces most of a tile; a strip of
  // removed points leaves most of it fitting).
  std::size_t shift_test_min_misfits = 30;
  double shift_test_min_misfit_share = 0.5;
  std::size_t shift_test_points = 64;
  double shift_test_step_m = 0.2;
  double shift_test_max_m = 3.0;
  double shift_test_min_m = 0.4;
  double shift_test_fit_share = 0.6;
  // Sequential test (see above): S in units of "one window at the broken
  // thresholds"; the tile is condemned at condemn_evidence.
  double condemn_evidence = 2.0;
  double ok_credit = 1.0;  // how much an ok window (strength -1 .. 0) takes back
  // Sequential test per observation, beside the window test above (Wald's
  // SPRT, 1945, in Page's CUSUM form): every ray through the tile is a
  // Bernoulli trial, violating with probability ray_violation_rate_intact
  // on an intact surface and ray_violation_rate_broken on a broken one, and
  // every point a trial of being static and unexplained
  // (point_unexplained_rate_*). A window adds the log-likelihood ratio of
  // its counts, so it weighs as much as its data say, however few (windows
  // below min_points and min_rays included), in nats. Rays and points of one
  // window are not independent (neighbouring beams cross the same voxel, a
  // stray voxel of an intact tile is crossed scan after scan): each count's
  // ratio is divided by Kish's design effect 1 + (n - 1) rho (Kish 1965), so
  // a window's evidence saturates at about 1 / rho trials instead of growing
  // with n. Points come in patches, too: the points of one static voxel
  // (one surface seen scan after scan) are one observation, so the points'
  // design effect is m + (n - m) rho, m the window's points per static voxel
  // (a two-stage cluster sample): two glimpses of 8 points, 3 of them on
  // one stray object, cannot condemn an intact tile. A place is one
  // observation across windows too: a static voxel with unexplained points
  // that the tile's test has already counted (one of its last
  // kObservationPlaces such voxels) is, seen again, as likely under either
  // hypothesis (a stray sign is there next window as surely as a hoarding
  // is), so its points add nothing; only new places are new evidence.
  // The intact rates are upper tails of intact tiles, not means
  // (docs/validity.md, "Where the latency goes"): one intact tile of the
  // suburban tuning world shows 18 % violating rays from afar for 40 s.
  // observation_condemn_llr 0 turns the test off.
  double ray_violation_rate_intact = 0.02;
  double ray_violation_rate_broken = 0.2;
  double ray_correlation = 0.05;
  double point_unexplained_rate_intact = 0.02;
  double point_unexplained_rate_broken = 0.15;
  double point_correlation = 0.02;
  // At most this many nats a window adds or takes back: a glimpse of a
  // stray voxel cannot condemn alone, nor a long clear look clear a tile.
  double observation_window_cap = 4.0;
  // The tile is condemned when the statistic reaches this (e^8: odds of
  // about 3000 to 1 under the model, which the correlation makes optimistic).
  double observation_condemn_llr = 8.0;
  // Violated places (a third sequential test, beside the two above): the
  // map voxels the tile's rays pass through, counted as places across
  // windows as the unexplained points are. A ray violating only voxels the
  // tile's test has already counted (one of its last kObservationPlaces)
  // is, as a counted place seen again, as likely under either hypothesis
  // and leaves the trials; rays through new places are the successes, the
  // violating rays per new place one cluster (Kish's m + (n - m) rho, rho
  // ray_correlation), at their own rates: rays through new places are far
  // rarer on intact tiles than violating rays are (the stray ones repeat),
  // pooled 0.03-0.24 % by rays a window on campus-corrupt-s73's intact
  // tiles, q99 0.5-4.5 %; the intact rate is that upper tail. The broken
  // rate is what a blurred map beside the route shows for the tens of
  // seconds it was missed (3-10 % of hundreds of rays), not the 20-40 % of
  // a tile already condemned. The alternative is spurious or displaced map
  // mass, which leaves the points explained (the wide cells fit them), so
  // the points add nothing here: the joint test's clean points outweigh a
  // blurred tile's few violating rays a window. Damage seen from afar
  // shows new places window after window as the viewpoint moves; an intact
  // tile's stray violations repeat on the same few voxels. The tile is
  // condemned at this many nats; 0 turns the test off. Off by default: at
  // 8 nats it condemned intact tiles beside foliage on unseen worlds
  // (docs/results.md, "Map health on the held-out runs of session 17").
  double violated_place_condemn_llr = 0.0;
  double place_violation_rate_intact = 0.005;
  double place_violation_rate_broken = 0.05;
  // A violated voxel inside a scattering volume the survey saw is no new
  // place: foliage lets a share of the rays through its sparse voxels
  // (Beer-Lambert), the ones too sparse for the volume test and those
  // beyond the fringe rule's 3x3x3 block (FreeSpaceSettings::foliage_fringe)
  // alike, a new voxel per window as the viewpoint moves. The survey's own
  // points say where that is: of the occupied voxels within
  // place_foliage_radius_voxels (Chebyshev) at least place_foliage_min_voxels
  // and place_foliage_min_share are permeable. Displaced map points make a
  // few permeable voxels among many solid ones and stay places. Rays through
  // such voxels only leave the trials (no evidence either way). 0 radius: off.
  int place_foliage_radius_voxels = 2;
  std::uint32_t place_foliage_min_voxels = 2;
  double place_foliage_min_share = 0.25;
  // ...and a ray whose every violating crossing of a tile lies in such
  // foliage is a foliage ray (a vegetation change), not a violating one, in
  // every test: a crown that lost its leaves lets the rays into the shell
  // the survey saw (localizer/survey_foliage_rays.hpp).
  bool survey_foliage_rays_are_vegetation = true;
  // Sub-tile window test (tile_region_test.hpp): the window's rays are also
  // counted per region of a region_grid x region_grid grid of the tile, and
  // the window is as strong as the tile or its most violated region, each
  // region tested at level region_alpha / regions (Bonferroni), region_alpha
  // the tail the tile's violation thresholds stand for. A few square metres
  // of damage in a large tile are diluted by the intact rest's rays in the
  // tile's ratio (docs/results.md, "Session 21: where the latency goes").
  // 1: off (the tile only). 2 (10 m squares of a 20 m tile): on heldout21
  // it cut the latency tail and condemned no tile the tile test did not
  // (docs/results.md, "Session 22: a sub-tile test for small damage").
  int region_grid = 2;
  double region_alpha = 0.01;
  // Consecutive ok windows to trust a broken tile again. Long (10 s): a
  // tile seen broken stays out of the match for the rest of the pass, as a
  // wrongly excluded intact tile costs little and a wrongly re-admitted
  // broken one can pull the match off.
  int clear_after = 20;
  double ok_report_interval_s = 5.0;
  // observed_unix_ms = 1000 * (stamp_s + unix_offset_s): the dataset's start_unix_s.
  double unix_offset_s = 0.0;
  FreeSpaceSettings free_space;

  Status validate() const;
};

// The blurred-map test (TileMismatchSettings::blob_*): is the NDT cell an
// isotropic blob, its thinnest spread >= blob_min_sigma_m and >=
// blob_isotropy times its widest (variances)?
bool is_blob_cell(const NdtTarget::Cell& cell, const TileMismatchSettings& settings);

// The violation ratio's suspect and broken thresholds for a window of
// `rays` rays (TileMismatchSettings::violation_reference_rays).
struct ViolationThresholds {
  double suspect = 0.0;
  double broken = 0.0;
};
ViolationThresholds violation_thresholds(const TileMismatchSettings& settings, std::uint32_t rays);

enum class TileJudgement { kOk = 0, kSuspect, kBroken };
const char* judgement_name(TileJudgement judgement);

// What the map window knows about a tile (MapTargetManager::tile_state).
struct TileMapState {
  enum class Presence { kUnknown, kResident, kAbsent };  // absent: the map has no such tile
  Presence presence = Presence::kUnknown;
  std::int64_t version = 0;
};
using TileMapLookup = std::function<TileMapState(TileKey)>;

struct MismatchScan {
  double stamp_s = 0.0;
  Eigen::Isometry3d T_map_sensor = Eigen::Isometry3d::Identity();  // posterior pose
  const std::vector<Eigen::Vector3f>* points_sensor = nullptr;     // de-skewed, downsampled
  const NdtTarget* target = nullptr;                               // every resident tile, excluded ones included
  double prediction_disagreement_m = 0.0;
  double pose_std_m = 0.0;  // horizontal 1σ of the posterior
};

struct MismatchUpdate {
  std::vector<MismatchReport> reports;  // for the windows this call closed
  std::vector<TileKey> became_broken;   // stop trusting these
  std::vector<TileKey> became_ok;       // trust these again
};

struct MismatchTotals {
  std::size_t scans = 0;
  std::size_t windows_judged = 0;           // tile-windows
  std::size_t windows_unposed = 0;          // ...not judged: the pose disagreed (max_pose_disagreement_m)
  std::size_t windows_shift_explained = 0;  // ...not judged: a shift along the heading fits (pose, not map)
  std::size_t reports = 0;
  std::size_t reports_suspect = 0;
  std::size_t reports_broken = 0;
  std::size_t broken_events = 0;   // ok/suspect -> broken
  std::size_t cleared_events = 0;  // broken -> ok
  double total_s = 0.0;            // time spent in observe()
  double free_space_s = 0.0;       // ...of which ray casting
  double survey_view_s = 0.0;      // ...and lines of sight from the survey's viewpoints
  double max_s = 0.0;
};

class TileMismatchMonitor {
 public:
  // How many counted places a tile's per-observation test remembers (see
  // TileMismatchSettings::point_correlation): several times the voxels of a
  // stray object; a tile that shows more new places than that is changing.
  static constexpr std::size_t kObservationPlaces = 64;

  static Result<std::unique_ptr<TileMismatchMonitor>> create(const TileMismatchSettings& settings, double tile_size_m);
  ~TileMismatchMonitor();

  const TileMismatchSettings& settings() const { return settings_; }

  // Tile lifecycle (from the tile loader; builds the tile's occupancy octree).
  // rebuilt: the version's points are a later recording's than the survey
  // (a repair or an operator's edit, FreeSpaceChecker::TileContent::kLater).
  Status on_tile_loaded(const TileCloud& cloud, bool rebuilt = false);
  void on_tile_unloaded(TileKey key);
  // A tile loaded ahead of the re-plan that will load it: its octree is
  // built now, and on_tile_loaded of the same cloud only puts it in place
  // (FreeSpaceChecker::prepare_tile); dropped when the re-plan does not take it.
  Status on_tile_loaded_ahead(const TileCloud& cloud, bool rebuilt = false);
  void on_tile_dropped_ahead(TileKey key);

  // One scan. Closes the previous window when this scan starts a new one.
  // kInvalidArgument for a missing target/points or non-finite input.
  Result<MismatchUpdate> observe(const MismatchScan& scan, const TileMapLookup& lookup);
  // Closes the open window (end of a run).
  MismatchUpdate finish();

  TileJudgement judgement(TileKey key) const;
  // The tile's sequential-test statistic S (0 for a tile never judged).
  double evidence_sum(TileKey key) const;
  // The tile's per-observation statistic in nats (observation_* settings).
  double observation_evidence(TileKey key) const;
  // The tile's violated-places statistic in nats (violated_place_condemn_llr).
  double place_evidence(TileKey key) const;
  std::vector<TileKey> broken_tiles() const;
  const MismatchTotals& totals() const { return totals_; }

  // The report_uid of a tile's window (exposed for tests and dedupe checks).
  static std::string report_uid(const std::string& robot_id, TileKey key, std::int64_t version,
                                std::int64_t window_index);

 private:
  struct WindowCounts {
    std::uint64_t points = 0, inliers = 0, unexplained = 0;
    std::uint32_t rays = 0, violating_rays = 0, violated_voxels = 0, supported_rays = 0;
    // Every violating crossing: (scan number << 32 | ray, packed OctoMap voxel key).
    std::vector<std::pair<std::uint64_t, std::uint64_t>> violations;
    std::uint64_t unsupported = 0;  // points with no occupied map voxel near (free_space_checker.hpp)
    std::uint64_t no_octree = 0;    // points in a tile without an octree (absent from the map, or loading)
    // Unsupported points by fine voxel and scan number, to tell static new
    // structure from moving objects when the window closes.
    std::vector<std::pair<std::uint64_t, std::uint32_t>> unsupported_voxels;
    std::vector<std::pair<std::uint64_t, std::uint32_t>> no_octree_voxels;
    std::vector<std::pair<std::uint64_t, Eigen::Vector3f>> unsupported_points;  // the same points (scatter_foliage)
    std::uint32_t scans = 0;
    std::uint64_t blob_points = 0;            // points in blob cells (before the scan's depth test)
    std::uint64_t uncovered = 0;              // unsupported points beyond the map's horizon (not judged)
    std::uint64_t hidden_from_survey = 0;     // unsupported points no survey viewpoint saw (not judged)
    std::uint64_t behind_foliage = 0;         // unsupported points seen through map foliage (not judged)
    std::uint32_t permeable_rays = 0;         // rays through volumetric map voxels (foliage)
    std::uint32_t foliage_rays = 0;           // rays through the fringe of map foliage (not violations)
    std::uint32_t shift_explained_scans = 0;  // scans of the tile a shift along the heading fits
    std::array<std::uint32_t, kMaxTileRegions> region_rays{};  // per region (region_grid)
    std::array<std::uint32_t, kMaxTileRegions> region_violating_rays{};
    double disagreement_sum_m = 0.0;
    double pose_std_m = 0.0;
    TileMapState map;
  };
  // The places (packed fine voxel keys) a tile's per-observation test has
  // counted as static unexplained, the oldest overwritten first.
  struct CountedPlaces {
    std::array<std::uint64_t, kObservationPlaces> keys{};
    std::size_t size = 0, next = 0;
    bool contains(std::uint64_t key) const;
    void add(std::uint64_t key);
    void clear() { size = next = 0; }
  };
  struct TileTrack {
    TileJudgement state = TileJudgement::kOk;
    double evidence_sum = 0.0;      // the CUSUM statistic S
    double observation_llr = 0.0;   // the per-observation CUSUM statistic (nats)
    CountedPlaces counted_places;   // what observation_llr has already counted
    double place_llr = 0.0;         // the violated-places CUSUM statistic (nats)
    CountedPlaces violated_places;  // the violated voxels place_llr has already counted
    int ok_windows = 0;
    std::int64_t version = 0;
    std::optional<double> first_seen_s;
    double last_report_s = -1e300;
    NewStructureScatter scatter;  // of the tile's new static points, this version's windows
    NewStructureSurface surface;  // windows each unsupported voxel was hit in, this version's
  };
  // Per point of the current scan: which tile, and what the map said.
  struct PointVerdict {
    TileKey tile;
    std::uint8_t kind = 0;   // 0 out of range, 1 inlier, 2 explained but not an inlier, 3 unexplained
    bool in_blob = false;    // its voxel's cell is a blob (blurred-map test)
    std::uint64_t cell = 0;  // that voxel's packed key (when in_blob)
    Eigen::Vector3f offset = Eigen::Vector3f::Zero();  // from the cell's mean (in_blob)
    Eigen::Vector3f ray = Eigen::Vector3f::Zero();     // unit, sensor to point (in_blob)
    float cell_thinnest_variance = 0.0f;               // the map cell's smallest variance (in_blob)
  };
  // A point of the window in a blob cell, for the scan's thickness test.
  struct BlobHit {
    TileKey tile;
    std::uint64_t cell = 0;
    Eigen::Vector3f offset = Eigen::Vector3f::Zero();
    Eigen::Vector3f ray = Eigen::Vector3f::Zero();
    float cell_thinnest_variance = 0.0f;
    bool operator<(const BlobHit& o) const { return tile != o.tile ? tile < o.tile : cell < o.cell; }
  };
  // One tile's blob cells of the window: how many the scan contradicts
  // (blurred), the points in those, and how many it confirms (permeable).
  struct BlobCellCounts {
    std::uint32_t blurred_cells = 0;
    std::uint64_t blurred_points = 0;
    std::uint32_t near_face_cells = 0;  // thin, but the map lies behind it (blob_needs_map_in_front)
    std::uint32_t permeable_cells = 0;
  };

  TileMismatchMonitor(const TileMismatchSettings& settings, double tile_size_m,
                      std::unique_ptr<FreeSpaceChecker> checker);
  void close_window(MismatchUpdate& update);
  // What a window brings to the per-observation test beyond the places the
  // tile's test has already counted: its points less those of counted
  // places, and of the other static voxels, the unexplained and all points.
  struct NewObservations {
    std::uint64_t points = 0, static_unexplained = 0, static_points = 0;
    std::size_t static_voxels = 0;
  };
  // The window's log-likelihood ratio broken : intact of its rays and
  // new observations (observation_* settings), capped.
  double observation_step(const WindowCounts& w, const NewObservations& fresh) const;
  // What a window's violations bring beyond the tile's counted violated
  // places, and their log-likelihood ratio (violated_place_condemn_llr).
  struct PlaceObservations {
    std::uint32_t trials = 0;          // rays less those violating counted places only
    std::uint32_t new_rays = 0;        // rays violating a new place
    std::uint32_t new_places = 0;      // distinct new violated voxels that count as places
    std::uint32_t foliage_places = 0;  // new violated voxels in the survey's foliage (no places)
    std::uint32_t excused_rays = 0;    // rays whose new violated voxels are all such (out of the trials)
  };
  PlaceObservations violated_places_of(WindowCounts& w, const TileTrack& track);
  double place_step(const PlaceObservations& o) const;
  // Whether a new violated voxel lies in foliage the survey saw (place_foliage_*).
  bool in_survey_foliage(std::uint64_t key) const;
  // A window's strongest symptom, scored 0 at suspect and 1 at broken (see above).
  // `weighted_unsupported`: static_unsupported weighted by range (new_structure_range_weight).
  double strength_of(const WindowCounts& w, std::uint64_t static_unexplained, std::uint64_t static_unsupported,
                     double weighted_unsupported, std::uint32_t static_clusters, const BlobCellCounts& blobs) const;
  // The tile's entries of blob_hits_ (sorted) from `next` on, judged cell by cell; moves `next` past them.
  BlobCellCounts judge_blob_cells(TileKey key, std::size_t& next) const;
  // The map's horizon around the sensor into horizon_m_ (coverage_* settings).
  void compute_horizon(const Eigen::Vector3d& sensor_m);
  bool beyond_horizon(const Eigen::Vector3d& sensor_m, const Eigen::Vector3d& p_m) const;
  // Connected clusters (26-neighbourhood) among static_voxels_ (sorted),
  // each voxel's into static_cluster_of_.
  std::uint32_t count_static_clusters();
  // Adds the window's new static points to the tile's scatter history and
  // drops from static_voxels_ / static_counts_ the clusters that scatter
  // as foliage (scatter_foliage, tile_mismatch_foliage.cpp). Returns
  // their points.
  std::uint64_t drop_scattering_foliage(TileTrack& track, WindowCounts& w);
  TileKey tile_of(const Eigen::Vector3d& p_map_m) const;
  // Do the tile's points of this scan fit the map once moved along the
  // heading (a pose error, not a map error)? Reads verdicts_ of the scan;
  // `misfits` is how many of them in the tile are not inliers.
  bool explained_by_a_shift(const MismatchScan& scan, TileKey key, std::size_t misfits) const;

  const TileMismatchSettings settings_;
  const double tile_size_m_;
  const double region_threshold_scale_;  // bonferroni_threshold_scale of the region test
  std::unique_ptr<FreeSpaceChecker> checker_;

  std::optional<std::int64_t> window_index_;
  double window_end_stamp_s_ = 0.0;
  std::map<TileKey, WindowCounts> window_;
  std::map<TileKey, TileTrack> tracks_;
  MismatchTotals totals_;
  // Scratch reused scan after scan (no allocation in steady state).
  std::vector<PointVerdict> verdicts_;
  std::vector<Eigen::Vector3d> hits_m_;
  std::vector<std::uint32_t> hit_points_;  // index into the scan's points of each of hits_m_
  std::vector<Eigen::Vector3f> normals_;   // per hit: its surface normal where check() casts a ray to it, else zero
  std::vector<std::uint32_t> ray_hits_;    // the hits check() casts rays to (FreeSpaceChecker::select_rays)
  std::vector<float> ray_weights_;         // ...its scratch
  std::vector<FreeSpaceChecker::PointSupport> support_;
  HitVoxelKeys hit_keys_;                           // the hits' checker voxels, sorted once for map_support and check
  std::vector<ViolatedVoxel> violated_;             // check()'s of the scan
  std::vector<std::uint64_t> new_violated_places_;  // per tile-window, reused
  std::vector<std::uint8_t> place_counts_;          // per new violated voxel: whether it is a place
  // (tile, packed NDT voxel key) of the window's points in blob cells,
  // sorted when the window closes to count each tile's different cells.
  std::vector<BlobHit> blob_hits_;
  // This scan's azimuth sectors that hold unsupported points: the horizon's only ones read.
  std::vector<std::uint8_t> horizon_wanted_;
  std::vector<float> horizon_m_;                                          // per azimuth sector, this scan's
  std::vector<std::uint8_t> unjudged_, ask_, foliage_, hidden_;           // per hit: why its absence is no evidence
  RingTraceFaces traced_faces_;                                           // and its scratch
  LevelPlaces level_places_;                                              // and its scratch
  std::vector<Eigen::Vector3f> face_normals_;                             // per hit: the traced face's, else zero
  std::vector<std::uint64_t> window_voxels_;                              // a tile-window's unsupported voxels
  std::vector<std::uint64_t> static_voxels_;                              // per tile-window, reused
  std::vector<std::pair<std::uint64_t, std::uint64_t>> static_counts_;    // per static voxel: points, unexplained
  std::vector<std::uint32_t> static_cluster_of_;                          // per static voxel: its cluster
  std::vector<std::pair<std::uint64_t, Eigen::Vector3f>> static_points_;  // the window's, in static voxels
  std::vector<Eigen::Vector3d> ground_probes_;                            // below each static voxel
  std::vector<FreeSpaceChecker::PointSupport> ground_support_;
  std::vector<std::uint8_t> voxel_verdict_;                  // per static voxel (scatter)
  std::uint64_t scatter_judged_points_ = 0;                  // of the last drop_scattering_foliage call
  double scatter_thickness_m_ = 0.0;                         // ...their mean neighbourhood thickness
  std::vector<std::array<std::uint64_t, 4>> cluster_tally_;  // points: all, judged, scattering, grounded
  std::vector<std::uint64_t> new_places_;                    // per tile-window, reused
  std::vector<std::uint8_t> static_visited_;
  std::vector<std::size_t> cluster_stack_;
  std::uint32_t scan_counter_ = 0;
  // Static voxels with no map point near, of every window so far: they stop
  // the survey's lines of sight (survey_lines_stop_at_seen_surfaces).
  SeenSurfaces seen_surfaces_;
  std::vector<std::uint64_t> seen_pending_;  // of the window being closed
  Eigen::Vector3d last_sensor_m_ = Eigen::Vector3d::Zero();
};

}  // namespace fleetmap
