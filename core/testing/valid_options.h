#ifndef RSP_CORE_TESTING_VALID_OPTIONS_H_
#define RSP_CORE_TESTING_VALID_OPTIONS_H_

#include <gtest/gtest.h>

#include "core/pipeline/pipeline_options.h"

namespace rsp::testing {

// A test's options as the validated type; the test fails when they do not validate.
inline core::ValidPipelineOptions Valid(const core::PipelineOptions& options) {
  core::ValidPipelineOptions valid;
  const core::Status status = core::ValidPipelineOptions::Make(options, &valid);
  EXPECT_TRUE(status.ok()) << status.message();
  return valid;
}

}  // namespace rsp::testing

#endif  // RSP_CORE_TESTING_VALID_OPTIONS_H_
