// Photometric refinement of the VO poses of a label's views (issue 16).
// The views' alignments are then fused along the window
// (bev/correction_filter.h).
//
// Stereo VO is off by ~0.5-1 % in scale plus small per-frame noise, so a
// view 25 m later lands several cells off. Before fusion each view j > i is
// aligned on the road plane against an anchor that does not drift like a
// chain of pairwise steps: the running estimate of label i on a coarse grid
// (cells refine_cell_factor times the label's), made of frame i's own view
// and the views already refined (nearer in time). The correction is a small
// rigid motion D of label i's road plane (yaw about the centroid of the
// cells used, then a shift) with an exposure gain/bias per view:
//   r(p) = exp(a) * V_j(D p) + b - L_i(p)
// over the textured cells of L_i (gradient above kMinGradient and the
// BEV image noise), Huber loss, coarse to fine (pyramid of the coarse
// grid), Ceres with bicubic interpolation of V_j. V_j is view j sampled at
// its VO pose; corrected, vehicle_j_from_vehicle_i becomes
//   T_vo * vehicle_from_road * D * road_from_vehicle.
// The search is bounded (a share of the VO distance travelled plus a floor);
// a view keeps its VO pose (and is counted) when the road has too little
// texture, the estimate sits on the bound, the cost does not drop or the
// estimate is ill-determined (its standard deviations). Serial over the
// views of one label, deterministic.
#pragma once

#include <string>
#include <vector>

#include "bev/label_builder.h"
#include "bev/sampling_map.h"
#include "core/option_fields.h"
#include "geometry/road_plane.h"

namespace bipm {

struct PoseRefineOptions {
  // Coarse cell = this many label cells. Default 1 (2 halves the time and
  // loses 0.4-1.3 dB more on exact VO, docs/pairs.md).
  int cell_factor = 1;
  // Pyramid levels of the coarse grid (1 = coarse grid only). Default 2.
  int levels = 2;
  // Bound on the shift: this share of the VO distance from frame i plus
  // max_shift_floor metres (room for a VO glitch). Defaults 0.02, 0.15.
  double max_shift_share = 0.02;
  double max_shift_floor = 0.15;
  // Bound on the yaw correction: floor plus per metre travelled (deg). Defaults 0.6, 0.01.
  double max_yaw_floor_deg = 0.6;
  double max_yaw_per_m_deg = 0.01;
  // Compare the views at matched footprints: view j is read, per coarse
  // cell, over the road the running label's value of that cell stands for
  // (where a raw pixel of the views that built it covers more than the cell,
  // that pixel's footprint), instead of over its own, sharper footprint.
  // Seen from far, a cell is blurred along the viewing ray; aligning a sharp
  // near view against it shifts the view (docs/pairs.md, pose refinement).
  // Default true.
  bool match_footprints = true;
  // Both images are compared through a Gaussian of this many coarse cells.
  // Unblurred, each view's alignment was 1-3 cm off, twice as much on
  // realistic VO as on exact VO with the same images: a bias tied to the
  // view's fractional offset from the cells it is sampled on at VO
  // (docs/pairs.md, "The blur and the chain"). 0 = off. Default 1.
  double blur = 1.0;
  // Huber scale, grey levels of [0, 1]. Default 0.04.
  double loss_scale = 0.04;
  // Fewer textured cells than this: keep VO. Default 150.
  int min_cells = 150;
  // Ill-determined beyond these standard deviations: keep VO. Defaults 0.02 m, 0.05 deg.
  double max_shift_stddev = 0.02;
  double max_yaw_stddev_deg = 0.05;
  // A view whose correction runs into its bound has VO off by more than the
  // bound (a glitch): it is left out of the label rather than fused at that
  // VO pose. Default true.
  bool drop_on_bound = true;
  // Fuse the views' alignments along the VO chain (bev/correction_filter.h):
  // a view's correction is its own alignment weighed against the views
  // before and after it, under the VO error one step can add. Default true.
  bool chain = true;
  // That error per step: share of the step, floor (m), yaw (deg). Defaults
  // 0.01, 0.003, 0.03 (the synth's strong level).
  double step_noise_share = 0.01;
  double step_noise_floor = 0.003;
  double step_noise_yaw_deg = 0.03;
  // VO's scale error, estimated along the chain: prior standard deviation
  // and change per step. Defaults 0.01, 0.0001.
  double scale_prior = 0.01;
  double scale_step = 0.0001;
  // An alignment's covariance (Ceres', over cells whose errors are
  // correlated, and blind to its drift along the window) times this.
  // Default 25.
  double measurement_inflation = 25.0;
  // An alignment this far from its prediction (squared Mahalanobis
  // distance) restarts the chain: a VO glitch. Default 16.3 (0.1 %, 3 dof).
  double jump_gate = 16.3;
  // A view that could not be aligned follows the chain (VO's steps from its
  // aligned neighbours) instead of its own VO pose. Default true.
  bool fallback_follows_chain = true;
  // VO that holds: when every view's smoothed correction lies within this
  // squared Mahalanobis distance of zero (its posterior covariance), the
  // whole window keeps VO. On exact VO the corrections are the alignments'
  // own bias, 1-2 cm at the far views and up to ~60 here, yet they cost
  // 0.1-0.3 dB; on realistic VO they reach 800 and more (docs/pairs.md,
  // "VO that holds"). 0 = off. Default 100.
  double vo_gate = 100.0;
  // Keyframes (with chain): a view is aligned once VO has moved it this far
  // (m) from the last aligned view, and the window's last view always; the
  // views between follow the chain (VO's steps, corrected by the smoothed
  // walk). Between views a few decimetres apart VO's own error is a few
  // millimetres, and most of the refinement's time is the alignments. A
  // keyframe that finds VO jumped (a restart of the chain, or its bound) has
  // the views before it aligned after all. 0 = align every view. Default
  // 0.5: every second view of the VO bench (0.33 m apart); at 16 Hz and 8
  // m/s or more every view is a keyframe (docs/pairs.md, "Keyframes").
  double align_spacing = 0.5;
  // A solve whose estimate has sat on its bound for this many successful
  // iterations stops there. It ends on the bound (VO off by more than the
  // bound) and keeps VO either way; on glitch VO such solves, each running
  // into the iteration cap, took half of the solver's iterations. 0 = off.
  // Default 3.
  int bound_patience = 3;
  void Validate() const;
  template <typename V>
  void VisitFields(V&& visit) {
    visit(Field("refine_cell_factor", cell_factor, "Pose refinement: coarse cell in label cells")
              .Range(1, 8));
    visit(Field("refine_levels", levels, "Pose refinement: pyramid levels").Range(1, 4));
    visit(Field("refine_max_shift_share", max_shift_share,
                "Pose refinement: shift bound, share of the distance travelled")
              .Range(0, 0.2));
    visit(Field("refine_max_shift_floor", max_shift_floor, "Pose refinement: shift bound floor (m)")
              .OpenRange(0, 2));
    visit(Field("refine_max_yaw_floor_deg", max_yaw_floor_deg,
                "Pose refinement: yaw bound floor (deg)")
              .OpenRange(0, 5));
    visit(Field("refine_max_yaw_per_m_deg", max_yaw_per_m_deg,
                "Pose refinement: yaw bound per metre travelled (deg)")
              .Range(0, 1));
    visit(Field("refine_match_footprints", match_footprints,
                "Pose refinement: compare the views at the running label's footprint")
              .Flag("--no-refine-match-footprints"));
    visit(Field("refine_blur", blur,
                "Pose refinement: Gaussian both images are compared through (coarse cells)")
              .Range(0, 4));
    visit(Field("refine_loss_scale", loss_scale, "Pose refinement: Huber scale (grey of [0, 1])")
              .OpenRange(0, 1));
    visit(Field("refine_min_cells", min_cells, "Pose refinement: textured cells needed")
              .Range(10, 100000));
    visit(Field("refine_max_shift_stddev", max_shift_stddev,
                "Pose refinement: largest shift std dev accepted (m)")
              .OpenRange(0, 1));
    visit(Field("refine_max_yaw_stddev_deg", max_yaw_stddev_deg,
                "Pose refinement: largest yaw std dev accepted (deg)")
              .OpenRange(0, 5));
    visit(Field("refine_drop_on_bound", drop_on_bound,
                "Pose refinement: leave out a view whose correction reaches its bound")
              .Flag("--no-refine-drop-on-bound"));
    visit(Field("refine_chain", chain,
                "Pose refinement: fuse the alignments along the VO chain (filter and smoother)")
              .Flag("--no-refine-chain"));
    visit(Field("refine_step_noise_share", step_noise_share,
                "Pose refinement: VO error per step, share of the step")
              .OpenRange(0, 0.2));
    visit(Field("refine_step_noise_floor", step_noise_floor,
                "Pose refinement: VO error per step, translation floor (m)")
              .OpenRange(0, 0.5));
    visit(Field("refine_step_noise_yaw_deg", step_noise_yaw_deg,
                "Pose refinement: VO error per step, yaw (deg)")
              .OpenRange(0, 2));
    visit(Field("refine_scale_prior", scale_prior,
                "Pose refinement: VO scale error, prior standard deviation")
              .Range(0, 0.2));
    visit(Field("refine_scale_step", scale_step, "Pose refinement: VO scale error, change per step")
              .Range(0, 0.05));
    visit(Field("refine_measurement_inflation", measurement_inflation,
                "Pose refinement: factor on an alignment's covariance")
              .OpenRange(0, 1000));
    visit(Field("refine_jump_gate", jump_gate,
                "Pose refinement: squared Mahalanobis distance that restarts the chain")
              .OpenRange(0, 1e6));
    visit(Field("refine_fallback_follows_chain", fallback_follows_chain,
                "Pose refinement: a view that keeps VO follows the chain's steps")
              .Flag("--no-refine-fallback-follows-chain"));
    visit(Field("refine_vo_gate", vo_gate,
                "Pose refinement: the window keeps VO when every smoothed correction is within "
                "this squared Mahalanobis distance of zero (0 = off)")
              .Range(0, 1e6));
    visit(Field("refine_align_spacing", align_spacing,
                "Pose refinement: align a view once VO has moved this far (m) from the last "
                "aligned one; those between follow the chain (0 = every view)")
              .Range(0, 20));
    visit(Field("refine_bound_patience", bound_patience,
                "Pose refinement: stop a solve after this many iterations on its bound (0 = off)")
              .Range(0, 100));
  }
};

// The correction of one view (the anchor, frame i, has none).
struct ViewCorrection {
  int frame_offset = 0;
  bool refined = false;   // false: kept its VO pose (fallback non-empty) or followed
  bool followed = false;  // between keyframes (align_spacing): placed by the chain, not aligned
  bool dropped = false;   // left out of the label (on the bound, drop_on_bound)
  std::string fallback;
  double shift = 0.0;                           // |shift| at the centroid of the cells used (m)
  double yaw = 0.0;                             // radians
  double max_shift = 0.0, max_yaw = 0.0;        // the bounds it was solved under
  double initial_cost = 0.0, final_cost = 0.0;  // per cell, finest level
  int cells = 0;
  int iterations = 0;  // the solver's, all levels
};

struct PoseRefineStats {
  std::vector<ViewCorrection> views;  // views 1.. of the label
  int refined = 0;
  int followed = 0;                          // between keyframes, placed by the chain
  int fallbacks = 0;                         // not refined, dropped ones included
  int dropped = 0;                           // of them, left out of the label (pyramid set to null)
  double mean_shift = 0.0, max_shift = 0.0;  // over refined views (m)
  double max_yaw = 0.0;                      // radians
  double mean_final_cost = 0.0;              // per cell, over refined views
  // The largest squared Mahalanobis distance of a view's smoothed correction
  // from zero, and whether the window kept VO for it (vo_gate).
  double significance = 0.0;
  bool kept_vo = false;
};

// The coarse grid of a label grid.
BevGrid RefineGrid(const BevGrid& label_grid, const PoseRefineOptions& options);

// vehicle_j_from_vehicle_i moved by the road-plane motion p -> R(yaw) p + t
// (road frame of i).
Pose ApplyRoadCorrection(const Pose& vehicle_j_from_vehicle_i, const RoadPlane& plane, double yaw,
                         double tx, double ty);

// Refines candidates[1..] in place; candidates[0] (frame i) is the anchor.
// A view dropped on its bound gets a null pyramid (the builder skips it).
// coarse: a mapper of RefineGrid(label grid) with the label's camera, plane
// and sampling options.
PoseRefineStats RefineViewPoses(const BevMapper& coarse, std::vector<LabelCandidate>* candidates,
                                const PoseRefineOptions& options);

}  // namespace bipm
