// One stitched label from its candidate frames, mapping and sampling only what
// the fusion policy keeps.
//
// The reference pipeline maps frame i's whole grid into every candidate frame
// (BevMapper::MapPair), samples it (SampleBev) and fuses the views
// (LabelStitcher::Add): about 40 full-grid maps and samplings per label. Most
// of that is thrown away: a cell of `latest` keeps one sample, of `robust` K.
// BuildLabel gets the same cells from far less work:
//  - per grid row, the columns a candidate can see at all are solved exactly
//    from the row's homography (BevMapper::RowColumnRange);
//  - `latest` visits the candidates from the last one back and maps only the
//    cells no later candidate has covered; `best` and `robust` map every
//    visible cell (they rank densities) but sample only the kept ones;
//  - exposure gains (LabelStitcher's rule, unchanged) are estimated on a
//    lattice of every s-th row and column, s chosen so the lattice keeps about
//    2000 cells (the median of the log ratios needs no more), with
//    min_overlap_cells scaled to the lattice.
// Positions, footprints and samples come from the same functions as the
// reference, so without exposure compensation the label is bit-identical to
// it; with compensation only the gains differ slightly (lattice vs all cells).
#pragma once

#include <cstdint>
#include <vector>

#include "bev/exposure_fit.h"
#include "bev/sampler.h"
#include "bev/sampling_map.h"
#include "bev/stitch.h"
#include "geometry/pose.h"

namespace bipm {

struct LabelCandidate {
  int frame_offset = 0;      // j - i, increasing along the vector
  double time_offset = 0.0;  // seconds from frame i to frame j
  Pose vehicle_j_from_vehicle_i;
  const RawPyramid* pyramid = nullptr;  // frame j; null = unreadable, left out
};

struct LabelBuildStats {
  int64_t cells_mapped = 0;  // raw positions computed (all candidates)
  int64_t samples = 0;       // anti-aliased samples taken
  int lattice_stride = 0;    // exposure-gain lattice step (0 = no compensation)
  ExposureModel exposure;    // the joint photometric fit (when photometric_fit)
};

// The label of frame i from its candidates (the first one is frame i itself,
// the exposure reference). Parallel over grid rows (TBB); deterministic.
StitchResult BuildLabel(const BevMapper& mapper, const std::vector<LabelCandidate>& candidates,
                        const StitchOptions& options, LabelBuildStats* stats = nullptr);

// The lattice step used for a grid of rows x cols cells (>= 1).
int GainLatticeStride(int rows, int cols);

}  // namespace bipm
