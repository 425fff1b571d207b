# rsp_core: the SLAM pipeline. Depends on Eigen, Boost headers and Ceres (the smoother); no gRPC,
# no protobuf.
add_library(rsp_core
  association/associations.cc
  eval/experiment.cc
  eval/metrics.cc
  filter/ekf_slam.cc
  filter/compressed_ekf.cc
  filter/fastslam2.cc
  filter/landmark_catalog.cc
  filter/localization_filter.cc
  filter/mpf_slam.cc
  filter/noise_distribution.cc
  filter/particles.cc
  filter/random.cc
  filter/slam_filter.cc
  common/landmark_grid.cc
  common/rigid_fit.cc
  map/double_landmarks.cc
  map/map_maintenance.cc
  map/constellation.cc
  map/relocalizer.cc
  map/revisit_recognizer.cc
  map/starting_map.cc
  motion/calibration.cc
  motion/motion_models.cc
  observation/range_bearing_model.cc
  pipeline/consistency_monitor.cc
  pipeline/pipeline_options.cc
  pipeline/pipeline_stages.cc
  pipeline/slam_pipeline.cc
  pipeline/team_pipeline.cc
  sensor/cylinder_extractor.cc
  sensor/extractors.cc
  sensor/laser_options.cc
  sensor/odometry_tracker.cc
  sensor/reflector_extractor.cc
  sim/scenario.cc
  sim/simulator.cc
  sim/world.cc
  smoother/pose_graph.cc
  smoother/smoother_slam.cc
)
target_include_directories(rsp_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rsp_core PUBLIC Eigen3::Eigen Boost::headers Threads::Threads PRIVATE Ceres::ceres)
rsp_set_warnings(rsp_core)

# Unit tests, beside the code they test.
add_executable(rsp_core_tests
  association/associations_test.cc
  map/revisit_recognizer_test.cc
  eval/metrics_test.cc
  filter/ekf_slam_test.cc
  filter/fastslam2_test.cc
  filter/mpf_slam_test.cc
  filter/noise_distribution_test.cc
  filter/particle_filters_test.cc
  filter/particles_test.cc
  filter/slam_filter_test.cc
  filter/persistent_map_test.cc
  common/landmark_grid_test.cc
  map/double_landmarks_test.cc
  map/map_maintenance_test.cc
  motion/calibration_test.cc
  motion/motion_models_test.cc
  observation/range_bearing_model_test.cc
  pipeline/calibration_test.cc
  pipeline/consistency_monitor_test.cc
  pipeline/localization_test.cc
  pipeline/slam_pipeline_test.cc
  pipeline/team_pipeline_test.cc
  sensor/cylinder_extractor_test.cc
  sensor/odometry_tracker_test.cc
  smoother/smoother_slam_test.cc
  sensor/reflector_extractor_test.cc
  sim/simulator_test.cc
)
target_link_libraries(rsp_core_tests PRIVATE rsp_core GTest::gtest_main GTest::gmock)
rsp_set_warnings(rsp_core_tests)
gtest_discover_tests(rsp_core_tests DISCOVERY_TIMEOUT 60)

# The compressed EKF's, on their own: its global update runs on a second thread, so the
# ThreadSanitizer stage (scripts/test.sh) builds and runs these without the rest.
add_executable(rsp_compressed_ekf_tests filter/compressed_ekf_test.cc)
target_link_libraries(rsp_compressed_ekf_tests PRIVATE rsp_core GTest::gtest_main)
rsp_set_warnings(rsp_compressed_ekf_tests)
gtest_discover_tests(rsp_compressed_ekf_tests DISCOVERY_TIMEOUT 60)
