// Strings from outside (a case's name) placed in gnuplot scripts and HTML stay literal text.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "uslc/report/gnuplot.hpp"
#include "uslc/report/html.hpp"

namespace fs = std::filesystem;

TEST(GnuplotString, SingleQuotedPiecesAndNoControlCharacters) {
  EXPECT_EQ(uslc::gnuplot_string("plain"), "'plain'");
  EXPECT_EQ(uslc::gnuplot_string("it's"), R"('it'."'".'s')");
  EXPECT_EQ(uslc::gnuplot_string("''x'"), R"("'"."'".'x'."'")");
  EXPECT_EQ(uslc::gnuplot_string("a\nb\rc\td"), "'a b c d'");
  EXPECT_EQ(uslc::gnuplot_string(R"(`x` $(y) "z" \n)"), R"('`x` $(y) "z" \n')");
  EXPECT_EQ(uslc::gnuplot_string(""), "''");
}

TEST(HtmlEscape, EveryMarkupCharacter) {
  EXPECT_EQ(uslc::html_escape(R"(<script>alert('x')</script> & "y")"),
            "&lt;script&gt;alert(&#39;x&#39;)&lt;/script&gt; &amp; &quot;y&quot;");
  EXPECT_EQ(uslc::html_escape("g1-paper"), "g1-paper");
}

// The escaper against gnuplot itself: a hostile title runs nothing and is drawn as written.
TEST(GnuplotString, GnuplotRunsNothingFromATitle) {
  const fs::path dir =
      fs::temp_directory_path() / ("uslc-test-gnuplot-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string hostile =
      "x'\nsystem \"touch pwned1\"\nset title '`touch pwned2` $(touch pwned3) "
      "@x <script>alert(1)</script> & it''s '''";
  const std::string script = "set terminal svg\nset output 'f.svg'\nset title " +
                             uslc::gnuplot_string(hostile) + " noenhanced\nplot x title " +
                             uslc::gnuplot_string(hostile) + " noenhanced\n";
  try {
    uslc::run_gnuplot(dir, script, "test figure");
  } catch (const std::runtime_error& e) {
    if (std::string(e.what()).find("cannot start") != std::string::npos)
      GTEST_SKIP() << "no gnuplot";
    throw;
  }
  for (const char* f : {"pwned1", "pwned2", "pwned3"}) EXPECT_FALSE(fs::exists(dir / f)) << f;
  std::ifstream in(dir / "f.svg");
  std::stringstream svg;
  svg << in.rdbuf();
  // gnuplot writes < as &lt; and & as &amp; in SVG text; the rest stays as written.
  EXPECT_NE(
      svg.str().find("x' system \"touch pwned1\" set title '`touch pwned2` $(touch pwned3) @x "
                     "&lt;script>alert(1)&lt;/script> &amp; it''s '''"),
      std::string::npos)
      << svg.str();
  EXPECT_EQ(svg.str().find("<script>"), std::string::npos);
  fs::remove_all(dir);
}

TEST(RunGnuplot, ItsErrorIsTheMessage) {
  const fs::path dir = fs::temp_directory_path();
  try {
    uslc::run_gnuplot(dir, "this is not gnuplot\n", "test figure");
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    if (m.find("cannot start") != std::string::npos) GTEST_SKIP() << "no gnuplot";
    EXPECT_NE(m.find("test figure: gnuplot exited with status"), std::string::npos) << m;
  }
}
