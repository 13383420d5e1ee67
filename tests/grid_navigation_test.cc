#include "imbue/env/grid_navigation.h"

#include <gtest/gtest.h>

namespace imbue {
namespace {

TEST(GridNavigation, Placeholder) {
  GridNavigation env(EnvConfig{});
  EXPECT_EQ(env.observation_size(), 2);
}

}  // namespace
}  // namespace imbue
