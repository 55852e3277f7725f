#include "text_out.hpp"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <stdlib.h>
#include <unistd.h>

#include <limits>

namespace impactsim::client {
namespace {

TEST(TextOut, JsonNumbersArrays) {
  EXPECT_EQ(json_numbers({1, 2.5, std::numeric_limits<double>::quiet_NaN()}), "[1, 2.5, null]");
  EXPECT_EQ(json_numbers({}), "[]");
}

TEST(TextOut, EndedLineAddsANewlineOnlyWhereNoneEndsTheText) {
  EXPECT_EQ(ended_line("rejected by the server"), "rejected by the server\n");
  EXPECT_EQ(ended_line("  a: b\n"), "  a: b\n");
  EXPECT_EQ(ended_line(""), "");
}

TEST(TextOut, ColourOnlyOnATerminalAndNeverWithNoColor) {
  // A pipe is not a terminal.
  int fds[2];
  ASSERT_EQ(pipe(fds), 0);
  unsetenv("NO_COLOR");
  EXPECT_FALSE(colour_enabled(fds[1]));
  close(fds[0]);
  close(fds[1]);
  // A pseudo-terminal is, unless NO_COLOR is set (to anything but "") or TERM is dumb.
  const int master = posix_openpt(O_RDWR | O_NOCTTY);
  ASSERT_GE(master, 0);
  ASSERT_EQ(grantpt(master), 0);
  ASSERT_EQ(unlockpt(master), 0);
  const int slave = open(ptsname(master), O_RDWR | O_NOCTTY);
  ASSERT_GE(slave, 0);
  setenv("TERM", "xterm", 1);
  EXPECT_TRUE(colour_enabled(slave));
  setenv("NO_COLOR", "1", 1);
  EXPECT_FALSE(colour_enabled(slave));
  setenv("NO_COLOR", "", 1);
  EXPECT_TRUE(colour_enabled(slave)) << "an empty NO_COLOR does not count (no-color.org)";
  setenv("TERM", "dumb", 1);
  EXPECT_FALSE(colour_enabled(slave));
  unsetenv("NO_COLOR");
  close(slave);
  close(master);
  EXPECT_EQ(paint("ok", Colour::green, true), "\033[32mok\033[0m");
  EXPECT_EQ(paint("ok", Colour::green, false), "ok");
}

}  // namespace
}  // namespace impactsim::client
