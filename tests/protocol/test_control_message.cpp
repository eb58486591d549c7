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

TEST(ControlMessage, RegisterAndUnregisterDecode) {
  const auto reg = decode(R"({"v":1,"op":"register_set","name":"link7","points_L":[[0,0,0.1],[0,0.05,0.1]],)"
                          R"("T_L_R":{"t":[0,0,0.2],"q":[0,0,0,1.0005]},"pid":4242})");
  ASSERT_TRUE(reg.ok()) << reg.error;
  const SetRegistration& r = reg.request->registration;
  EXPECT_EQ(reg.request->op, ControlOp::kRegisterSet);
  EXPECT_EQ(r.name, "link7");
  ASSERT_EQ(r.points_L.size(), 2u);
  EXPECT_EQ(r.points_L[1][1], 0.05);
  EXPECT_EQ(r.t_L_R[2], 0.2);
  EXPECT_DOUBLE_EQ(r.q_L_R[3], 1.0);  // normalised
  EXPECT_EQ(r.pid, 4242u);
  const auto bare = decode(R"({"v":1,"op":"register_set","name":"a","points_L":[[1,2,3]]})");
  ASSERT_TRUE(bare.ok()) << bare.error;
  EXPECT_EQ(bare.request->registration.q_L_R[3], 1.0);
  EXPECT_EQ(bare.request->registration.pid, 0u);
  const auto un = decode(R"({"v":1,"op":"unregister_set","set":3,"generation":7})");
  ASSERT_TRUE(un.ok()) << un.error;
  EXPECT_EQ(un.request->op, ControlOp::kUnregisterSet);
  EXPECT_EQ(un.request->set, 3u);
  EXPECT_EQ(un.request->generation, 7u);
}

TEST(ControlMessage, BadRegistrationsAreRefusedNamingTheField) {
  std::string many = R"({"v":1,"op":"register_set","name":"a","points_L":[)";
  for (size_t i = 0; i <= kMaxSetPoints; ++i) many += std::string(i ? "," : "") + "[0,0,0]";
  many += "]}";
  const std::vector<std::pair<std::string, std::string>> cases{
      {R"({"v":1,"op":"register_set","points_L":[[0,0,0]]})", "name"},
      {R"({"v":1,"op":"register_set","name":"","points_L":[[0,0,0]]})", "name must be"},
      {R"({"v":1,"op":"register_set","name":"a/b","points_L":[[0,0,0]]})", "name must be"},
      {R"({"v":1,"op":"register_set","name":"aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa","points_L":[[0,0,0]]})", "name must be"},
      {R"({"v":1,"op":"register_set","name":"a"})", "points_L"},
      {R"({"v":1,"op":"register_set","name":"a","points_L":[]})", "1 to 64 points"},
      {many, "not 65"},
      {R"({"v":1,"op":"register_set","name":"a","points_L":[[0,0]]})", "points_L[0] must be an array of 3"},
      {R"({"v":1,"op":"register_set","name":"a","points_L":[[0,0,0],[0,"x",0]]})", "points_L[1][1] must be a number"},
      {R"({"v":1,"op":"register_set","name":"a","points_L":[[0,0,11]]})", "points_L[0] is farther"},
      {R"({"v":1,"op":"register_set","name":"a","points_L":[[0,0,0]],"T_L_R":{"t":[0,0,0]}})", "T_L_R must be"},
      {R"({"v":1,"op":"register_set","name":"a","points_L":[[0,0,0]],"T_L_R":{"t":[0,0,0],"q":[0,0,0,2]}})",
       "unit quaternion"},
      {R"({"v":1,"op":"register_set","name":"a","points_L":[[0,0,0]],"pid":0})", "pid"},
      {R"({"v":1,"op":"register_set","name":"a","points_L":[[0,0,0]],"colour":1})", "unknown field 'colour'"},
      {R"({"v":1,"op":"unregister_set","generation":1})", "set must be an integer"},
      {R"({"v":1,"op":"unregister_set","set":70000,"generation":1})", "set = 70000"},
      {R"({"v":1,"op":"unregister_set","set":1,"generation":0})", "generation = 0"},
  };
  for (const auto& [text, needle] : cases) {
    const DecodeControlResult r = decode(text);
    EXPECT_FALSE(r.ok()) << text;
    EXPECT_NE(r.error.find(needle), std::string::npos) << text << " -> " << r.error;
  }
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
