#ifndef RSP_TESTS_SUPPORT_TEAM_SCENARIO_H_
#define RSP_TESTS_SUPPORT_TEAM_SCENARIO_H_

#include <cmath>

#include "core/sim/scenario.h"

// The worlds team tests drive two robots through.
namespace rsp::testing {

// Case Study One's loop from `ahead` metres along its first leg: a robot that far ahead of one
// starting at the loop's start.
inline core::Scenario Ahead(double ahead) {
  core::Scenario scenario = core::CaseStudyOne();
  const Eigen::Vector2d w0 = scenario.waypoints[0], w1 = scenario.waypoints[1];
  const Eigen::Vector2d first = w0 + ahead * (w1 - w0).normalized();
  scenario.waypoints.push_back(w0);
  scenario.waypoints[0] = first;
  scenario.initial_pose = {first.x(), first.y(), std::atan2((w1 - w0).y(), (w1 - w0).x())};
  return scenario;
}

}  // namespace rsp::testing

#endif  // RSP_TESTS_SUPPORT_TEAM_SCENARIO_H_
