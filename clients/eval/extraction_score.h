#ifndef RSP_CLIENTS_EVAL_EXTRACTION_SCORE_H_
#define RSP_CLIENTS_EVAL_EXTRACTION_SCORE_H_

#include <vector>

#include "core/sensor/measurements.h"

namespace rsp::clients {

struct ExtractionScore {
  int detections = 0;  // Ours.
  int reference = 0;   // The reference detector's.
  int matched = 0;     // Pairs within the radius, one to one.
  double recall = 0.0;
  double precision = 0.0;
  double mean_offset_m = 0.0;  // Of the matched pairs.
};

// Pairs our detections with a reference detector's, scan by scan, closest first and one to
// one, as points in the sensor frame within match_radius_m. Reference detections farther than
// max_range_m (our configured laser range) are left out.
ExtractionScore ScoreExtraction(const std::vector<core::ObservationSet>& ours,
                                const std::vector<core::ObservationSet>& reference,
                                double match_radius_m, double max_range_m);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_EVAL_EXTRACTION_SCORE_H_
