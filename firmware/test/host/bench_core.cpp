// Throughput of the firmware core on the host: frame parsing and InterfaceState encoding.
//   bench_core STREAM_FILE SECONDS   ->  "parse_frames_per_s N", "parse_mb_per_s X", "encode_per_s N"
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <vector>

#include "teleimpedance/frame_codec.h"
#include "teleimpedance_msgs/InterfaceState.h"

using Clock = std::chrono::steady_clock;

static uint64_t g_frames = 0;

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: bench_core STREAM_FILE SECONDS\n");
    return 2;
  }
  std::ifstream in(argv[1], std::ios::binary);
  const std::vector<uint8_t> stream((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const double seconds = std::atof(argv[2]);
  teleimpedance::FrameParser parser(512, 0);
  parser.setHandler([](void*, uint16_t, const uint8_t*, size_t) { ++g_frames; }, nullptr);
  uint64_t bytes = 0;
  auto t0 = Clock::now();
  double dt = 0.0;
  while (dt < seconds) {
    for (size_t pos = 0; pos < stream.size(); pos += 1024) {
      const size_t n = stream.size() - pos < 1024 ? stream.size() - pos : 1024;
      parser.feed(stream.data() + pos, n, 0);
    }
    bytes += stream.size();
    dt = std::chrono::duration<double>(Clock::now() - t0).count();
  }
  std::printf("parse_frames_per_s %.0f\nparse_mb_per_s %.1f\n", g_frames / dt, bytes / dt / 1e6);

  teleimpedance_msgs::InterfaceState msg;
  msg.header.frame_id = "m5";
  uint8_t buf[128];
  uint64_t n = 0;
  size_t written = 0;
  uint64_t check = 0;
  t0 = Clock::now();
  dt = 0.0;
  while (dt < seconds) {
    for (int i = 0; i < 10000; ++i) {
      msg.seq = static_cast<uint32_t>(n++);
      msg.fsr_translational = static_cast<uint16_t>(n & 0xFFF);
      rosmsg::encode(msg, buf, sizeof(buf), &written);
      check += buf[written - 5];
    }
    dt = std::chrono::duration<double>(Clock::now() - t0).count();
  }
  std::printf("encode_per_s %.0f\nchecksum %llu\n", n / dt, static_cast<unsigned long long>(check));
  return 0;
}
