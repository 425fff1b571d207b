// SensorMessage ingestion through the session layer: the input is a stream of length-delimited
// SensorMessages, converted as the server converts them and queued into one real session.
#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/stubs/logging.h>

#include <cstddef>
#include <cstdint>

#include "core/eval/experiment.h"
#include "server/api/session_conversion.h"
#include "server/session/session.h"

namespace {

class NullSink : public rsp::server::OutcomeSink {
 public:
  void OnOutcome(const rsp::server::InputOutcome&) override {}
  void OnQueueSpace() override {}
};

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  google::protobuf::SetLogHandler(nullptr);  // Invalid UTF-8 is reported by the parse's result.
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace rsp;
  static const core::ValidPipelineOptions options = [] {
    core::ValidPipelineOptions valid;
    core::ValidPipelineOptions::Make(core::DefaultPipelineOptions(core::CaseStudyOne()), &valid);
    return valid;
  }();
  std::shared_ptr<server::Session> session;
  if (!server::Session::Create("fuzz", options, {{0, 0, 0}, Eigen::Matrix3d::Identity() * 1e-6}, {},
                               &session)
           .ok()) {
    return 0;
  }
  auto sink = std::make_shared<NullSink>();
  google::protobuf::io::CodedInputStream in(data, static_cast<int>(size));
  for (int k = 0; k < 64; ++k) {
    uint32_t length = 0;
    if (!in.ReadVarint32(&length)) break;
    const auto limit = in.PushLimit(static_cast<int>(length));
    v1::SensorMessage message;
    const bool parsed = message.ParseFromCodedStream(&in) && in.ConsumedEntireMessage();
    in.PopLimit(limit);
    if (!parsed) break;
    server::SensorInput input;
    input.rejected = server::FromProto(message, "robot", session->options(), &input);
    input.stream_id = "robot";
    input.sequence = static_cast<uint64_t>(k + 1);
    session->Enqueue(input, sink);
  }
  session->Close();  // Applies everything queued: the filter work happens here.
  return 0;
}
