#ifndef RSP_CLIENTS_EVAL_EXTRACTION_SCORE_H_
#define RSP_CLIENTS_EVAL_EXTRACTION_SCORE_H_

#include <vector>

#include "clients/datasets/dataset.h"
#include "core/pipeline/slam_pipeline.h"
#include "core/sensor/measurements.h"

namespace rsp::clients {

struct ExtractionScore {
  int detections = 0;  // Ours.
  int reference = 0;   // The reference detector's.
  int matched = 0;     // Pairs within the radius, one to one.
  double recall = 0.0;
  double precision = 0.0;
  double mean_offset_m = 0.0;                   // Of the matched pairs.
  std::vector<std::vector<bool>> matched_ours;  // Per scan, per detection of ours.
};

// Pairs our detections with a reference detector's, scan by scan, closest first and one to
// one, as points in the sensor frame within match_radius_m. Reference detections farther than
// max_range_m (our configured laser range) are left out.
ExtractionScore ScoreExtraction(const std::vector<core::ObservationSet>& ours,
                                const std::vector<core::ObservationSet>& reference,
                                double match_radius_m, double max_range_m);

// Our tree extraction on a dataset's raw scans, with the session's laser and extractor
// settings, scored against the dataset's reference detections within 0.5 m (the issue's
// criterion). Our detections are kept in *detections, one set per scan.
core::Status ScoreOwnExtraction(const Dataset& dataset, const core::PipelineOptions& options,
                                std::vector<core::ObservationSet>* detections,
                                ExtractionScore* score);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_EVAL_EXTRACTION_SCORE_H_
