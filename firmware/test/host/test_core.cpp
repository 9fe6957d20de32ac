// Unit tests of the portable firmware core, compiled with g++ on the host (tests/test_firmware_core.py).
//
//   test_core [--vectors FILE] [FILTER]
//
// FILE holds the shared frame vectors, one per line, converted from tests/data/*.json by the
// Python test:  "encode ID PAYLOAD_HEX FRAME_HEX", "invalid FRAME_HEX" (must yield no frame),
// "stream STREAM_HEX ID:PAYLOAD_HEX;..." and "roundtrip pkg/Type PAYLOAD_HEX" (decodes with the
// generated code and re-encodes to the same bytes); "-" for an empty payload or no frame.
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "fake_hardware.h"
#include "minitest.h"
#include "rosserial_msgs/Log.h"
#include "rosserial_msgs/TopicInfo.h"
#include "std_msgs/Float32.h"
#include "std_msgs/Time.h"
#include "teleimpedance/console.h"
#include "teleimpedance/device.h"
#include "teleimpedance/handle_ui.h"
#include "teleimpedance/frame_codec.h"
#include "teleimpedance/fsr_filter.h"
#include "teleimpedance/haptic.h"
#include "teleimpedance/scaling.h"
#include "teleimpedance/session.h"
#include "teleimpedance/ui.h"
#include "teleimpedance_msgs/InterfaceState.h"

using namespace teleimpedance;
using Bytes = std::vector<uint8_t>;

static Bytes hex(const std::string& text) {
  Bytes out;
  std::string digits;
  for (char c : text)
    if (std::isxdigit(static_cast<unsigned char>(c))) digits += c;
  for (size_t i = 0; i + 1 < digits.size(); i += 2)
    out.push_back(static_cast<uint8_t>(std::stoul(digits.substr(i, 2), nullptr, 16)));
  return out;
}

static Bytes frame(uint16_t id, const Bytes& payload) {
  Bytes out(payload.size() + kFrameOverhead);
  const size_t n = encodeFrame(id, payload.data(), payload.size(), out.data(), out.size());
  out.resize(n);
  return out;
}

template <typename Msg>
static Bytes encoded(const Msg& msg) {
  Bytes out(msg.serializedSize());
  size_t n = 0;
  rosmsg::encode(msg, out.data(), out.size(), &n);
  out.resize(n);
  return out;
}

struct Collector {
  std::vector<Frame> frames;
  static void handler(void* self, uint16_t id, const uint8_t* p, size_t n) {
    static_cast<Collector*>(self)->frames.push_back(Frame{id, Bytes(p, p + n)});
  }
};

static std::vector<Frame> parseAll(const Bytes& stream, bool bytewise, FrameParser* out = nullptr) {
  FrameParser local;
  FrameParser& parser = out ? *out : local;
  Collector c;
  parser.setHandler(&Collector::handler, &c);
  if (bytewise) {
    for (uint8_t b : stream) parser.feed(&b, 1, 0);
  } else {
    parser.feed(stream.data(), stream.size(), 0);
  }
  return c.frames;
}

// ------------------------------------------------------------------------- frame codec

TEST(codec_worked_examples) {
  CHECK(frame(0, {}) == hex("ff fe 00 00 ff 00 00 ff"));           // request topics
  CHECK(frame(11, {}) == hex("ff fe 00 00 ff 0b 00 f4"));          // tx-stop
  CHECK(frame(10, Bytes(8, 0)) == hex("ff fe 08 00 f7 0a 00 0000000000000000 f5"));
  const std::string text = "seq=0 t=504273246 ";
  Bytes payload = {0x12, 0, 0, 0};
  payload.insert(payload.end(), text.begin(), text.end());
  Bytes expected = hex("ff fe 16 00 e9 7d 00");
  expected.insert(expected.end(), payload.begin(), payload.end());
  expected.push_back(0xf8);
  const Bytes f = frame(125, payload);
  CHECK(f == expected);
  CHECK(f.size() == payload.size() + 8);
  CHECK(f[2] == 0x16 && f[4] == 0xe9 && f[5] == 0x7d && f.back() == 0xf8);
}

TEST(codec_topic_info_announce_matches_wire_example) {
  rosserial_msgs::TopicInfo info;
  info.topic_id = 125;
  info.topic_name = "chatter";
  info.message_type = "std_msgs/String";
  info.md5sum = "992ce8a1687cec8c8bd883ec73ca41d1";
  info.buffer_size = 512;
  Bytes expected = hex("ff fe 48 00 b7 00 00 7d 00 07000000");
  const std::string tail1 = "chatter";
  expected.insert(expected.end(), tail1.begin(), tail1.end());
  Bytes b = hex("0f000000");
  expected.insert(expected.end(), b.begin(), b.end());
  const std::string tail2 = "std_msgs/String";
  expected.insert(expected.end(), tail2.begin(), tail2.end());
  b = hex("20000000");
  expected.insert(expected.end(), b.begin(), b.end());
  const std::string tail3 = "992ce8a1687cec8c8bd883ec73ca41d1";
  expected.insert(expected.end(), tail3.begin(), tail3.end());
  b = hex("00020000 23");
  expected.insert(expected.end(), b.begin(), b.end());
  CHECK(frame(0, encoded(info)) == expected);
}

TEST(codec_encode_refuses_what_does_not_fit) {
  uint8_t out[16];
  const uint8_t payload[9] = {};
  CHECK_EQ(encodeFrame(100, payload, 8, out, sizeof(out)), 16u);
  CHECK_EQ(encodeFrame(100, payload, 9, out, sizeof(out)), 0u);
  CHECK_EQ(encodeFrame(100, payload, 0, out, 7), 0u);
}

TEST(codec_parses_split_and_joined_frames) {
  Bytes stream;
  std::vector<Bytes> payloads = {{}, {1, 2, 3}, Bytes(200, 0xFF), {0xFF, 0xFE, 0x00}};
  for (size_t i = 0; i < payloads.size(); ++i) {
    const Bytes f = frame(static_cast<uint16_t>(100 + i), payloads[i]);
    stream.insert(stream.end(), f.begin(), f.end());
  }
  for (bool bytewise : {false, true}) {
    const auto frames = parseAll(stream, bytewise);
    CHECK_EQ(frames.size(), payloads.size());
    for (size_t i = 0; i < frames.size() && i < payloads.size(); ++i) {
      CHECK_EQ(frames[i].id, 100 + i);
      CHECK(frames[i].payload == payloads[i]);
    }
  }
  // every split point of a two-frame stream
  for (size_t cut = 0; cut <= stream.size(); ++cut) {
    FrameParser parser;
    Collector c;
    parser.setHandler(&Collector::handler, &c);
    parser.feed(stream.data(), cut, 0);
    parser.feed(stream.data() + cut, stream.size() - cut, 0);
    CHECK_EQ(c.frames.size(), payloads.size());
  }
}

TEST(codec_counts_and_skips_bad_frames) {
  const Bytes good = frame(100, {7, 8, 9});
  Bytes bad_sum = good;
  bad_sum.back() ^= 0x01;
  Bytes bad_len = good;
  bad_len[4] ^= 0x10;
  Bytes bad_version = good;
  bad_version[1] = 0xFD;
  Bytes stream = {0x00, 0x11, 0x22};  // garbage
  for (const Bytes* b : std::vector<const Bytes*>{&bad_sum, &good, &bad_len, &good, &bad_version, &good}) {
    stream.insert(stream.end(), b->begin(), b->end());
  }
  FrameParser parser;
  const auto frames = parseAll(stream, false, &parser);
  CHECK_EQ(frames.size(), 3u);
  CHECK_EQ(parser.stats().frames, 3u);
  CHECK_EQ(parser.stats().bad_checksum, 1u);
  CHECK_EQ(parser.stats().bad_length_checksum, 1u);
  CHECK_EQ(parser.stats().bad_version, 1u);
  CHECK(parser.stats().garbage_bytes >= 3u);
}

TEST(codec_rescans_inside_a_failed_frame) {
  // A truncated frame header whose length swallows the next, valid frame: the checksum fails and
  // the parser must find the valid frame inside the bytes it already consumed.
  const Bytes good = frame(101, {1, 2, 3, 4});
  Bytes stream = hex("ff fe 10 00 ef 64 00 aa bb");  // declares 16 bytes, gives 2
  stream.insert(stream.end(), good.begin(), good.end());
  stream.insert(stream.end(), 10, 0x00);  // pad so that the bogus frame completes
  for (bool bytewise : {false, true}) {
    const auto frames = parseAll(stream, bytewise);
    CHECK_EQ(frames.size(), 1u);
    if (!frames.empty()) CHECK_EQ(frames[0].id, 101);
  }
  // ff ff fe ...: the second 0xFF starts the real frame
  Bytes doubled = {0xFF};
  doubled.insert(doubled.end(), good.begin(), good.end());
  CHECK_EQ(parseAll(doubled, false).size(), 1u);
}

TEST(codec_rejects_oversized_length_without_overflow) {
  FrameParser parser(64, 0);
  Collector c;
  parser.setHandler(&Collector::handler, &c);
  const Bytes big = frame(100, Bytes(100, 0x55));
  const Bytes good = frame(100, Bytes(64, 0x66));
  parser.feed(big.data(), big.size(), 0);
  parser.feed(good.data(), good.size(), 0);
  CHECK_EQ(parser.stats().oversized, 1u);
  CHECK_EQ(c.frames.size(), 1u);
  CHECK(parser.pending() == 0);
  // the 16-bit maximum is rejected at once, long before 65535 bytes arrive
  FrameParser p2;
  const Bytes huge_header = hex("ff fe ff ff 01 64 00");
  p2.feed(huge_header.data(), huge_header.size(), 0);
  CHECK_EQ(p2.stats().oversized, 1u);
  CHECK(p2.pending() == 0);
}

TEST(codec_per_frame_timeout_drops_a_stalled_frame) {
  FrameParser parser(512, 250);
  Collector c;
  parser.setHandler(&Collector::handler, &c);
  const Bytes good = frame(100, {1, 2, 3});
  parser.feed(good.data(), 5, 0);  // header only
  parser.poll(200);
  CHECK_EQ(parser.stats().timeouts, 0u);
  parser.feed(good.data() + 5, good.size() - 5, 240);  // completes in time
  CHECK_EQ(c.frames.size(), 1u);
  parser.feed(good.data(), 5, 1000);
  parser.poll(1300);
  CHECK_EQ(parser.stats().timeouts, 1u);
  CHECK(parser.pending() == 0);
  parser.feed(good.data(), good.size(), 1301);  // the next complete frame is fine
  CHECK_EQ(c.frames.size(), 2u);
}

TEST(codec_fuzz_never_overflows_and_delivers_every_valid_frame) {
  std::mt19937 rng(12345);
  auto byte = [&]() { return static_cast<uint8_t>(rng() & 0xFF); };
  // (1) pure random bytes with many 0xFF: no crash, bounded buffer, consistent counters
  {
    FrameParser parser(512, 0);
    Collector c;
    parser.setHandler(&Collector::handler, &c);
    Bytes chunk(997);
    for (int round = 0; round < 100; ++round) {
      for (auto& b : chunk) b = (rng() % 4 == 0) ? 0xFF : byte();
      parser.feed(chunk.data(), chunk.size(), 0);
      CHECK(parser.pending() <= FrameParser::kMaxPayload + kFrameOverhead);
    }
    CHECK_EQ(parser.stats().frames, c.frames.size());
  }
  // (2) valid frames mixed with corruption that cannot pass a checksum by chance: garbage without
  // 0xFF, oversized lengths, bad length checksums, wrong versions. Every valid frame arrives.
  {
    FrameParser parser(256, 0);
    Collector c;
    parser.setHandler(&Collector::handler, &c);
    std::vector<Frame> sent;
    Bytes stream;
    uint32_t bad = 0;
    for (int i = 0; i < 20000; ++i) {
      const int kind = static_cast<int>(rng() % 5);
      if (kind == 0) {
        Bytes junk(rng() % 20);
        for (auto& b : junk) b = static_cast<uint8_t>(byte() % 0xFF);
        stream.insert(stream.end(), junk.begin(), junk.end());
      } else if (kind == 1) {
        const uint16_t n = static_cast<uint16_t>(257 + rng() % 60000);
        const uint8_t lo = n & 0xFF, hi = n >> 8;
        Bytes h = {0xFF, 0xFE, lo, hi, static_cast<uint8_t>(255 - ((lo + hi) % 256)), 100, 0};
        stream.insert(stream.end(), h.begin(), h.end());
        ++bad;
      } else if (kind == 2) {
        Bytes h = {0xFF, 0xFE, 3, 0, 0x00, 100, 0, 1, 2, 3, 0};
        stream.insert(stream.end(), h.begin(), h.end());
        ++bad;
      } else {
        Bytes payload(rng() % 256);
        for (auto& b : payload) b = byte();
        const uint16_t id = static_cast<uint16_t>(100 + rng() % 50);
        const Bytes f = frame(id, payload);
        stream.insert(stream.end(), f.begin(), f.end());
        sent.push_back(Frame{id, payload});
      }
    }
    size_t pos = 0;
    while (pos < stream.size()) {  // random chunking
      const size_t n = std::min<size_t>(stream.size() - pos, 1 + rng() % 300);
      parser.feed(stream.data() + pos, n, 0);
      pos += n;
    }
    CHECK_EQ(c.frames.size(), sent.size());
    bool same = c.frames.size() == sent.size();
    for (size_t i = 0; same && i < sent.size(); ++i)
      same = c.frames[i].id == sent[i].id && c.frames[i].payload == sent[i].payload;
    CHECK(same);
    CHECK_EQ(parser.stats().oversized + parser.stats().bad_length_checksum, bad);
  }
}

// ------------------------------------------------------------------------- messages

TEST(messages_interface_state_layout) {
  teleimpedance_msgs::InterfaceState s;
  s.header.seq = 1;
  s.header.stamp.sec = 2;
  s.header.stamp.nsec = 3;
  s.header.frame_id = "ab";
  s.fsr_translational = 0x0102;
  s.fsr_rotational = 0x0FFF;
  s.scaling = 0.5f;
  s.teleop_enabled = true;
  s.gripper_closed = false;
  s.seq = 0x01020304;
  s.battery = 4.0f;
  const Bytes expected = hex(
      "01000000 02000000 03000000 02000000 6162 0201 ff0f 0000003f 01 00 04030201 00008040");
  CHECK(encoded(s) == expected);
  CHECK_EQ(s.serializedSize(), expected.size());
  teleimpedance_msgs::InterfaceState back;
  CHECK(rosmsg::decode(back, expected.data(), expected.size()));
  CHECK(back.header.frame_id.equals("ab"));
  CHECK_EQ(back.fsr_rotational, 0x0FFF);
  CHECK(back.teleop_enabled);
  // short and long payloads are refused
  CHECK(!rosmsg::decode(back, expected.data(), expected.size() - 1));
  Bytes longer = expected;
  longer.push_back(0);
  CHECK(!rosmsg::decode(back, longer.data(), longer.size()));
  // a string length beyond the buffer is refused, not read
  Bytes lying = expected;
  lying[12] = 0xFF;
  CHECK(!rosmsg::decode(back, lying.data(), lying.size()));
  // encode checks the capacity before writing
  uint8_t small[20];
  std::memset(small, 0xAA, sizeof(small));
  size_t n = 0;
  CHECK(!rosmsg::encode(s, small, sizeof(small), &n));
  CHECK(small[0] == 0xAA);
}

// ------------------------------------------------------------------------- session

struct SessionRig : DeviceListener {
  FakeHardware hw;
  SharedState shared;
  DeviceConfig config;
  InterfaceDevice device;
  std::string unconfigured;
  SessionRig() : device(hw, shared, config) { device.setListener(this); }
  void onUnconfigured(const char* reason) override { unconfigured += reason; }
  void run(uint32_t ms, uint32_t step = 1) {
    for (uint32_t t = 0; t < ms; t += step) {
      hw.now += step;
      device.step();
    }
  }
  void requestTopics() { hw.send(kIdPublisher, {}); }
  void replyTime(uint32_t sec, uint32_t nsec) {
    std_msgs::Time t;
    t.data.sec = sec;
    t.data.nsec = nsec;
    hw.send(kIdTime, encoded(t));
  }
};

static size_t countId(const std::vector<Frame>& frames, uint16_t id) {
  size_t n = 0;
  for (const auto& f : frames) n += f.id == id;
  return n;
}

TEST(session_negotiation_announces_topics) {
  SessionRig rig;
  rig.run(5);
  CHECK(rig.hw.up);
  CHECK(rig.hw.takeFrames().empty());  // silent until the host asks
  CHECK(!rig.device.session().configured());
  rig.requestTopics();
  rig.run(1);
  const auto frames = rig.hw.takeFrames();
  CHECK(rig.device.session().configured());
  CHECK(frames.size() >= 3);
  if (frames.size() < 3) return;
  CHECK_EQ(frames[0].id, kIdTime);
  CHECK_EQ(frames[0].payload.size(), 8u);
  rosserial_msgs::TopicInfo pub, sub;
  CHECK_EQ(frames[1].id, kIdPublisher);
  CHECK(rosmsg::decode(pub, frames[1].payload.data(), frames[1].payload.size()));
  CHECK_EQ(pub.topic_id, 125);
  CHECK(pub.topic_name.equals("interface/state"));
  CHECK(pub.message_type.equals("teleimpedance_msgs/InterfaceState"));
  CHECK(pub.md5sum.equals(teleimpedance_msgs::InterfaceState::kMd5));
  CHECK_EQ(pub.buffer_size, 512);
  CHECK_EQ(frames[2].id, kIdSubscriber);
  CHECK(rosmsg::decode(sub, frames[2].payload.data(), frames[2].payload.size()));
  CHECK_EQ(sub.topic_id, 100);
  CHECK(sub.topic_name.equals("interface/haptic"));
  CHECK(sub.message_type.equals("std_msgs/Float32"));
  CHECK(sub.md5sum.equals("73fcbf46b49191e672908e50842a83d4"));
  CHECK_EQ(sub.buffer_size, 512);
}

TEST(session_publishes_state_at_100_hz_once_configured) {
  SessionRig rig;
  rig.shared.setInputs(InterfaceInputs{1234, 4095, 0.25f, true, true, 3.9f});
  rig.run(200);
  CHECK_EQ(countId(rig.hw.takeFrames(), 125), 0u);  // nothing before configuration
  rig.requestTopics();
  rig.run(1000);
  const auto frames = rig.hw.takeFrames();
  const size_t n = countId(frames, 125);
  CHECK(n >= 99 && n <= 101);
  uint32_t expect_seq = 0;
  bool ok = true;
  for (const auto& f : frames) {
    if (f.id != 125) continue;
    teleimpedance_msgs::InterfaceState s;
    ok = ok && rosmsg::decode(s, f.payload.data(), f.payload.size());
    ok = ok && s.seq == expect_seq++ && s.fsr_translational == 1234 && s.fsr_rotational == 4095 &&
         s.scaling == 0.25f && s.teleop_enabled && s.gripper_closed && s.battery == 3.9f &&
         s.header.frame_id.equals("m5");
  }
  CHECK(ok);
}

TEST(session_time_sync_offsets_by_half_the_round_trip) {
  SessionRig rig;
  rig.run(1);
  rig.requestTopics();
  rig.run(1);  // the device asks for the time now
  rig.hw.takeFrames();
  CHECK(!rig.device.session().synced());
  CHECK_EQ(rig.device.session().now().sec, 0u);
  rig.run(9);  // 10 ms round trip
  rig.replyTime(100, 500000000);
  rig.run(1);
  CHECK(rig.device.session().synced());
  const rosmsg::Time t = rig.device.session().now();
  // host time + RTT/2 (5 ms, give or take the 1 ms step)
  const double secs = t.sec + t.nsec * 1e-9;
  CHECK_NEAR(secs, 100.5 + 0.005, 0.0015);
  rig.run(1000);
  const rosmsg::Time t2 = rig.device.session().now();
  CHECK_NEAR((t2.sec + t2.nsec * 1e-9) - secs, 1.0, 1e-6);
  // and the stamps of the published states follow it
  teleimpedance_msgs::InterfaceState last = rig.device.lastState();
  CHECK_NEAR(last.header.stamp.sec + last.header.stamp.nsec * 1e-9, 101.505, 0.02);
}

TEST(session_requests_time_every_2500_ms_and_unconfigures_after_11_s) {
  SessionRig rig;
  rig.run(1);
  rig.requestTopics();
  rig.run(1);
  rig.hw.takeFrames();
  rig.run(2500 * 4);
  CHECK_EQ(countId(rig.hw.takeFrames(), kIdTime), 4u);
  CHECK(rig.device.session().configured());
  rig.run(1000);
  CHECK(rig.device.session().configured());  // exactly 11 s: still configured
  rig.run(1);  // more than 11 s since the topic request without a reply
  CHECK(!rig.device.session().configured());
  CHECK(rig.unconfigured == "sync_timeout");
  CHECK_EQ(rig.device.session().stats().sync_lost, 1u);
  rig.hw.takeFrames();
  rig.run(100);
  CHECK_EQ(countId(rig.hw.takeFrames(), 125), 0u);  // silent until the next request
  rig.requestTopics();
  rig.run(1);
  CHECK(rig.device.session().configured());
}

TEST(session_time_replies_keep_it_configured) {
  SessionRig rig;
  rig.run(1);
  rig.requestTopics();
  for (int i = 0; i < 8; ++i) {  // 20 s, answering each request
    rig.run(2500);
    rig.replyTime(1000 + i, 0);
  }
  rig.run(1);
  CHECK(rig.device.session().configured());
  CHECK(rig.device.session().stats().time_syncs >= 8u);
}

TEST(session_tx_stop_unconfigures) {
  SessionRig rig;
  rig.run(1);
  rig.requestTopics();
  rig.run(50);
  rig.hw.send(kIdTxStop, {});
  rig.run(1);
  CHECK(!rig.device.session().configured());
  CHECK(rig.unconfigured == "tx_stop");
  rig.hw.send(kIdTxStop, {});  // a second one while unconfigured: no new event
  rig.run(1);
  CHECK(rig.unconfigured == "tx_stop");
  CHECK_EQ(rig.device.session().stats().tx_stops, 2u);
  rig.hw.takeFrames();
  rig.run(100);
  CHECK_EQ(countId(rig.hw.takeFrames(), 125), 0u);
}

TEST(session_haptic_checks_lengths) {
  SessionRig rig;
  rig.run(1);
  std_msgs::Float32 h;
  h.data = 0.75f;
  rig.hw.send(100, encoded(h));  // processed even before configuration, like ros_lib
  rig.run(1);
  LinkSnapshot link = rig.shared.link();
  CHECK_EQ(link.haptic_count, 1u);
  CHECK(link.haptic == 0.75f);
  rig.hw.send(100, {1, 2, 3});
  rig.hw.send(100, {1, 2, 3, 4, 5});
  rig.run(1);
  link = rig.shared.link();
  CHECK_EQ(link.haptic_count, 1u);
  CHECK_EQ(rig.device.session().stats().bad_payloads, 2u);
  // unknown and publisher ids are ignored
  rig.hw.send(125, {1, 2, 3, 4});
  rig.hw.send(7, {});
  rig.hw.send(101, {1, 2, 3, 4});
  rig.run(1);
  CHECK_EQ(rig.device.session().stats().unknown_ids, 3u);
}

TEST(session_survives_oversized_and_garbage_input) {
  SessionRig rig;
  rig.run(1);
  rig.requestTopics();
  rig.run(1);
  Bytes big(600, 0x42);
  rig.hw.send(100, big);  // larger than the 512-byte input buffer
  Bytes junk(3000);
  for (size_t i = 0; i < junk.size(); ++i) junk[i] = static_cast<uint8_t>(i * 37);
  rig.hw.sendRaw(junk);
  std_msgs::Float32 h;
  h.data = 0.5f;
  rig.hw.send(100, encoded(h));
  rig.run(5);
  CHECK(rig.device.session().parserStats().oversized >= 1u);
  CHECK_EQ(rig.shared.link().haptic_count, 1u);
  CHECK(rig.device.session().configured());
}

TEST(session_reconnects_and_waits_for_a_new_topic_request) {
  SessionRig rig;
  rig.run(1);
  rig.requestTopics();
  rig.run(100);
  CHECK(rig.device.session().configured());
  rig.hw.fail_next_read = 1;  // the peer closed the connection
  rig.hw.accept_connect = false;
  rig.run(1);
  CHECK(!rig.hw.up);
  CHECK(!rig.device.session().configured());
  const int attempts = rig.hw.connect_attempts;
  rig.run(3000);
  CHECK(rig.hw.connect_attempts - attempts >= 2 && rig.hw.connect_attempts - attempts <= 4);
  rig.hw.accept_connect = true;
  rig.run(1100);
  CHECK(rig.hw.up);
  CHECK(!rig.device.session().configured());
  rig.hw.takeFrames();
  rig.requestTopics();
  rig.run(50);
  CHECK(rig.device.session().configured());
  CHECK(countId(rig.hw.takeFrames(), 125) >= 4u);
  CHECK_EQ(rig.shared.link().disconnects, 1u);
}

TEST(session_closes_a_connection_the_host_is_silent_on) {
  SessionRig rig;
  rig.run(1);
  CHECK(rig.hw.up);
  rig.hw.accept_connect = false;
  rig.run(15100);
  CHECK_EQ(rig.device.session().stats().idle_closes, 1u);
  CHECK(!rig.hw.up);
}

TEST(session_refuses_messages_larger_than_the_output_buffer) {
  FakeHardware hw;
  SessionConfig config;
  config.output_size = 64;
  DeviceSession session(hw, config);
  const int pub = session.advertise<teleimpedance_msgs::InterfaceState>("interface/state");
  hw.now = 1;
  session.spinOnce();
  hw.send(kIdPublisher, {});
  session.spinOnce();
  hw.takeFrames();
  teleimpedance_msgs::InterfaceState s;
  const uint32_t before = session.stats().dropped_too_large;  // the TopicInfo (98 bytes) did not fit
  CHECK_EQ(before, 1u);
  CHECK(session.publish(pub, s));  // 34 + 8 bytes fit in 64
  s.header.frame_id = "a frame id that is far too long for the buffer";
  CHECK(!session.publish(pub, s));
  CHECK_EQ(session.stats().dropped_too_large, before + 1);
  CHECK_EQ(countId(hw.takeFrames(), 125), 1u);
}

// ------------------------------------------------------------------------- FSR filter

TEST(fsr_constant_input_passes_unchanged) {
  FsrFilter f;
  uint16_t burst[16];
  for (auto& s : burst) s = 2000;
  for (int i = 0; i < 10; ++i) CHECK_EQ(f.update(burst, 16), 2000);
}

TEST(fsr_trimmed_mean_rejects_outliers_and_clamps) {
  const uint16_t s[8] = {1000, 1002, 998, 1000, 4095, 0, 1001, 999};
  CHECK_NEAR(trimmedMean(s, 8, 1, 4095), 1000.0, 0.01);
  const uint16_t high[3] = {5000, 6000, 7000};
  CHECK_NEAR(trimmedMean(high, 3, 2, 4095), 4095.0, 0.01);  // small burst: keeps one sample
  CHECK_NEAR(trimmedMean(s, 0, 1, 4095), 0.0, 0.0);
}

TEST(fsr_low_pass_step_response_and_noise) {
  FsrFilterConfig cfg;
  cfg.cutoff_hz = 10.0f;
  cfg.sample_rate_hz = 200.0f;
  FsrFilter f(cfg);
  CHECK_NEAR(f.alpha(), 1.0 - std::exp(-2.0 * M_PI * 10.0 / 200.0), 1e-6);
  uint16_t lo[8], hi[8];
  for (int i = 0; i < 8; ++i) {
    lo[i] = 0;
    hi[i] = 4000;
  }
  f.update(lo, 8);
  // after one time constant (fs / (2 pi fc) = 3.18 samples, so after 3 and 4) 63 % of the step
  int n = 0;
  while (f.value() < 0.632 * 4000) {
    f.update(hi, 8);
    ++n;
  }
  CHECK(n == 3 || n == 4);
  for (int i = 0; i < 100; ++i) f.update(hi, 8);
  CHECK_EQ(f.value(), 4000);
  // noise of +-200 counts is reduced by a large factor
  std::mt19937 rng(1);
  FsrFilter g(cfg);
  double sq = 0.0;  // raw samples: uniform +-200, standard deviation 116 counts
  int n_sq = 0;
  for (int i = 0; i < 400; ++i) {
    uint16_t burst[16];
    for (auto& s : burst) s = static_cast<uint16_t>(2000 + static_cast<int>(rng() % 401) - 200);
    const uint16_t v = g.update(burst, 16);
    if (i > 50) {
      sq += (v - 2000.0) * (v - 2000.0);
      ++n_sq;
    }
  }
  CHECK(std::sqrt(sq / n_sq) < 20.0);
  g.reset();
  CHECK_EQ(g.value(), 0);
}

// ------------------------------------------------------------------------- scaling maths

TEST(scaling_linear_map_matches_the_host) {
  ScalingRange r;  // 0.2 .. 2.0, linear (teleop core: min + (max - min) * p)
  CHECK_NEAR(scalingFactor(0.0f, r), 0.2, 1e-6);
  CHECK_NEAR(scalingFactor(1.0f, r), 2.0, 1e-6);
  CHECK_NEAR(scalingFactor(0.5f, r), 1.1, 1e-6);
  CHECK_NEAR(scalingFactor(-3.0f, r), 0.2, 1e-6);
  CHECK_NEAR(scalingFactor(7.0f, r), 2.0, 1e-6);
  CHECK_NEAR(scalingFactor(std::nanf(""), r), 0.2, 1e-6);
  CHECK_NEAR(scalingPosition(1.0f, r), 0.8 / 1.8, 1e-6);
  for (float p = 0.0f; p <= 1.0f; p += 0.05f) CHECK_NEAR(scalingPosition(scalingFactor(p, r), r), p, 1e-5);
}

TEST(scaling_geometric_map) {
  ScalingRange r;
  r.map = ScalingMap::kGeometric;
  CHECK_NEAR(scalingFactor(0.5f, r), std::sqrt(0.2 * 2.0), 1e-5);
  CHECK_NEAR(scalingFactor(0.25f, r) / scalingFactor(0.0f, r),
             scalingFactor(1.0f, r) / scalingFactor(0.75f, r), 1e-4);  // equal ratios
  CHECK_NEAR(scalingPosition(1.0f, r), std::log(1.0 / 0.2) / std::log(10.0), 1e-6);
  float prev = 0.0f;
  bool monotonic = true;
  for (float p = 0.0f; p <= 1.0f; p += 0.01f) {
    const float f = scalingFactor(p, r);
    monotonic = monotonic && f > prev;
    prev = f;
    CHECK_NEAR(scalingPosition(f, r), p, 1e-4);
  }
  CHECK(monotonic);
  ScalingRange flat{1.0f, 1.0f, ScalingMap::kLinear};
  CHECK_NEAR(scalingFactor(0.7f, flat), 1.0, 0.0);
}

TEST(scaling_slider_touch_geometry) {
  CHECK_NEAR(sliderPositionFromTouch(122, 122, 298), 0.0, 0.0);
  CHECK_NEAR(sliderPositionFromTouch(298, 122, 298), 1.0, 0.0);
  CHECK_NEAR(sliderPositionFromTouch(210, 122, 298), 0.5, 1e-6);
  CHECK_NEAR(sliderPositionFromTouch(0, 122, 298), 0.0, 0.0);
  CHECK_NEAR(sliderPositionFromTouch(400, 122, 298), 1.0, 0.0);
  for (int x = 122; x <= 298; ++x) CHECK_EQ(sliderKnobX(sliderPositionFromTouch(x, 122, 298), 122, 298), x);
  CHECK_NEAR(applyDetent(0.45f, 0.444f, 0.02f), 0.444, 1e-6);
  CHECK_NEAR(applyDetent(0.5f, 0.444f, 0.02f), 0.5, 1e-6);
}

// ------------------------------------------------------------------------- UI state machine

TEST(ui_button_toggles_on_release_inside) {
  UiStateMachine ui;
  const Rect g = ui.layout().gripper;
  CHECK(!ui.state().gripper_closed);
  CHECK(!ui.update(true, g.x + 10, g.y + 10, 1000));
  CHECK(!ui.update(true, g.x + 12, g.y + 10, 1050));
  CHECK(ui.update(false, 0, 0, 1100));
  CHECK(ui.state().gripper_closed);
  CHECK(!ui.state().teleop_enabled);
  // slide off before release: no toggle
  ui.update(true, g.x + 10, g.y + 10, 2000);
  ui.update(true, g.x + g.w + 30, g.y + 10, 2050);
  CHECK(!ui.update(false, 0, 0, 2100));
  CHECK(ui.state().gripper_closed);
}

TEST(ui_debounce_and_guard) {
  UiStateMachine ui;
  const Rect t = ui.layout().teleop;
  ui.update(true, t.x + 5, t.y + 5, 1000);
  CHECK(!ui.update(false, 0, 0, 1010));  // 10 ms: bounce
  CHECK(!ui.state().teleop_enabled);
  ui.update(true, t.x + 5, t.y + 5, 1100);
  CHECK(ui.update(false, 0, 0, 1200));
  CHECK(ui.state().teleop_enabled);
  ui.update(true, t.x + 5, t.y + 5, 1250);
  CHECK(!ui.update(false, 0, 0, 1300));  // within 300 ms of the last toggle
  CHECK(ui.state().teleop_enabled);
  ui.update(true, t.x + 5, t.y + 5, 1600);
  CHECK(ui.update(false, 0, 0, 1650));
  CHECK(!ui.state().teleop_enabled);
  CHECK(!ui.disableTeleop());
}

TEST(ui_slider_drag_capture_and_detent) {
  UiStateMachine ui;
  const UiLayout& l = ui.layout();
  CHECK_NEAR(ui.state().slider, ui.unityPosition(), 1e-6);  // starts at 1:1
  CHECK_NEAR(ui.factor(), 1.0, 1e-5);
  const int y = l.slider.y + l.slider.h / 2;
  CHECK(ui.update(true, l.sliderX0() + 1, y, 1000));
  CHECK(ui.captured() == Widget::kSlider);
  CHECK_NEAR(ui.state().slider, 1.0 / (l.sliderX1() - l.sliderX0()), 1e-6);
  ui.update(true, l.sliderX1() + 50, y + 100, 1050);  // dragged off the track and down
  CHECK_NEAR(ui.state().slider, 1.0, 0.0);
  CHECK(!ui.state().gripper_closed && !ui.state().teleop_enabled);  // no button fired
  ui.update(false, 0, 0, 1100);
  CHECK(ui.captured() == Widget::kNone);
  // a drag that ends on a button does not press it
  ui.update(true, l.sliderX0() + 20, y, 2000);
  ui.update(true, l.teleop.x + 10, l.teleop.y + 10, 2100);
  CHECK(!ui.update(false, 0, 0, 2200) || !ui.state().teleop_enabled);
  CHECK(!ui.state().teleop_enabled);
  // detent at 1:1
  const int xu = sliderKnobX(ui.unityPosition(), l.sliderX0(), l.sliderX1());
  ui.update(true, xu + 2, y, 3000);
  CHECK_NEAR(ui.state().slider, ui.unityPosition(), 1e-6);
  ui.update(false, 0, 0, 3050);
  // a press on empty space captures nothing
  CHECK(!ui.update(true, 300, 5, 4000));
  CHECK(ui.captured() == Widget::kNone);
}

TEST(ui_set_state_is_the_base_of_the_next_toggle) {
  UiStateMachine ui;
  ui.setState(UiState{true, false, 1.7f});
  CHECK(ui.state().gripper_closed);
  CHECK_NEAR(ui.state().slider, 1.0, 0.0);
  ui.setState(UiState{true, false, std::nanf("")});
  CHECK_NEAR(ui.state().slider, 0.0, 0.0);
  const Rect t = ui.layout().teleop;
  ui.update(true, t.x + 5, t.y + 5, 1000);
  CHECK(ui.update(false, 0, 0, 1100));
  CHECK(ui.state().gripper_closed && ui.state().teleop_enabled);
}

TEST(ui_bars_and_status) {
  CHECK_EQ(barFill(0, 120), 0);
  CHECK_EQ(barFill(4095, 120), 120);
  CHECK_EQ(barFill(60000, 120), 120);
  CHECK_EQ(barFill(2048, 120), 60);
  CHECK(std::string(linkStatusText(LinkStatus::kSynced)) == "online");
}

// ------------------------------------------------------------------------- haptics

TEST(haptic_clamps_and_maps_to_motor_level) {
  HapticController h;
  h.command(0.0f, 0);
  CHECK_EQ(h.level(0), 0);
  h.command(0.01f, 0);
  CHECK_EQ(h.level(0), 0);  // deadband
  h.command(1.0f, 0);
  CHECK_EQ(h.level(0), 255);
  h.command(2.5f, 0);
  CHECK_NEAR(h.intensity(0), 1.0, 0.0);
  h.command(-1.0f, 0);
  CHECK_NEAR(h.intensity(0), 0.0, 0.0);
  h.command(std::nanf(""), 0);
  CHECK_NEAR(h.intensity(0), 0.0, 0.0);
  h.command(0.51f, 0);
  CHECK_EQ(h.level(0), 80 + static_cast<int>(std::lround(175 * (0.49 / 0.98))));
  uint8_t prev = 0;
  bool monotonic = true;
  for (float i = 0.02f; i <= 1.0f; i += 0.01f) {
    h.command(i, 0);
    monotonic = monotonic && h.level(0) >= prev;
    prev = h.level(0);
  }
  CHECK(monotonic);
}

TEST(haptic_auto_off_after_timeout_and_on_stop) {
  HapticController h;
  h.command(0.8f, 1000);
  CHECK_NEAR(h.intensity(1500), 0.8, 1e-6);
  CHECK_NEAR(h.intensity(1501), 0.0, 0.0);
  CHECK_EQ(h.level(1600), 0);
  h.command(0.8f, 0xFFFFFF00u);  // clock wrap
  CHECK_NEAR(h.intensity(0x00000010u), 0.8, 1e-6);
  h.stop();
  CHECK_NEAR(h.intensity(0x00000010u), 0.0, 0.0);
}

// ------------------------------------------------------------------------- UI task

TEST(handle_ui_tick_filters_fsr_drives_haptic_and_drops_teleop_with_the_link) {
  SharedState shared;
  HandleUi ui(shared);
  uint16_t t[16], r[16];
  for (int i = 0; i < 16; ++i) {
    t[i] = 1000;
    r[i] = 3000;
  }
  UiReadings in;
  in.fsr_translational = t;
  in.n_translational = 16;
  in.fsr_rotational = r;
  in.n_rotational = 16;
  in.battery = 4.0f;
  in.now_ms = 10;
  in.wifi_up = false;
  UiActions a = ui.tick(in);
  CHECK(ui.link() == LinkStatus::kNoWifi);
  InterfaceInputs got = shared.inputs();
  CHECK_EQ(got.fsr_translational, 1000);
  CHECK_EQ(got.fsr_rotational, 3000);
  CHECK(got.battery == 4.0f);
  CHECK_NEAR(got.scaling, ui.ui().unityPosition(), 1e-6);
  // tap teleop on
  const Rect tb = ui.ui().layout().teleop;
  in.wifi_up = true;
  in.touching = true;
  in.x = tb.x + 5;
  in.y = tb.y + 5;
  in.now_ms = 100;
  ui.tick(in);
  in.touching = false;
  in.now_ms = 200;
  a = ui.tick(in);
  CHECK(a.redraw);
  CHECK(shared.inputs().teleop_enabled);
  // a haptic message arrives: the motor runs, then stops by itself
  LinkSnapshot link;
  link.connected = link.configured = link.synced = true;
  link.haptic = 1.0f;
  link.haptic_count = 1;
  shared.setLink(link);
  in.now_ms = 300;
  a = ui.tick(in);
  CHECK_EQ(a.vibration, 255);
  CHECK(ui.link() == LinkStatus::kSynced);
  in.now_ms = 900;
  CHECK_EQ(ui.tick(in).vibration, 0);
  // the link drops: teleop off, no vibration, status shown
  link.haptic_count = 2;
  shared.setLink(link);
  in.now_ms = 1000;
  CHECK_EQ(ui.tick(in).vibration, 255);
  link.connected = link.configured = link.synced = false;
  link.disconnects = 1;
  shared.setLink(link);
  in.now_ms = 1010;
  a = ui.tick(in);
  CHECK_EQ(a.vibration, 0);
  CHECK(a.redraw);
  CHECK(!shared.inputs().teleop_enabled);
  CHECK(ui.link() == LinkStatus::kConnecting);
}

TEST(console_settings_commands) {
  Settings s;
  CHECK(!s.complete());
  CHECK(handleConsoleLine("wifi lab-net secret pass 1", s).action == ConsoleAction::kSaved);
  CHECK(std::string(s.ssid) == "lab-net");
  CHECK(std::string(s.password) == "secret pass 1");
  CHECK(handleConsoleLine("host 192.0.2.7", s).action == ConsoleAction::kSaved);
  CHECK_EQ(s.port, 11411);
  CHECK(handleConsoleLine("host ros-pc.local 12000\r", s).action == ConsoleAction::kSaved);
  CHECK(std::string(s.host) == "ros-pc.local");
  CHECK_EQ(s.port, 12000);
  CHECK(s.complete());
  CHECK(handleConsoleLine("host x 70000", s).action == ConsoleAction::kError);
  CHECK_EQ(s.port, 12000);  // unchanged on error
  CHECK(handleConsoleLine("scaling 0.25 4 geometric", s).action == ConsoleAction::kSaved);
  CHECK(s.scaling.map == ScalingMap::kGeometric);
  CHECK_NEAR(s.scaling.max, 4.0, 1e-6);
  CHECK(handleConsoleLine("scaling 2 1", s).action == ConsoleAction::kError);
  const ConsoleReply show = handleConsoleLine("show", s);
  CHECK(show.action == ConsoleAction::kShow);
  CHECK(std::strstr(show.text, "secret") == nullptr);
  CHECK(std::strstr(show.text, "****") != nullptr);
  CHECK(handleConsoleLine("wifi", s).action == ConsoleAction::kError);
  CHECK(handleConsoleLine("wifi averyveryveryveryveryverylongssid1 x", s).action == ConsoleAction::kError);
  CHECK(std::string(s.ssid) == "lab-net");
  CHECK(handleConsoleLine("   ", s).action == ConsoleAction::kNone);
  CHECK(handleConsoleLine("frobnicate", s).action == ConsoleAction::kError);
  CHECK(handleConsoleLine("reboot", s).action == ConsoleAction::kReboot);
}

// ------------------------------------------------------------------------- shared vectors

static std::string g_vectors;

template <typename Msg>
static bool roundtrips(const Bytes& payload) {
  Msg msg;
  if (!rosmsg::decode(msg, payload.data(), payload.size())) return false;
  return encoded(msg) == payload;
}

static int roundtripVector(const std::string& type, const Bytes& payload) {
  if (type == "std_msgs/Time") return roundtrips<std_msgs::Time>(payload);
  if (type == "std_msgs/Float32") return roundtrips<std_msgs::Float32>(payload);
  if (type == "rosserial_msgs/TopicInfo") return roundtrips<rosserial_msgs::TopicInfo>(payload);
  if (type == "rosserial_msgs/Log") return roundtrips<rosserial_msgs::Log>(payload);
  if (type == "teleimpedance_msgs/InterfaceState")
    return roundtrips<teleimpedance_msgs::InterfaceState>(payload);
  return -1;  // a type the firmware does not carry
}

TEST(shared_vectors) {
  if (g_vectors.empty()) return;
  std::ifstream in(g_vectors);
  CHECK(in.good());
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    std::istringstream ss(line);
    std::string kind;
    ss >> kind;
    if (kind == "encode") {
      unsigned id;
      std::string payload_hex, frame_hex;
      ss >> id >> payload_hex >> frame_hex;
      const Bytes payload = payload_hex == "-" ? Bytes() : hex(payload_hex);
      const Bytes expected = hex(frame_hex);
      if (frame(static_cast<uint16_t>(id), payload) != expected)
        minitest::fail(__FILE__, __LINE__, "encode vector: " + line.substr(0, 80));
      const auto frames = parseAll(expected, true);
      if (frames.size() != 1 || frames[0].id != id || frames[0].payload != payload)
        minitest::fail(__FILE__, __LINE__, "decode of encode vector: " + line.substr(0, 80));
      ++n;
    } else if (kind == "invalid") {
      std::string frame_hex;
      ss >> frame_hex;
      for (bool bytewise : {false, true})
        if (!parseAll(hex(frame_hex), bytewise).empty())
          minitest::fail(__FILE__, __LINE__, "invalid vector gave a frame: " + line.substr(0, 80));
      ++n;
    } else if (kind == "roundtrip") {
      std::string type, payload_hex;
      ss >> type >> payload_hex;
      const int r = roundtripVector(type, payload_hex == "-" ? Bytes() : hex(payload_hex));
      if (r != 1) minitest::fail(__FILE__, __LINE__, "roundtrip vector: " + line.substr(0, 80));
      ++n;
    } else if (kind == "stream") {
      std::string stream_hex, expect;
      ss >> stream_hex >> expect;
      std::vector<Frame> want;
      if (expect != "-") {
        std::stringstream es(expect);
        std::string item;
        while (std::getline(es, item, ';')) {
          const size_t colon = item.find(':');
          const std::string p = item.substr(colon + 1);
          want.push_back(Frame{static_cast<uint16_t>(std::stoul(item.substr(0, colon))),
                               p == "-" ? Bytes() : hex(p)});
        }
      }
      for (bool bytewise : {false, true}) {
        const auto got = parseAll(hex(stream_hex), bytewise);
        bool same = got.size() == want.size();
        for (size_t i = 0; same && i < got.size(); ++i)
          same = got[i].id == want[i].id && got[i].payload == want[i].payload;
        if (!same) minitest::fail(__FILE__, __LINE__, "stream vector: " + line.substr(0, 80));
      }
      ++n;
    }
  }
  CHECK(n > 0);
  std::printf("  %d shared vectors\n", n);
}

int main(int argc, char** argv) {
  const char* filter = nullptr;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--vectors") == 0 && i + 1 < argc) {
      g_vectors = argv[++i];
    } else {
      filter = argv[i];
    }
  }
  return minitest::run(filter);
}
