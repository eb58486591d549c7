// Names, the runtime folder and addresses (host/client/endpoints.h, docs/protocol.md "Endpoints
// and names"): the defaults are exactly the document's, a folder others could reach is refused,
// and only local addresses are accepted for binding unless remote ones are allowed.
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "client/client_error.h"
#include "client/endpoints.h"
#include "client_test_support.h"

namespace forcefield::client {
namespace {

namespace fs = std::filesystem;
using test::ScopedEnv;
using test::TempDir;

std::string refusal(const std::function<void()>& f, ClientFailure expected) {
  try {
    f();
  } catch (const ClientError& e) {
    EXPECT_EQ(e.failure(), expected) << e.what();
    return e.what();
  }
  ADD_FAILURE() << "not refused";
  return {};
}

mode_t mode_of(const fs::path& p) {
  struct stat st {};
  EXPECT_EQ(::lstat(p.c_str(), &st), 0);
  return st.st_mode & 07777;
}

TEST(Endpoints, DefaultsAreTheDocumentsUnderXdgRuntimeDir) {
  TempDir tmp;
  const ScopedEnv xdg("XDG_RUNTIME_DIR", tmp.path().string());
  const ServiceEndpoints e = default_endpoints("robot_1.left-arm");
  const std::string dir = (tmp.path() / "forcefield").string();
  EXPECT_EQ(e.ingest, "ipc://" + dir + "/robot_1.left-arm.ingest");
  EXPECT_EQ(e.control, "ipc://" + dir + "/robot_1.left-arm.control");
  EXPECT_EQ(e.segment, "/forcefield-" + std::to_string(::geteuid()) + "-robot_1.left-arm");
  EXPECT_EQ(default_endpoints().control, "ipc://" + dir + "/default.control");
  EXPECT_EQ(mode_of(tmp.path() / "forcefield"), 0700u) << "created 0700";
}

TEST(Endpoints, WithoutXdgRuntimeDirTheFolderIsTmpForcefieldUid) {
  const ScopedEnv xdg("XDG_RUNTIME_DIR", std::nullopt);
  const fs::path expected = fs::path("/tmp") / ("forcefield-" + std::to_string(::geteuid()));
  // runtime_dir() creates it if needed; where it exists already it must be this user's and 0700.
  EXPECT_EQ(runtime_dir(), expected);
  EXPECT_EQ(default_endpoints("x").control, "ipc://" + expected.string() + "/x.control");
}

TEST(Endpoints, TheRuntimeFolderIsCreated0700WhateverTheUmask) {
  TempDir tmp;
  const mode_t old = ::umask(0777);
  const fs::path dir = ensure_private_dir(tmp.path() / "forcefield");
  ::umask(old);
  EXPECT_EQ(mode_of(dir), 0700u);
  EXPECT_EQ(ensure_private_dir(dir), dir) << "an existing good folder is accepted";
}

TEST(Endpoints, AFolderOthersCanReachIsRefused) {
  TempDir tmp;
  const ScopedEnv xdg("XDG_RUNTIME_DIR", tmp.path().string());
  const fs::path dir = tmp.path() / "forcefield";
  ASSERT_EQ(::mkdir(dir.c_str(), 0700), 0);
  ASSERT_EQ(::chmod(dir.c_str(), 0755), 0);
  std::string m = refusal([] { runtime_dir(); }, ClientFailure::kUnsafePath);
  EXPECT_NE(m.find("has mode 0755"), std::string::npos) << m;
  EXPECT_NE(m.find("chmod 700"), std::string::npos) << m;
  m = refusal([] { default_endpoints("x"); }, ClientFailure::kUnsafePath);
  ASSERT_EQ(::chmod(dir.c_str(), 0710), 0);
  refusal([] { runtime_dir(); }, ClientFailure::kUnsafePath);
  ASSERT_EQ(::chmod(dir.c_str(), 0700), 0);
  EXPECT_EQ(runtime_dir(), dir);
  // A symbolic link (even to a good folder) and a file are refused.
  const fs::path link = tmp.path() / "link";
  fs::create_directory_symlink(dir, link);
  m = refusal([&] { ensure_private_dir(link); }, ClientFailure::kUnsafePath);
  EXPECT_NE(m.find("symbolic link"), std::string::npos) << m;
  const fs::path file = tmp.path() / "file";
  std::ofstream(file) << "x";
  m = refusal([&] { ensure_private_dir(file); }, ClientFailure::kUnsafePath);
  EXPECT_NE(m.find("is not a folder"), std::string::npos) << m;
  m = refusal([&] { ensure_private_dir(tmp.path() / "missing" / "forcefield"); }, ClientFailure::kUnsafePath);
  EXPECT_NE(m.find("parent folder does not exist"), std::string::npos) << m;
}

TEST(Endpoints, ARelativeXdgRuntimeDirIsRefused) {
  const ScopedEnv xdg("XDG_RUNTIME_DIR", "relative/run");
  const std::string m = refusal([] { runtime_dir(); }, ClientFailure::kUnsafePath);
  EXPECT_NE(m.find("not an absolute path"), std::string::npos) << m;
}

TEST(Endpoints, ASocketPathTooLongForUnixSocketsIsRefused) {
  TempDir tmp;
  const fs::path deep = tmp.path() / std::string(90, 'd');
  ASSERT_TRUE(fs::create_directory(deep));
  const ScopedEnv xdg("XDG_RUNTIME_DIR", deep.string());
  const std::string m = refusal([] { default_endpoints("default"); }, ClientFailure::kBadAddress);
  EXPECT_NE(m.find("a Unix socket path holds"), std::string::npos) << m;
}

TEST(Endpoints, ServiceNamesAreOneTo31BytesOfTheDocumentsCharacters) {
  for (const std::string& ok : std::vector<std::string>{"default", "a", "robot_1.left-arm", std::string(31, 'x')}) {
    EXPECT_NO_THROW(validate_service_name(ok)) << ok;
  }
  for (const std::string& bad :
       std::vector<std::string>{"", std::string(32, 'x'), "a b", "a/b", "\xc3\xbc", "name\n", "a:b"}) {
    refusal([&] { validate_service_name(bad); }, ClientFailure::kInvalidArgument);
  }
  EXPECT_NE(refusal([] { default_segment_name("a/b"); }, ClientFailure::kInvalidArgument).find("service name 'a/b'"),
            std::string::npos);
}

TEST(Endpoints, OnlyLocalAddressesAreAcceptedForBinding) {
  for (const char* local : {"ipc:///run/user/1000/forcefield/default.control", "ipc://relative.sock",
                            "tcp://127.0.0.1:5555", "tcp://localhost:1", "tcp://[::1]:65535", "tcp://127.0.0.1:*"}) {
    EXPECT_EQ(check_bind_address(local, false), std::nullopt) << local;
    EXPECT_EQ(check_bind_address(local, true), std::nullopt) << local;
  }
  for (const char* remote : {"tcp://0.0.0.0:5555", "tcp://*:5555", "tcp://192.168.1.20:5555", "tcp://eth0:5555",
                             "tcp://[::]:5555", "tcp://127.0.0.2:5555"}) {
    const std::string m = refusal([&] { check_bind_address(remote, false); }, ClientFailure::kBadAddress);
    EXPECT_NE(m.find("--allow-remote"), std::string::npos) << m;
    const auto warning = check_bind_address(remote, true);
    ASSERT_TRUE(warning.has_value()) << remote;
    EXPECT_NE(warning->find("no authentication"), std::string::npos) << *warning;
  }
  // Abstract sockets have no permissions: remote-like.
  refusal([] { check_bind_address("ipc://@forcefield", false); }, ClientFailure::kBadAddress);
  EXPECT_TRUE(check_bind_address("ipc://@forcefield", true).has_value());
  // Never endpoints the service can bind, allowed or not.
  const std::vector<std::string> never{"",
                                       "ipc://",
                                       "inproc://x",
                                       "pgm://eth0;239.192.1.1:5555",
                                       "udp://127.0.0.1:5",
                                       "127.0.0.1:5555",
                                       "tcp://127.0.0.1",
                                       "tcp://127.0.0.1:0",
                                       "tcp://127.0.0.1:65536",
                                       "tcp://127.0.0.1:05555",
                                       "tcp://127.0.0.1:55x",
                                       "tcp://:5555",
                                       "ipc:///" + std::string(120, 'p')};
  for (const std::string& bad : never) {
    for (const bool allow : {false, true}) refusal([&] { check_bind_address(bad, allow); }, ClientFailure::kBadAddress);
  }
}

}  // namespace
}  // namespace forcefield::client
