#ifndef RSP_SERVER_SESSION_TRAJECTORY_CODEC_H_
#define RSP_SERVER_SESSION_TRAJECTORY_CODEC_H_

#include <deque>

#include "core/common/state_io.h"
#include "server/session/session_types.h"

// A session's published trajectory in its snapshot, exact to the bit and small: by columns
// (times, x, y, headings, robot ids), each value's bits as an integer and each column as the
// varints of its zigzagged second differences. Consecutive poses 10 ms apart differ little, so
// a second difference keeps few significant bits, and zstd (the snapshot's) takes the rest.
namespace rsp::server {

void PutTrajectory(const std::deque<TimedPose>& trajectory, core::StateWriter* out);
// false when the bytes do not hold a trajectory (the reader then says where).
bool GetTrajectory(core::StateReader* in, std::deque<TimedPose>* trajectory);

}  // namespace rsp::server

#endif  // RSP_SERVER_SESSION_TRAJECTORY_CODEC_H_
