#pragma once
// Base fixture of every Vulkan test: an isolated Engine with the Khronos validation layer on;
// any validation warning or error recorded during the test fails it.
#include <gtest/gtest.h>

#include <memory>

#include "forcefield/engine.h"

namespace forcefield::testing {

inline EngineOptions validated_options() {
  EngineOptions options;
  options.enable_validation = true;
  return options;
}

class VulkanTest : public ::testing::Test {
 protected:
  void SetUp() override { engine = std::make_unique<Engine>(options()); }
  void TearDown() override {
    if (!engine) return;
    const auto messages = engine->validation_messages();
    for (const auto& m : messages) ADD_FAILURE() << "Vulkan validation: " << m;
    EXPECT_EQ(messages.size(), 0u);
  }
  virtual EngineOptions options() const { return validated_options(); }
  std::unique_ptr<Engine> engine;
};

}  // namespace forcefield::testing
