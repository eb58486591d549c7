// The control plane's request decoder (host/protocol/control_message.h, docs/protocol.md): each
// operation decodes, and every malformed, oversized, too deep, mistyped, out-of-range or unknown
// request is refused with a reason that names the field.
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "protocol/control_message.h"

namespace forcefield::protocol {
namespace {

DecodeControlResult decode(const std::string& text) { return decode_control_request(std::as_bytes(std::span(text))); }

TEST(ControlMessage, EachOperationDecodes) {
  EXPECT_EQ(decode(R"({"v":1,"op":"status"})").request->op, ControlOp::kStatus);
  EXPECT_EQ(decode(R"({"v":1,"op":"reset"})").request->op, ControlOp::kReset);
  EXPECT_EQ(decode(R"({"v":1,"op":"stop"})").request->op, ControlOp::kStop);
  const auto save = decode(R"({"v":1,"op":"save","dir":"/data/a b"})");
  ASSERT_TRUE(save.ok()) << save.error;
  EXPECT_EQ(save.request->save_dir, "/data/a b");
  const auto set = decode(
      R"({"op":"set_force_params","v":1,"params":{"n":7,"step":2,"sigma_samples":1.25,"min_observed_fraction":0.5,"f_max":50}})");
  ASSERT_TRUE(set.ok()) << set.error;
  const ForceParamsUpdate& p = set.request->params;
  EXPECT_EQ(p.n, 7);
  EXPECT_EQ(p.step, 2);
  EXPECT_EQ(p.sigma_samples, 1.25);
  EXPECT_EQ(p.min_observed_fraction, 0.5);
  EXPECT_EQ(p.f_max, 50.0);
  const auto some = decode(R"({"v":1,"op":"set_force_params","params":{"n":15}})");
  ASSERT_TRUE(some.ok()) << some.error;
  EXPECT_EQ(some.request->params.n, 15);
  EXPECT_FALSE(some.request->params.step.has_value());
}

TEST(ControlMessage, BadRequestsAreRefusedNamingTheField) {
  const std::vector<std::pair<std::string, std::string>> cases{
      {"", "empty"},
      {"{", "not valid JSON"},
      {"[1,2]", "JSON object"},
      {R"({"op":"status"})", "field v"},
      {R"({"v":2,"op":"status"})", "field v"},
      {R"({"v":"1","op":"status"})", "field v"},
      {R"({"v":1})", "field op"},
      {R"({"v":1,"op":"launch"})", "unknown op 'launch'"},
      {R"({"v":1,"op":"status","extra":true})", "unknown field 'extra'"},
      {R"({"v":1,"op":"save"})", "dir"},
      {R"({"v":1,"op":"save","dir":""})", "dir"},
      {R"({"v":1,"op":"save","dir":7})", "dir"},
      {R"({"v":1,"op":"set_force_params"})", "params"},
      {R"({"v":1,"op":"set_force_params","params":{}})", "params is empty"},
      {R"({"v":1,"op":"set_force_params","params":{"n":4}})", "params.n must be odd"},
      {R"({"v":1,"op":"set_force_params","params":{"n":17}})", "params.n = 17"},
      {R"({"v":1,"op":"set_force_params","params":{"n":7.0}})", "params.n must be an integer"},
      {R"({"v":1,"op":"set_force_params","params":{"n":4294967299}})", "params.n = 4294967299"},
      {R"({"v":1,"op":"set_force_params","params":{"step":0}})", "params.step"},
      {R"({"v":1,"op":"set_force_params","params":{"sigma_samples":0}})", "params.sigma_samples"},
      {R"({"v":1,"op":"set_force_params","params":{"min_observed_fraction":0}})", "params.min_observed_fraction"},
      {R"({"v":1,"op":"set_force_params","params":{"f_max":"big"}})", "params.f_max must be a number"},
      {R"({"v":1,"op":"set_force_params","params":{"f_max":1e400}})", "not valid JSON"},
      {R"({"v":1,"op":"set_force_params","params":{"gain":1}})", "unknown field params.gain"},
      {R"({"v":1,"op":"status","a":[[[[[1]]]]]})", "nests deeper"},
  };
  for (const auto& [text, needle] : cases) {
    const DecodeControlResult r = decode(text);
    EXPECT_FALSE(r.ok()) << text;
    EXPECT_NE(r.error.find(needle), std::string::npos) << text << " -> " << r.error;
  }
}

TEST(ControlMessage, SizeAndNestingAreBoundedBeforeParsing) {
  std::string big = R"({"v":1,"op":"save","dir":")" + std::string(kMaxControlRequestBytes, 'a') + "\"}";
  EXPECT_NE(decode(big).error.find("exceeds"), std::string::npos);
  // 30 000 nested brackets (inside the size bound) would drive a recursive parser deep: refused by the count.
  const std::string deep = std::string(30'000, '[') + std::string(30'000, ']');  // within the size bound
  EXPECT_NE(decode(deep).error.find("nests deeper"), std::string::npos);
  // Brackets inside strings do not count.
  const auto in_string = decode(R"({"v":1,"op":"save","dir":"[[[[[[[[{{{{{{"})");
  EXPECT_TRUE(in_string.ok()) << in_string.error;
}

}  // namespace
}  // namespace forcefield::protocol
